#include "model/nn/bone_fk.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::Project;
using testing::RandomMat;

// A small tree with parents after children (as SBU's joint order): 0 <- 1 <- 2, 1 <- 3, 4 <- 2.
const std::vector<int> kParents = {1, 2, -1, 1, 2};

double BoneLength(const MatD& y, int r, int j, int p) {
  double s = 0;
  for (int a = 0; a < 3; ++a) s += std::pow(y(r, 3 * j + a) - y(r, 3 * p + a), 2);
  return std::sqrt(s);
}

TEST(BoneFkTest, OrderPutsParentsFirstAndRejectsCycles) {
  std::vector<int> order;
  ASSERT_TRUE(BoneFkOrder(kParents, &order).ok());
  ASSERT_EQ(order.size(), kParents.size());
  std::vector<int> pos(order.size());
  for (size_t i = 0; i < order.size(); ++i) pos[order[i]] = static_cast<int>(i);
  for (size_t j = 0; j < kParents.size(); ++j) {
    if (kParents[j] >= 0) {
      EXPECT_LT(pos[kParents[j]], pos[j]) << j;
    }
  }
  EXPECT_FALSE(BoneFkOrder(std::vector<int>{1, 0}, &order).ok());
  EXPECT_FALSE(BoneFkOrder(std::vector<int>{-1, 7}, &order).ok());
}

TEST(BoneFkTest, LengthsAreExactAndRootStays) {
  Rng rng(4);
  std::vector<int> order;
  ASSERT_TRUE(BoneFkOrder(kParents, &order).ok());
  const MatD x = RandomMat(6, 15, &rng);
  MatD len = RandomMat(6, 5, &rng).array().abs() + 0.1;
  MatD y;
  BoneFkCache<double> cache;
  ASSERT_TRUE(BoneFkForward<double>(kParents, order, x, len, &y, &cache).ok());
  for (int r = 0; r < 6; ++r) {
    for (int a = 0; a < 3; ++a) EXPECT_EQ(y(r, 6 + a), x(r, 6 + a));  // root joint 2 copied
    for (int j = 0; j < 5; ++j) {
      if (kParents[j] < 0) continue;
      // Double rounding of a sum of three squares and a sqrt: 1e-12 is generous.
      EXPECT_NEAR(BoneLength(y, r, j, kParents[j]), len(r, j), 1e-12) << r << " " << j;
    }
  }
  // The float serving path gives the same pose to float rounding (1e-5 of unit-scale values).
  std::vector<float> pose(15), lengths(5);
  for (int i = 0; i < 15; ++i) pose[i] = static_cast<float>(x(0, i));
  for (int j = 0; j < 5; ++j) lengths[j] = static_cast<float>(len(0, j));
  BoneFkPose(kParents, order, lengths, pose.data());
  // Tolerance: float32 pose against the double reference: ~1e-7 relative on values up to ~2
  for (int i = 0; i < 15; ++i) EXPECT_NEAR(pose[i], y(0, i), 1e-5) << i;
}

TEST(BoneFkTest, GradientsMatchFiniteDifferences) {
  Rng rng(5);
  std::vector<int> order;
  ASSERT_TRUE(BoneFkOrder(kParents, &order).ok());
  MatD x = RandomMat(3, 15, &rng);
  const MatD len = RandomMat(3, 5, &rng).array().abs() + 0.2;
  const MatD r = RandomMat(3, 15, &rng);
  auto f = [&] {
    MatD y;
    BoneFkCache<double> c;
    EXPECT_TRUE(BoneFkForward<double>(kParents, order, x, len, &y, &c).ok());
    return Project(y, r);
  };
  MatD y, dx;
  BoneFkCache<double> cache;
  ASSERT_TRUE(BoneFkForward<double>(kParents, order, x, len, &y, &cache).ok());
  BoneFkBackward<double>(kParents, order, cache, r, &dx);
  ExpectGradMatches("dx", &x, dx, f);
}

TEST(BoneFkTest, CommutesWithRigidMotion) {
  Rng rng(6);
  std::vector<int> order;
  ASSERT_TRUE(BoneFkOrder(kParents, &order).ok());
  const MatD x = RandomMat(2, 15, &rng);
  const MatD len = MatD::Constant(2, 5, 0.3);
  const double c = std::cos(0.7), s = std::sin(0.7);
  MatD xr = x;
  for (int r = 0; r < 2; ++r) {
    for (int j = 0; j < 5; ++j) {
      const double px = x(r, 3 * j), pz = x(r, 3 * j + 2);
      xr(r, 3 * j) = c * px + s * pz + 1.5;
      xr(r, 3 * j + 1) = x(r, 3 * j + 1) - 0.25;
      xr(r, 3 * j + 2) = -s * px + c * pz + 2.0;
    }
  }
  MatD y, yr;
  BoneFkCache<double> c1, c2;
  ASSERT_TRUE(BoneFkForward<double>(kParents, order, x, len, &y, &c1).ok());
  ASSERT_TRUE(BoneFkForward<double>(kParents, order, xr, len, &yr, &c2).ok());
  for (int r = 0; r < 2; ++r) {
    for (int j = 0; j < 5; ++j) {
      const double px = y(r, 3 * j), pz = y(r, 3 * j + 2);
      // Tolerance: double rotation of a double pose: rounding only
      EXPECT_NEAR(yr(r, 3 * j), c * px + s * pz + 1.5, 1e-12);
      // Tolerance: double rotation of a double pose: rounding only
      EXPECT_NEAR(yr(r, 3 * j + 1), y(r, 3 * j + 1) - 0.25, 1e-12);
      // Tolerance: double rotation of a double pose: rounding only
      EXPECT_NEAR(yr(r, 3 * j + 2), -s * px + c * pz + 2.0, 1e-12);
    }
  }
}

TEST(BoneFkTest, RejectsShapeMismatch) {
  std::vector<int> order;
  ASSERT_TRUE(BoneFkOrder(kParents, &order).ok());
  MatD y;
  BoneFkCache<double> cache;
  EXPECT_FALSE(
      BoneFkForward<double>(kParents, order, MatD::Zero(2, 14), MatD::Ones(2, 5), &y, &cache).ok());
  EXPECT_FALSE(
      BoneFkForward<double>(kParents, order, MatD::Zero(2, 15), MatD::Ones(3, 5), &y, &cache).ok());
}

}  // namespace
}  // namespace mixmatch::nn
