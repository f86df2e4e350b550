#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/discriminator.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "model/gan/losses.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::gan {
namespace {

using nn::MatD;
using nn::Rng;
using nn::testing::ExpectGradMatches;
using nn::testing::Project;
using nn::testing::RandomMat;

constexpr int kT = 4, kB = 3;
const std::vector<int> kLengths = {4, 2, 3};
const std::vector<int> kClasses = {1, 0, 1};

DiscriminatorConfig TinyConfig() {
  DiscriminatorConfig c;
  c.num_joints = 2;
  c.num_classes = 2;
  c.hidden = 2;
  c.layers = 2;
  c.max_frames = 5;
  return c;
}

DiscriminatorParams<double> RandomParams(const DiscriminatorConfig& c, Rng* rng) {
  DiscriminatorParams<double> p = DiscriminatorParams<double>::Init(c, rng);
  for (auto& t : p.Tensors()) {
    if (t.tensor->rows() == 1) UniformInit(t.tensor, -0.5, 0.5, rng);
  }
  UniformInit(&p.head.w, -1, 1, rng);
  return p;
}

// Real-motion frames beyond each length are zero, as MakeBatch pads them.
MatD PaddedMotion(int cols, Rng* rng) {
  MatD x = RandomMat(kT * kB, cols, rng);
  for (int t = 0; t < kT; ++t) {
    for (int b = 0; b < kB; ++b) {
      if (t >= kLengths[b]) x.row(t * kB + b).setZero();
    }
  }
  return x;
}

TEST(DiscriminatorTest, DefaultsAreTheReferenceSizes) {
  DiscriminatorConfig c;
  ASSERT_TRUE(c.Validate().ok());
  EXPECT_EQ(c.hidden, 200);
  EXPECT_EQ(c.layers, 2);
  EXPECT_EQ(c.max_frames, 46);
  auto back = DiscriminatorConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson().Dump(), c.ToJson().Dump());
}

TEST(DiscriminatorTest, LogitAndInputGradients) {
  const DiscriminatorConfig c = TinyConfig();
  Rng rng(5);
  DiscriminatorParams<double> p = RandomParams(c, &rng);
  MatD x = PaddedMotion(6, &rng);
  const MatD r = RandomMat(kB, 3, &rng);
  auto f = [&] {
    MatD z;
    DiscriminatorCache<double> cache;
    EXPECT_TRUE(DiscriminatorForward(c, p, x, kLengths, &z, &cache).ok());
    return Project(z, r);
  };
  MatD z, dx;
  DiscriminatorCache<double> cache;
  ASSERT_TRUE(DiscriminatorForward(c, p, x, kLengths, &z, &cache).ok());
  ASSERT_EQ(z.rows(), kB);
  ASSERT_EQ(z.cols(), 3);
  DiscriminatorParams<double> g = DiscriminatorParams<double>::Zeros(c);
  DiscriminatorBackward(c, p, cache, r, &g, &dx);
  ExpectGradMatches("dx", &x, dx, f);
  auto ps = p.Tensors();
  auto gs = g.Tensors();
  for (size_t i = 0; i < ps.size(); ++i) {
    ExpectGradMatches(ps[i].name, ps[i].tensor, *gs[i].tensor, f);
  }
  // Without a gradient struct the input gradient is the same.
  MatD dx2;
  DiscriminatorBackward<double>(c, p, cache, r, nullptr, &dx2);
  EXPECT_LT((dx - dx2).norm(), 1e-12);
}

TEST(DiscriminatorTest, DiscriminatorLossGradients) {
  const DiscriminatorConfig c = TinyConfig();
  Rng rng(6);
  DiscriminatorParams<double> p = RandomParams(c, &rng);
  const MatD real = PaddedMotion(6, &rng), fake = PaddedMotion(6, &rng);
  auto f = [&] {
    auto l = DiscriminatorLoss<double>(c, p, real, fake, kLengths, kClasses, nullptr);
    EXPECT_TRUE(l.ok());
    return l->total;
  };
  DiscriminatorParams<double> g = DiscriminatorParams<double>::Zeros(c);
  auto l = DiscriminatorLoss<double>(c, p, real, fake, kLengths, kClasses, &g);
  ASSERT_TRUE(l.ok()) << l.status();
  // Tolerance: double: the total is the sum of the same two terms
  EXPECT_NEAR(l->total, l->real + l->fake, 1e-12);
  auto ps = p.Tensors();
  auto gs = g.Tensors();
  for (size_t i = 0; i < ps.size(); ++i) {
    ExpectGradMatches(ps[i].name, ps[i].tensor, *gs[i].tensor, f);
  }
}

// The Men et al. 2022 baseline: the binary real/fake head's logit and the losses through it.
TEST(DiscriminatorTest, BinaryHeadGradients) {
  DiscriminatorConfig c = TinyConfig();
  c.binary_head = true;
  c.binary_weight = 0.7f;
  ASSERT_TRUE(c.Validate().ok());
  auto back = DiscriminatorConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok() && back->binary_head) << back.status();
  EXPECT_EQ(c.num_logits(), 4);
  Rng rng(9);
  DiscriminatorParams<double> p = RandomParams(c, &rng);
  UniformInit(&p.binary.w, -1, 1, &rng);
  ASSERT_EQ(p.Tensors().size(),
            DiscriminatorParams<double>::Zeros(TinyConfig()).Tensors().size() + 2);
  const MatD real = PaddedMotion(6, &rng), fake = PaddedMotion(6, &rng);
  // L_D: every parameter, the binary head's included.
  auto f = [&] {
    auto l = DiscriminatorLoss<double>(c, p, real, fake, kLengths, kClasses, nullptr);
    EXPECT_TRUE(l.ok());
    return l->total;
  };
  DiscriminatorParams<double> g = DiscriminatorParams<double>::Zeros(c);
  auto l = DiscriminatorLoss<double>(c, p, real, fake, kLengths, kClasses, &g);
  ASSERT_TRUE(l.ok()) << l.status();
  auto ps = p.Tensors();
  auto gs = g.Tensors();
  for (size_t i = 0; i < ps.size(); ++i) {
    ExpectGradMatches(ps[i].name, ps[i].tensor, *gs[i].tensor, f);
  }
  // The binary term changes the loss (it is not silently dropped).
  DiscriminatorConfig off = c;
  off.binary_weight = 0;
  auto l0 = DiscriminatorLoss<double>(off, p, real, fake, kLengths, kClasses, nullptr);
  ASSERT_TRUE(l0.ok());
  EXPECT_GT(std::abs(l->total - l0->total), 1e-6);
  // G's adversarial term reaches the generated motion through both heads.
  MatD x = fake;
  auto fa = [&] {
    auto a = GeneratorAdversarialLoss<double>(c, p, x, kLengths, kClasses, 1.0, nullptr);
    EXPECT_TRUE(a.ok());
    return *a;
  };
  MatD dx;
  auto a = GeneratorAdversarialLoss<double>(c, p, x, kLengths, kClasses, 1.0, &dx);
  ASSERT_TRUE(a.ok()) << a.status();
  ExpectGradMatches("dx", &x, dx, fa);
}

TEST(DiscriminatorTest, TargetsAndClassWeightsFollowTheReference) {
  DiscriminatorConfig c;  // N = 6
  const std::vector<int> classes = {0, 0, 3, 5};
  const Mat real = RealTargets<float>(c, classes);
  EXPECT_EQ(real(0, 0), 1.0f);
  EXPECT_EQ(real(2, 3), 1.0f);
  EXPECT_EQ(real.sum(), 4.0f);
  const Mat fake = FakeTargets<float>(c, 4);
  EXPECT_FLOAT_EQ(fake(1, 6), 0.9f);
  EXPECT_FLOAT_EQ(fake(1, 2), 0.1f / 6);
  // Tolerance: a float32 sum of 7 targets: a few ulps
  EXPECT_NEAR(fake.row(1).sum(), 1.0f, 1e-6);
  const std::vector<float> w = ClassWeights<float>(c, classes);
  ASSERT_EQ(w.size(), 7u);
  EXPECT_FLOAT_EQ(w[0], 2.0f);  // 4 / 2
  EXPECT_FLOAT_EQ(w[3], 4.0f);  // 4 / 1
  EXPECT_FLOAT_EQ(w[1], 1.0f);  // absent
  EXPECT_FLOAT_EQ(w[6], 2.0f);  // fake
}

TEST(DiscriminatorTest, RejectsTooLongSequences) {
  DiscriminatorConfig c = TinyConfig();
  c.max_frames = 3;
  Rng rng(1);
  const DiscriminatorParams<float> p = DiscriminatorParams<float>::Init(c, &rng);
  Mat z;
  DiscriminatorCache<float> cache;
  EXPECT_FALSE(DiscriminatorForward<float>(c, p, Mat::Zero(kT * kB, 6), kLengths, &z, &cache).ok());
}

}  // namespace
}  // namespace mixmatch::gan
