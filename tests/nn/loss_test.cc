#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/loss.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::RandomMat;

constexpr int kT = 4, kB = 3, kJ = 3;
const std::vector<int> kLengths = {4, 2, 3};
const std::vector<std::pair<int, int>> kBones = {{1, 0}, {2, 1}};

TEST(SoftmaxCrossEntropyTest, GradientAndKerasClassWeights) {
  Rng rng(30);
  MatD logits = RandomMat(3, 4, &rng, 2.0);
  MatD targets(3, 4);
  targets << 0, 1, 0, 0,   //
      0.1, 0.1, 0.1, 0.7,  // a soft "fake" target
      1, 0, 0, 0;
  const std::vector<double> w = {2.0, 0.5, 1.0, 3.0};
  MatD grad;
  const double loss = SoftmaxCrossEntropy<double>(logits, targets, w, &grad);
  // Hand computation: sample weight of the argmax class times the soft cross-entropy.
  double expect = 0;
  for (int b = 0; b < 3; ++b) {
    const double lse = std::log(logits.row(b).array().exp().sum());
    int arg;
    targets.row(b).maxCoeff(&arg);
    for (int k = 0; k < 4; ++k) expect -= w[arg] * targets(b, k) * (logits(b, k) - lse);
  }
  EXPECT_NEAR(loss, expect / 3, 1e-12);  // same sums in double
  ExpectGradMatches("dlogits", &logits, grad,
                    [&] { return SoftmaxCrossEntropy<double>(logits, targets, w, nullptr); });
  // No class weights: plain mean.
  MatD g2;
  const double plain = SoftmaxCrossEntropy<double>(logits, targets, {}, &g2);
  ExpectGradMatches("dlogits unweighted", &logits, g2,
                    [&] { return SoftmaxCrossEntropy<double>(logits, targets, {}, nullptr); });
  EXPECT_GT(plain, 0);
}

TEST(SoftmaxCrossEntropyTest, StableForLargeLogits) {
  Mat logits(1, 3);
  logits << 1000, -1000, 0;
  Mat targets(1, 3);
  targets << 1, 0, 0;
  Mat grad;
  const float loss = SoftmaxCrossEntropy<float>(logits, targets, {}, &grad);
  EXPECT_TRUE(std::isfinite(loss));
  EXPECT_NEAR(loss, 0.0f, 1e-6f);
  EXPECT_TRUE(grad.allFinite());
}

struct SeqData {
  MatD pred, target, mask;
};
SeqData RandomSeq(uint64_t seed) {
  Rng rng(seed);
  return {RandomMat(kT * kB, 3 * kJ, &rng), RandomMat(kT * kB, 3 * kJ, &rng),
          MaskFromLengths<double>(kLengths, kT)};
}

TEST(LossTest, L1AndMseGradientsAndValues) {
  for (Reduction red : {Reduction::kSumPerSequence, Reduction::kMean}) {
    SeqData d = RandomSeq(31);
    MatD g1, g2;
    const double l1 = L1Loss<double>(d.pred, d.target, d.mask, red, &g1);
    const double mse = MseLoss<double>(d.pred, d.target, d.mask, red, &g2);
    double s1 = 0, s2 = 0;
    for (int t = 0; t < kT; ++t) {
      for (int b = 0; b < kB; ++b) {
        if (t >= kLengths[b]) continue;
        s1 += (d.pred.row(t * kB + b) - d.target.row(t * kB + b)).cwiseAbs().sum();
        s2 += (d.pred.row(t * kB + b) - d.target.row(t * kB + b)).squaredNorm();
      }
    }
    const double norm = red == Reduction::kMean ? (4 + 2 + 3) * 3 * kJ : kB;
    EXPECT_NEAR(l1, s1 / norm, 1e-12);  // double sums
    EXPECT_NEAR(mse, s2 / norm, 1e-12);
    // |x| is not differentiable at 0; uniform random differences are never within 1e-6 of it.
    ExpectGradMatches("L1", &d.pred, g1,
                      [&] { return L1Loss<double>(d.pred, d.target, d.mask, red, nullptr); });
    ExpectGradMatches("MSE", &d.pred, g2,
                      [&] { return MseLoss<double>(d.pred, d.target, d.mask, red, nullptr); });
  }
}

TEST(LossTest, MappedL1ValueGradientAndIdentity) {
  for (Reduction red : {Reduction::kSumPerSequence, Reduction::kMean}) {
    SeqData d = RandomSeq(35);
    Rng rng(36);
    const MatD maps = RandomMat(kT * kB, 9, &rng, 2.0);
    MatD g;
    const double loss = MappedL1Loss<double>(d.pred, d.target, d.mask, maps, red, &g);
    double expect = 0;
    for (int t = 0; t < kT; ++t) {
      for (int b = 0; b < kB; ++b) {
        if (t >= kLengths[b]) continue;
        const int r = t * kB + b;
        const Eigen::Matrix3d m =
            Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(maps.row(r).data());
        for (int j = 0; j < kJ; ++j) {
          const Eigen::Vector3d e =
              (d.pred.row(r).segment(3 * j, 3) - d.target.row(r).segment(3 * j, 3)).transpose();
          expect += (m * e).cwiseAbs().sum();
        }
      }
    }
    const double norm = red == Reduction::kMean ? (4 + 2 + 3) * 3 * kJ : kB;
    EXPECT_NEAR(loss, expect / norm, 1e-12);  // the same sums in double
    // |x| is not differentiable at 0; random mapped differences are never within 1e-6 of it.
    ExpectGradMatches("mapped L1", &d.pred, g, [&] {
      return MappedL1Loss<double>(d.pred, d.target, d.mask, maps, red, nullptr);
    });
    // Identity maps: the plain L1 loss and its gradient.
    MatD id = MatD::Zero(kT * kB, 9);
    id.col(0).setOnes();
    id.col(4).setOnes();
    id.col(8).setOnes();
    MatD gi, g1;
    EXPECT_NEAR(MappedL1Loss<double>(d.pred, d.target, d.mask, id, red, &gi),
                L1Loss<double>(d.pred, d.target, d.mask, red, &g1), 1e-12);
    EXPECT_LT((gi - g1).cwiseAbs().maxCoeff(), 1e-15);
  }
}

TEST(LossTest, BoneLengthValueAndGradient) {
  SeqData d = RandomSeq(32);
  MatD g;
  const double loss = BoneLengthLoss<double>(d.pred, d.target, d.mask, kBones, &g);
  double expect = 0;
  for (int b = 0; b < kB; ++b) {
    double per = 0;
    for (int t = 0; t < kLengths[b]; ++t) {
      const int r = t * kB + b;
      for (auto [c, p] : kBones) {
        const double lt =
            (d.target.row(r).segment(3 * c, 3) - d.target.row(r).segment(3 * p, 3)).norm();
        const double lp =
            (d.pred.row(r).segment(3 * c, 3) - d.pred.row(r).segment(3 * p, 3)).norm();
        per += std::abs(lt - lp) / lt;
      }
    }
    expect += per / kLengths[b];
  }
  // Tolerance: double loss against the same sum written out: rounding only
  EXPECT_NEAR(loss, expect / kB, 1e-12);
  ExpectGradMatches("bone", &d.pred, g, [&] {
    return BoneLengthLoss<double>(d.pred, d.target, d.mask, kBones, nullptr);
  });
  // Exact bones: zero loss.
  EXPECT_NEAR(BoneLengthLoss<double>(d.target, d.target, d.mask, kBones, nullptr), 0.0, 1e-15);
}

TEST(LossTest, ContinuityBothModes) {
  for (ContinuityMode mode :
       {ContinuityMode::kVelocityMagnitude, ContinuityMode::kVelocityDifference}) {
    SeqData d = RandomSeq(33);
    MatD g;
    const double loss = ContinuityLoss<double>(d.pred, d.target, d.mask, mode, &g);
    double expect = 0;
    for (int b = 0; b < kB; ++b) {
      for (int t = 1; t < kLengths[b]; ++t) {
        for (int j = 0; j < kJ; ++j) {
          Eigen::RowVectorXd v = d.pred.row(t * kB + b).segment(3 * j, 3) -
                                 d.pred.row((t - 1) * kB + b).segment(3 * j, 3);
          if (mode == ContinuityMode::kVelocityDifference) {
            v -= d.target.row(t * kB + b).segment(3 * j, 3) -
                 d.target.row((t - 1) * kB + b).segment(3 * j, 3);
          }
          expect += std::sqrt(v.squaredNorm() + 1e-7);
        }
      }
    }
    // Tolerance: double loss against the same sum written out: rounding only
    EXPECT_NEAR(loss, expect / kB, 1e-12);
    ExpectGradMatches("continuity", &d.pred, g, [&] {
      return ContinuityLoss<double>(d.pred, d.target, d.mask, mode, nullptr);
    });
  }
}

TEST(LossTest, PaddedFramesDoNotMatter) {
  SeqData d = RandomSeq(34);
  SeqData e = d;
  for (int b = 0; b < kB; ++b) {
    for (int t = kLengths[b]; t < kT; ++t) {
      e.pred.row(t * kB + b).setConstant(100);
      e.target.row(t * kB + b).setConstant(-100);
    }
  }
  EXPECT_EQ(L1Loss<double>(d.pred, d.target, d.mask, Reduction::kMean, nullptr),
            L1Loss<double>(e.pred, e.target, e.mask, Reduction::kMean, nullptr));
  EXPECT_EQ(BoneLengthLoss<double>(d.pred, d.target, d.mask, kBones, nullptr),
            BoneLengthLoss<double>(e.pred, e.target, e.mask, kBones, nullptr));
  Rng rng(37);
  const MatD maps = RandomMat(kT * kB, 9, &rng);
  EXPECT_EQ(MappedL1Loss<double>(d.pred, d.target, d.mask, maps, Reduction::kMean, nullptr),
            MappedL1Loss<double>(e.pred, e.target, e.mask, maps, Reduction::kMean, nullptr));
  EXPECT_EQ(
      ContinuityLoss<double>(d.pred, d.target, d.mask, ContinuityMode::kVelocityMagnitude, nullptr),
      ContinuityLoss<double>(e.pred, e.target, e.mask, ContinuityMode::kVelocityMagnitude,
                             nullptr));
}

}  // namespace
}  // namespace mixmatch::nn
