#include "model/eval/tsne.h"

#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

// Three well-separated Gaussian clusters in 20 dimensions.
nn::MatD Clusters(std::vector<int>* class_of, uint64_t seed) {
  nn::Rng rng(seed);
  const int per = 20, dims = 20;
  nn::MatD x(3 * per, dims);
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < per; ++i) {
      for (int d = 0; d < dims; ++d) x(c * per + i, d) = (d == c ? 10.0 : 0.0) + rng.Normal();
      class_of->push_back(c);
    }
  }
  return x;
}

TEST(Tsne, KeepsSeparatedClustersSeparatedAndIsDeterministic) {
  std::vector<int> cls;
  const nn::MatD x = Clusters(&cls, 3);
  TsneOptions o;
  o.iterations = 500;
  auto y = Tsne(x, o);
  ASSERT_TRUE(y.ok()) << y.status();
  ASSERT_EQ(y->rows(), x.rows());
  ASSERT_EQ(y->cols(), 2);
  EXPECT_TRUE(y->allFinite());
  // Chance is 1/3; a map keeps most neighbourhoods (points on a cluster's rim may sit nearer
  // another cluster's rim in 2-D). The map is deterministic for one build, but its float sums
  // differ with the compiler flags and the CPU (FMA contraction, vector width): measured 0.83
  // (AVX2, ASan build) to above 0.85 (release), so the bound leaves room below that.
  EXPECT_GT(KnnClassPurity(*y, cls, 5), 0.75);
  auto again = Tsne(x, o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*y, *again);
}

TEST(Tsne, PurityOfShuffledLabelsIsLowAndErrorsAreReported) {
  std::vector<int> cls;
  const nn::MatD x = Clusters(&cls, 4);
  // Tolerance: a share of integer counts: exact in double
  EXPECT_NEAR(KnnClassPurity(x, cls, 5), 1.0, 1e-12);
  std::vector<int> mixed(cls.size());
  for (size_t i = 0; i < cls.size(); ++i) mixed[i] = static_cast<int>(i % 3);
  EXPECT_LT(KnnClassPurity(x, mixed, 5), 0.6);
  EXPECT_FALSE(Tsne(nn::MatD::Zero(3, 2)).ok());
  nn::MatD bad = x;
  bad(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(Tsne(bad).ok());
}

}  // namespace
}  // namespace mixmatch::eval
