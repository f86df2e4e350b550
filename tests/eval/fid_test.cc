#include "model/eval/fid.h"

#include <cmath>

#include "Eigen/LU"
#include "Eigen/QR"
#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

nn::MatD RandomNormal(int rows, int cols, uint64_t seed) {
  nn::Rng rng(seed);
  nn::MatD m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = rng.Normal();
  }
  return m;
}

GaussianStats Stats(Eigen::VectorXd mean, Eigen::MatrixXd cov) {
  GaussianStats g;
  g.mean = std::move(mean);
  g.cov = std::move(cov);
  g.samples = 100;
  return g;
}

TEST(FidTest, DiagonalGaussiansHaveTheClosedForm) {
  // d^2 = |mu1 - mu2|^2 + sum_i (sqrt(a_i) - sqrt(b_i))^2 for diagonal covariances.
  Eigen::VectorXd a(3), b(3), m1(3), m2(3);
  a << 1.0, 4.0, 0.25;
  b << 9.0, 1.0, 0.25;
  m1 << 0, 1, 2;
  m2 << 1, 1, 0;
  auto d = FrechetDistance(Stats(m1, a.asDiagonal()), Stats(m2, b.asDiagonal()));
  ASSERT_TRUE(d.ok());
  const double expected = 1 + 4 + (1 - 3) * (1 - 3) + (2 - 1) * (2 - 1) + 0;
  EXPECT_NEAR(*d, expected, 1e-10);  // eigen-decompositions of well-conditioned 3x3: ~1e-14
}

TEST(FidTest, CommutingRotatedCovariances) {
  // C1 = Q diag(a) Q^T, C2 = Q diag(b) Q^T commute: the same closed form as diagonal ones.
  const Eigen::MatrixXd q =
      Eigen::HouseholderQR<Eigen::MatrixXd>(RandomNormal(4, 4, 7)).householderQ() *
      Eigen::MatrixXd::Identity(4, 4);
  Eigen::VectorXd a(4), b(4);
  a << 2.0, 0.5, 3.0, 1e-3;
  b << 1.0, 0.5, 0.1, 4.0;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(4);
  auto d = FrechetDistance(Stats(zero, q * a.asDiagonal() * q.transpose()),
                           Stats(zero, q * b.asDiagonal() * q.transpose()));
  ASSERT_TRUE(d.ok());
  const double expected = (a.cwiseSqrt() - b.cwiseSqrt()).squaredNorm();
  // Tolerance: double eigen-decomposition of a 3x3 matrix: ~1e-15 relative; 1e-9 leaves room
  EXPECT_NEAR(*d, expected, 1e-9);
}

TEST(FidTest, NonCommuting2x2MatchesTheTraceFormula) {
  // For 2x2 PSD A, B: Tr sqrt(AB) = sqrt(tr(AB) + 2 sqrt(det A det B)) (the eigenvalues
  // l1, l2 of AB give (sqrt l1 + sqrt l2)^2 = tr + 2 sqrt(det)).
  Eigen::MatrixXd a(2, 2), b(2, 2);
  a << 2.0, 0.7, 0.7, 1.0;
  b << 0.5, -0.3, -0.3, 3.0;
  const double expected_trace =
      std::sqrt((a * b).trace() + 2 * std::sqrt(a.determinant() * b.determinant()));
  // Tolerance: double matrix square roots of 3x3 matrices: rounding only
  EXPECT_NEAR(TraceSqrtProduct(a, b), expected_trace, 1e-12);
  // Tolerance: double matrix square roots of 3x3 matrices: rounding only
  EXPECT_NEAR(TraceSqrtProduct(b, a), expected_trace, 1e-12);
}

TEST(FidTest, IdenticalSetsGiveZeroAndAShiftGivesItsSquaredLength) {
  const nn::MatD x = RandomNormal(300, 8, 1);
  auto same = Fid(x, x);
  ASSERT_TRUE(same.ok());
  // Tr(2C - 2 sqrt(C C)) with C's eigenvalues ~1: rounding of two eigen-decompositions, ~1e-13.
  EXPECT_NEAR(*same, 0.0, 1e-9);
  nn::MatD shifted = x;
  shifted.col(2).array() += 3.0;
  shifted.col(5).array() -= 4.0;
  auto d = Fid(x, shifted);
  ASSERT_TRUE(d.ok());
  EXPECT_NEAR(*d, 25.0, 1e-8);  // covariances equal: only the mean term, 3^2 + 4^2
}

TEST(FidTest, SingularCovariancesStayFinite) {
  // 5 samples in 10 dimensions (rank 4) and a dead (constant) feature: eigenvalues at or just
  // below zero must be clamped, not turned into NaN.
  nn::MatD x = RandomNormal(5, 10, 2);
  x.col(3).setConstant(0.5);
  auto same = Fid(x, x);
  ASSERT_TRUE(same.ok());
  // sqrt of eigenvalues that should be 0 but are ~1e-16: errors up to ~1e-8 per eigenvalue.
  EXPECT_NEAR(*same, 0.0, 1e-6);
  auto other = Fid(x, RandomNormal(7, 10, 3));
  ASSERT_TRUE(other.ok());
  EXPECT_TRUE(std::isfinite(*other));
  EXPECT_GT(*other, 0.0);
  // A single sample has zero covariance: the distance is the mean term (plus the other trace).
  auto one = Fid(x.topRows(1), x.topRows(1));
  ASSERT_TRUE(one.ok());
  EXPECT_DOUBLE_EQ(*one, 0.0);
}

TEST(FidTest, SampleEstimateApproachesTheClosedForm) {
  // N(0, I) against N(mu, 4 I) in 3-D: d^2 = |mu|^2 + 3 (1 - 2)^2 = 1 + 3. With 20000 samples
  // the estimate's error is ~ 0.05 (the mean and covariance estimates' sampling error).
  nn::MatD x = RandomNormal(20000, 3, 11);
  nn::MatD y = 2.0 * RandomNormal(20000, 3, 12);
  y.col(0).array() += 1.0;
  auto d = Fid(x, y);
  ASSERT_TRUE(d.ok());
  // Tolerance: three times that sampling error.
  EXPECT_NEAR(*d, 4.0, 0.15);
}

TEST(FidTest, Errors) {
  EXPECT_FALSE(Fid(nn::MatD(0, 3), RandomNormal(4, 3, 1)).ok());
  EXPECT_FALSE(Fid(RandomNormal(4, 2, 1), RandomNormal(4, 3, 1)).ok());
}

}  // namespace
}  // namespace mixmatch::eval
