#include "model/eval/diversity.h"

#include <cmath>

#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

TEST(DiversityTest, KnownDistances) {
  nn::MatD same = nn::MatD::Ones(10, 4);
  EXPECT_DOUBLE_EQ(Diversity(same), 0.0);
  // Two samples: every pair of distinct samples is the same pair, at distance 5.
  nn::MatD two = nn::MatD::Zero(2, 2);
  two(1, 0) = 3;
  two(1, 1) = 4;
  EXPECT_DOUBLE_EQ(Diversity(two), 5.0);
  EXPECT_DOUBLE_EQ(Diversity(nn::MatD::Zero(1, 2)), 0.0);
}

TEST(DiversityTest, SeededAndReproducible) {
  nn::Rng rng(5);
  nn::MatD x(50, 3);
  for (int i = 0; i < 50; ++i) {
    for (int j = 0; j < 3; ++j) x(i, j) = rng.Normal();
  }
  DiversityOptions o;
  EXPECT_EQ(Diversity(x, o), Diversity(x, o));
  DiversityOptions other = o;
  other.seed = 2;
  EXPECT_NE(Diversity(x, o), Diversity(x, other));
  // The difference of two independent N(0, I_3) samples is N(0, 2 I_3); its expected norm is
  // sqrt(2) times the chi_3 mean 2 sqrt(2 / pi): 2.257. 200 pairs of 50 samples estimate it
  // within ~0.15 (sample noise of the 50 points dominates).
  EXPECT_NEAR(Diversity(x, o), 2.257, 0.3);
}

TEST(MultimodalityTest, PerClassPairsOfDistinctSamples) {
  // Class 1: three identical samples (0); class 2: two samples 3 apart; class 3: one sample
  // (skipped); class 4: none (skipped).
  nn::MatD x = nn::MatD::Zero(6, 2);
  x(3, 0) = 1;
  x(4, 0) = 4;
  x(5, 1) = 9;
  const std::vector<int> cls = {1, 1, 1, 2, 2, 3};
  const Multimodality m = ComputeMultimodality(x, cls, {1, 2, 3, 4});
  ASSERT_EQ(m.per_class.size(), 4u);
  EXPECT_DOUBLE_EQ(m.per_class[0], 0.0);
  EXPECT_DOUBLE_EQ(m.per_class[1], 3.0);
  EXPECT_TRUE(std::isnan(m.per_class[2]));
  EXPECT_TRUE(std::isnan(m.per_class[3]));
  EXPECT_DOUBLE_EQ(m.mean, 1.5);
}

}  // namespace
}  // namespace mixmatch::eval
