#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/params.h"

#include <cmath>
#include <memory>

#include "gtest/gtest.h"
#include "model/nn/dense.h"
#include "model/nn/loss.h"

namespace mixmatch::nn {
namespace {

TEST(ParamRegistryTest, ZeroGradNormAndClip) {
  Mat a = Mat::Zero(1, 2), ga, b = Mat::Zero(2, 1), gb;
  ParamRegistry reg;
  ASSERT_TRUE(reg.Add("a", &a, &ga).ok());
  ASSERT_TRUE(reg.Add("b", &b, &gb).ok());
  EXPECT_EQ(reg.NumParameters(), 4);
  ga << 3, 0;
  gb << 0, 4;
  EXPECT_DOUBLE_EQ(reg.GradNorm(), 5.0);
  EXPECT_DOUBLE_EQ(reg.ClipGradNorm(10.0), 5.0);  // below the limit: unchanged
  EXPECT_EQ(ga(0, 0), 3.0f);
  EXPECT_DOUBLE_EQ(reg.ClipGradNorm(1.0), 5.0);
  // 3 * (1/5) and 4 * (1/5) in float: within one float ulp of 0.6 and 0.8.
  EXPECT_NEAR(ga(0, 0), 0.6f, 1e-7f);
  EXPECT_NEAR(gb(1, 0), 0.8f, 1e-7f);
  EXPECT_NEAR(reg.GradNorm(), 1.0, 1e-6);
  reg.ZeroGrad();
  EXPECT_EQ(reg.GradNorm(), 0.0);
  Mat bad_grad = Mat::Zero(3, 3);
  EXPECT_FALSE(reg.Add("c", &a, &bad_grad).ok());
}

TEST(RmsPropTest, MatchesHandComputedKerasUpdate) {
  Mat p(1, 2), g;
  p << 1.0f, -2.0f;
  ParamRegistry reg;
  ASSERT_TRUE(reg.Add("p", &p, &g).ok());
  RmsProp opt;  // lr 1e-3, rho 0.9, eps 1e-7
  double ref[2] = {1.0, -2.0}, acc[2] = {0, 0};
  const double grads[2][2] = {{0.5, 0.1}, {-0.25, 0.3}};
  for (int step = 0; step < 2; ++step) {
    g << static_cast<float>(grads[step][0]), static_cast<float>(grads[step][1]);
    ASSERT_TRUE(opt.Step(reg).ok());
    for (int i = 0; i < 2; ++i) {
      acc[i] = 0.9 * acc[i] + 0.1 * grads[step][i] * grads[step][i];
      ref[i] -= 1e-3 * grads[step][i] / (std::sqrt(acc[i]) + 1e-7);
    }
    // The float update of a value ~1 differs from the double reference by a few ulps (~1e-7).
    EXPECT_NEAR(p(0, 0), ref[0], 1e-6);
    EXPECT_NEAR(p(0, 1), ref[1], 1e-6);
  }
  // First step moves each weight by lr / sqrt(1 - rho) ~ 3.16e-3 regardless of |g|.
  EXPECT_EQ(opt.steps(), 2);
}

// A schedule sets the step size between steps; the optimiser's state is untouched by it.
TEST(OptimizerTest, SetLearningRateScalesTheNextStep) {
  for (const bool adam : {false, true}) {
    Mat p(1, 2), q(1, 2), g, h;
    p << 1.0f, -2.0f;
    q = p;
    ParamRegistry a, b;
    ASSERT_TRUE(a.Add("p", &p, &g).ok());
    ASSERT_TRUE(b.Add("p", &q, &h).ok());
    std::unique_ptr<Optimizer> full, half;
    if (adam) {
      full = std::make_unique<Adam>();
      half = std::make_unique<Adam>();
    } else {
      full = std::make_unique<RmsProp>();
      half = std::make_unique<RmsProp>();
    }
    EXPECT_FLOAT_EQ(full->learning_rate(), 1e-3f);
    half->set_learning_rate(5e-4f);
    EXPECT_FLOAT_EQ(half->learning_rate(), 5e-4f);
    g.resize(1, 2);
    g << 0.5f, 0.1f;
    h = g;
    ASSERT_TRUE(full->Step(a).ok());
    ASSERT_TRUE(half->Step(b).ok());
    for (int i = 0; i < 2; ++i) {
      const double moved_full = p(0, i) - (i == 0 ? 1.0 : -2.0);
      const double moved_half = q(0, i) - (i == 0 ? 1.0 : -2.0);
      EXPECT_NE(moved_full, 0) << adam;
      EXPECT_NEAR(moved_half / moved_full, 0.5, 1e-3) << adam << " " << i;
    }
  }
}

TEST(AdamTest, MatchesHandComputedKerasUpdate) {
  Mat p(1, 1), g(1, 1);
  p << 0.5f;
  ParamRegistry reg;
  ASSERT_TRUE(reg.Add("p", &p, &g).ok());
  Adam opt;
  double ref = 0.5, m = 0, v = 0;
  const double grads[3] = {0.2, -0.1, 0.4};
  for (int t = 1; t <= 3; ++t) {
    g << static_cast<float>(grads[t - 1]);
    ASSERT_TRUE(opt.Step(reg).ok());
    m = 0.9 * m + 0.1 * grads[t - 1];
    v = 0.999 * v + 0.001 * grads[t - 1] * grads[t - 1];
    ref -= 1e-3 * std::sqrt(1 - std::pow(0.999, t)) / (1 - std::pow(0.9, t)) * m /
           (std::sqrt(v) + 1e-7);
    EXPECT_NEAR(p(0, 0), ref, 1e-6);  // float vs double, see RmsPropTest
  }
}

// A tiny regression problem: y = x A + noise-free, fitted by one Dense layer with MSE.
struct Problem {
  Mat x, y;
  DenseParams<float> p, g;
  ParamRegistry reg;
  explicit Problem(uint64_t seed) {
    Rng rng(seed);
    x.resize(16, 3);
    UniformInit(&x, -1, 1, &rng);
    Mat a(3, 2);
    UniformInit(&a, -1, 1, &rng);
    y = x * a;
    p = DenseParams<float>::Init(3, 2, &rng);
    g = DenseParams<float>::Zeros(3, 2);
    EXPECT_TRUE(reg.AddLayer("dense", &p, &g).ok());
  }
  float Loss(bool backward) {
    Mat pred, dpred;
    EXPECT_TRUE(DenseForward(p, x, &pred).ok());
    // Treat the 16 rows as 16 frames of one sequence.
    const Mat mask = Mat::Ones(16, 1);
    const float l = MseLoss<float>(pred, y, mask, Reduction::kMean, backward ? &dpred : nullptr);
    if (backward) {
      reg.ZeroGrad();
      DenseBackward<float>(p, x, dpred, &g, nullptr);
    }
    return l;
  }
};

TEST(OptimizerTest, StepsLowerTheLoss) {
  for (int which = 0; which < 2; ++which) {
    Problem prob(50);
    std::unique_ptr<Optimizer> opt;
    if (which == 0) {
      opt = std::make_unique<RmsProp>(RmsPropOptions{1e-2f});
    } else {
      opt = std::make_unique<Adam>(AdamOptions{1e-2f});
    }
    const float before = prob.Loss(false);
    for (int i = 0; i < 200; ++i) {
      prob.Loss(true);
      ASSERT_TRUE(opt->Step(prob.reg).ok());
    }
    const float after = prob.Loss(false);
    EXPECT_LT(after, 0.05f * before) << (which == 0 ? "rmsprop" : "adam");
  }
}

TEST(OptimizerTest, ResumeFromCheckpointIsBitIdentical) {
  for (int which = 0; which < 2; ++which) {
    auto make = [&]() -> std::unique_ptr<Optimizer> {
      if (which == 0) return std::make_unique<RmsProp>();
      return std::make_unique<Adam>();
    };
    Problem straight(60), resumed(60);
    auto opt1 = make();
    for (int i = 0; i < 6; ++i) {
      straight.Loss(true);
      ASSERT_TRUE(opt1->Step(straight.reg).ok());
    }
    auto opt2 = make();
    for (int i = 0; i < 3; ++i) {
      resumed.Loss(true);
      ASSERT_TRUE(opt2->Step(resumed.reg).ok());
    }
    Checkpoint ckpt = resumed.reg.ToCheckpoint({{"config", "{}"}});
    opt2->ExportState(&ckpt);
    const std::string bytes = *EncodeSafetensors(ckpt, DType::kF32);
    // A fresh process: new problem (other init), new optimiser, state from the bytes.
    Problem fresh(61);
    auto opt3 = make();
    absl::StatusOr<Checkpoint> back = DecodeSafetensors(bytes);
    ASSERT_TRUE(back.ok());
    ASSERT_TRUE(fresh.reg.LoadFrom(*back).ok());
    ASSERT_TRUE(opt3->ImportState(*back, fresh.reg).ok());
    fresh.x = resumed.x;
    fresh.y = resumed.y;
    for (int i = 0; i < 3; ++i) {
      fresh.Loss(true);
      ASSERT_TRUE(opt3->Step(fresh.reg).ok());
    }
    EXPECT_EQ(fresh.p.w, straight.p.w);  // exact
    EXPECT_EQ(fresh.p.b, straight.p.b);
    EXPECT_EQ(opt3->steps(), 6);
    // The wrong optimiser type is refused.
    auto other = which == 0 ? std::unique_ptr<Optimizer>(std::make_unique<Adam>())
                            : std::unique_ptr<Optimizer>(std::make_unique<RmsProp>());
    EXPECT_FALSE(other->ImportState(*back, fresh.reg).ok());
  }
}

}  // namespace
}  // namespace mixmatch::nn
