// PackedMatrix against Eigen's product: every row count from 1 to 30 (one, two and three
// blocks, every block height), columns not a multiple of 16, odd panel counts, accumulation,
// and blocks of wider matrices.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/packed.h"

#include "gtest/gtest.h"

namespace mixmatch::nn {
namespace {

Mat Random(int64_t r, int64_t c, Rng* rng) {
  Mat m(r, c);
  UniformInit(&m, -1, 1, rng);
  return m;
}

// Relative to the size of the sums: float products of K terms in another order.
void ExpectNear(const Mat& want, const Mat& got, int64_t K) {
  ASSERT_EQ(want.rows(), got.rows());
  ASSERT_EQ(want.cols(), got.cols());
  // Tolerance: float32 dot products of K terms in another order: error grows with K (~1e-7 per term
  // on unit-size values); 1e-5 per term leaves room
  const float tol = 1e-5f * static_cast<float>(K + 1);
  for (int64_t r = 0; r < want.rows(); ++r) {
    for (int64_t c = 0; c < want.cols(); ++c) {
      ASSERT_NEAR(want(r, c), got(r, c), tol) << "at (" << r << ", " << c << ")";
    }
  }
}

TEST(PackedMatrixTest, MatchesEigenForEveryBlockRemainder) {
  Rng rng(7);
  for (int64_t K : {1, 7, 96}) {
    for (int64_t N : {1, 15, 16, 17, 32, 33, 50}) {
      const Mat w = Random(K, N, &rng);
      const PackedMatrix p(w);
      EXPECT_EQ(p.rows(), K);
      EXPECT_EQ(p.cols(), N);
      for (int64_t n = 1; n <= 30; ++n) {
        const Mat x = Random(n, K, &rng);
        Mat y;
        p.Multiply(x, &y);
        const Mat want = x * w;
        ExpectNear(want, y, K);
      }
    }
  }
}

// A row's result is bit for bit the same in every batch size (whatever block it falls in):
// a streaming session's answers do not depend on which sessions were stepped with it.
TEST(PackedMatrixTest, RowsDoNotDependOnTheBatch) {
  Rng rng(9);
  const int64_t K = 96, N = 50;
  const PackedMatrix p(Random(K, N, &rng));
  const Mat x = Random(30, K, &rng);
  Mat alone(30, N);
  for (int64_t r = 0; r < 30; ++r) {
    Mat y;
    p.Multiply(Mat(x.row(r)), &y);
    alone.row(r) = y.row(0);
  }
  for (int64_t n = 2; n <= 30; ++n) {
    Mat y;
    p.Multiply(Mat(x.topRows(n)), &y);
    for (int64_t r = 0; r < n; ++r) {
      for (int64_t c = 0; c < N; ++c) {
        ASSERT_EQ(alone(r, c), y(r, c)) << "batch " << n << " at (" << r << ", " << c << ")";
      }
    }
  }
}

TEST(PackedMatrixTest, AccumulatesIntoBlocksOfWiderMatrices) {
  Rng rng(8);
  const int64_t n = 11, K = 40, N = 37;
  const Mat w = Random(K, N, &rng);
  const PackedMatrix p(w);
  // x is the middle columns of a wider matrix; y the right columns of another, pre-filled.
  const Mat xw = Random(n, K + 9, &rng);
  Mat yw = Random(n, N + 5, &rng);
  const Mat y0 = yw;
  p.Multiply(xw.data() + 4, xw.cols(), n, yw.data() + 5, yw.cols(), /*accumulate=*/true);
  const Mat want = y0.rightCols(N) + xw.middleCols(4, K) * w;
  ExpectNear(want, yw.rightCols(N), K);
  EXPECT_EQ(yw.leftCols(5), y0.leftCols(5));  // left of the block: untouched
  // Overwrite mode ignores what was there.
  p.Multiply(xw.data() + 4, xw.cols(), n, yw.data() + 5, yw.cols(), /*accumulate=*/false);
  ExpectNear(xw.middleCols(4, K) * w, yw.rightCols(N), K);
  EXPECT_EQ(yw.leftCols(5), y0.leftCols(5));
}

TEST(PackedMatrixTest, EmptySumsAndNoRows) {
  const PackedMatrix p(Mat::Zero(0, 5));
  Mat x(3, 0), y;
  p.Multiply(x, &y);
  EXPECT_EQ(y, Mat::Zero(3, 5));
  const PackedMatrix q(Mat::Ones(4, 6));
  Mat none(0, 4), out;
  q.Multiply(none, &out);
  EXPECT_EQ(out.rows(), 0);
  EXPECT_EQ(out.cols(), 6);
}

}  // namespace
}  // namespace mixmatch::nn
