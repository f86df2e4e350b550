#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/dense.h"

#include "gtest/gtest.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::Project;
using testing::RandomMat;

TEST(DenseTest, GradientsMatchFiniteDifferences) {
  Rng rng(1);
  DenseParams<double> p = DenseParams<double>::Init(3, 4, &rng);
  UniformInit(&p.b, -1, 1, &rng);
  MatD x = RandomMat(5, 3, &rng), r = RandomMat(5, 4, &rng);
  auto f = [&] {
    MatD y;
    EXPECT_TRUE(DenseForward(p, x, &y).ok());
    return Project(y, r);
  };
  DenseParams<double> g = DenseParams<double>::Zeros(3, 4);
  MatD dx;
  DenseBackward(p, x, r, &g, &dx);
  ExpectGradMatches("dx", &x, dx, f);
  ExpectGradMatches("dw", &p.w, g.w, f);
  ExpectGradMatches("db", &p.b, g.b, f);
}

TEST(DenseTest, BackwardAccumulatesParameterGradients) {
  Rng rng(2);
  DenseParams<double> p = DenseParams<double>::Init(2, 3, &rng);
  MatD x = RandomMat(4, 2, &rng), r = RandomMat(4, 3, &rng);
  DenseParams<double> once = DenseParams<double>::Zeros(2, 3), twice = once;
  DenseBackward<double>(p, x, r, &once, nullptr);
  DenseBackward<double>(p, x, r, &twice, nullptr);
  DenseBackward<double>(p, x, r, &twice, nullptr);
  // Exact: 2a computed as a + a in floating point is exact.
  EXPECT_EQ(MatD(2 * once.w), twice.w);
  EXPECT_EQ(MatD(2 * once.b), twice.b);
}

TEST(DenseTest, RejectsWrongInputWidth) {
  DenseParams<float> p = DenseParams<float>::Zeros(3, 2);
  Mat y;
  const Mat x = Mat::Zero(2, 4);
  EXPECT_FALSE(DenseForward(p, x, &y).ok());
}

TEST(ActivationTest, GradientsMatchFiniteDifferences) {
  for (Activation a :
       {Activation::kLinear, Activation::kTanh, Activation::kSigmoid, Activation::kRelu}) {
    Rng rng(3);
    MatD x = RandomMat(4, 3, &rng, 2.0), r = RandomMat(4, 3, &rng);
    auto f = [&] {
      MatD y;
      ActivationForward(a, x, &y);
      return Project(y, r);
    };
    MatD y, dx;
    ActivationForward(a, x, &y);
    ActivationBackward(a, y, r, &dx);
    // ReLU's kink at 0 is never within 1e-6 of these uniform inputs (probability ~1e-6).
    ExpectGradMatches("activation " + std::to_string(static_cast<int>(a)), &x, dx, f);
  }
}

TEST(SoftmaxTest, RowsSumToOneAndGradientMatches) {
  Rng rng(4);
  MatD x = RandomMat(3, 5, &rng, 3.0), r = RandomMat(3, 5, &rng);
  MatD p;
  SoftmaxRowsForward(x, &p);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(p.row(i).sum(), 1.0, 1e-12);  // double rounding
  auto f = [&] {
    MatD q;
    SoftmaxRowsForward(x, &q);
    return Project(q, r);
  };
  MatD dx;
  SoftmaxRowsBackward(p, r, &dx);
  ExpectGradMatches("softmax", &x, dx, f);
}

}  // namespace
}  // namespace mixmatch::nn
