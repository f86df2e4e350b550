#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/losses.h"

#include <utility>
#include <vector>

#include "gtest/gtest.h"
#include "model/nn/loss.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::gan {
namespace {

using nn::MatD;
using nn::Rng;
using nn::testing::ExpectGradMatches;
using nn::testing::RandomMat;

constexpr int kT = 4, kB = 2, kJ = 3;
const std::vector<int> kLengths = {4, 3};
const std::vector<std::pair<int, int>> kBones = {{1, 0}, {2, 1}};

TEST(LossesTest, DefaultWeightsAreThePapers) {
  LossConfig c;
  EXPECT_EQ(c.lambda_b, 0.01);
  EXPECT_EQ(c.lambda_c, 1.0);
  EXPECT_EQ(c.lambda_1, 1.0);
  EXPECT_EQ(c.lambda_2, 0.0);  // not the paper's: off
  auto back = LossConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson().Dump(), c.ToJson().Dump());
}

TEST(LossesTest, ReconstructionGradientAndSwitches) {
  Rng rng(8);
  MatD pred = RandomMat(kT * kB, 3 * kJ, &rng);
  const MatD target = RandomMat(kT * kB, 3 * kJ, &rng);
  const MatD mask = nn::MaskFromLengths<double>(kLengths, kT);
  LossConfig c;
  c.lambda_b = 0.3;  // larger than the default so the bone term matters in the check
  c.continuity = nn::ContinuityMode::kVelocityDifference;
  c.lambda_2 = 0.7;  // the squared-error term on
  MatD grad;
  const LossTerms all = ReconstructionLoss(c, pred, target, mask, kBones, &grad);
  // Tolerance: double: the total is computed from the same terms
  EXPECT_NEAR(all.total, all.l1 + 0.7 * all.l2 + 0.3 * all.bone + all.continuity, 1e-12);
  EXPECT_NEAR(all.l2,
              nn::MseLoss<double>(pred, target, mask, nn::Reduction::kSumPerSequence, nullptr),
              1e-12);
  EXPECT_GT(all.l2, 0);
  EXPECT_GT(all.bone, 0);
  EXPECT_GT(all.continuity, 0);
  // L1 has kinks only at pred == target, far from these random values.
  ExpectGradMatches("recon", &pred, grad, [&] {
    return ReconstructionLoss<double>(c, pred, target, mask, kBones, nullptr).total;
  });
  LossConfig ablated = c;
  ablated.use_bone = false;
  ablated.use_continuity = false;
  ablated.lambda_2 = 0;
  const LossTerms l1 = ReconstructionLoss<double>(ablated, pred, target, mask, kBones, nullptr);
  EXPECT_EQ(l1.bone, 0);
  EXPECT_EQ(l1.continuity, 0);
  EXPECT_EQ(l1.l2, 0);
  // Tolerance: double: the total is computed from the same terms
  EXPECT_NEAR(l1.total, all.l1, 1e-12);
  // The L1 term in another frame (loss_frame "paper"): the mapped L1, the others unchanged.
  const MatD maps = RandomMat(kT * kB, 9, &rng);
  MatD mgrad;
  const LossTerms mapped = ReconstructionLoss<double>(c, pred, target, mask, kBones, &mgrad, &maps);
  EXPECT_NEAR(
      mapped.l1,
      nn::MappedL1Loss<double>(pred, target, mask, maps, nn::Reduction::kSumPerSequence, nullptr),
      1e-12);
  EXPECT_NE(mapped.l1, all.l1);
  EXPECT_EQ(mapped.bone, all.bone);
  EXPECT_EQ(mapped.continuity, all.continuity);
  ExpectGradMatches("recon mapped", &pred, mgrad, [&] {
    return ReconstructionLoss<double>(c, pred, target, mask, kBones, nullptr, &maps).total;
  });
}

TEST(LossesTest, AdversarialGradientReachesTheGeneratedMotion) {
  DiscriminatorConfig dc;
  dc.num_joints = kJ;
  dc.num_classes = 2;
  dc.hidden = 2;
  dc.max_frames = 4;
  Rng rng(9);
  const DiscriminatorParams<double> dp = DiscriminatorParams<double>::Init(dc, &rng);
  MatD fake = RandomMat(kT * kB, 3 * kJ, &rng);
  for (int b = 0; b < kB; ++b) {
    for (int t = kLengths[b]; t < kT; ++t) fake.row(t * kB + b).setZero();
  }
  const std::vector<int> classes = {1, 0};
  MatD d_fake;
  auto l = GeneratorAdversarialLoss<double>(dc, dp, fake, kLengths, classes, 1.0, &d_fake);
  ASSERT_TRUE(l.ok()) << l.status();
  ExpectGradMatches("adv", &fake, d_fake, [&] {
    return *GeneratorAdversarialLoss<double>(dc, dp, fake, kLengths, classes, 1.0, nullptr);
  });
}

// The mix term's loss: D's real classes alone (softmax over their logits), its gradient reaches
// the generated motion, and the binary head's logit plays no part.
TEST(LossesTest, ClassLossOverTheRealClassesAlone) {
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary);
    DiscriminatorConfig dc;
    dc.num_joints = kJ;
    dc.num_classes = 3;
    dc.hidden = 2;
    dc.max_frames = 4;
    dc.binary_head = binary;
    Rng rng(11);
    const DiscriminatorParams<double> dp = DiscriminatorParams<double>::Init(dc, &rng);
    MatD fake = RandomMat(kT * kB, 3 * kJ, &rng);
    for (int b = 0; b < kB; ++b) {
      for (int t = kLengths[b]; t < kT; ++t) fake.row(t * kB + b).setZero();
    }
    MatD soft = MatD::Zero(kB, dc.num_classes);
    soft(0, 0) = soft(0, 2) = 0.5;
    soft(1, 1) = soft(1, 2) = 0.5;
    MatD d_fake;
    auto l = GeneratorClassLoss<double>(dc, dp, fake, kLengths, soft, 2.0, &d_fake);
    ASSERT_TRUE(l.ok()) << l.status();
    // By hand from D's logits: -sum t log softmax(first N logits), mean over the batch.
    MatD logits;
    DiscriminatorCache<double> cache;
    ASSERT_TRUE(DiscriminatorForward(dc, dp, fake, kLengths, &logits, &cache).ok());
    double want = 0;
    for (int b = 0; b < kB; ++b) {
      const Eigen::RowVectorXd z = logits.row(b).head(dc.num_classes);
      const double lse = std::log((z.array() - z.maxCoeff()).exp().sum()) + z.maxCoeff();
      for (int k = 0; k < dc.num_classes; ++k) want -= soft(b, k) * (z(k) - lse) / kB;
    }
    EXPECT_NEAR(*l, want, 1e-12);
    ExpectGradMatches("class", &fake, d_fake, [&] {
      return 2.0 * *GeneratorClassLoss<double>(dc, dp, fake, kLengths, soft, 2.0, nullptr);
    });
    EXPECT_FALSE(GeneratorClassLoss<double>(dc, dp, fake, kLengths,
                                            MatD::Zero(kB, dc.num_classes + 1), 1.0, nullptr)
                     .ok());
  }
}

}  // namespace
}  // namespace mixmatch::gan
