// A weight matrix packed once for products with few rows, y (+)= x W: the streaming steppers'
// batches (one row per stream, n of 1 to ~64). Eigen's GEMM packs both operands on every
// product, which at these n costs about as much as the arithmetic; here W (K, N) is stored
// once as column panels of 16 ([panel][k][16], zero-padded), and a product runs register
// blocks of up to 14 rows (8 without AVX-512) x 32 columns over each pair of panels while the
// pair is in cache, in as few blocks as the rows need: every weight is read once per block.
// Measured in bench/nn_bench (step_gemm/packed rows).
//
// Results equal Eigen's product up to float rounding (the sums run in k order).
// Thread safety: immutable after construction; Multiply may run on many threads at once.
#ifndef MIXMATCH_MODEL_NN_PACKED_H_
#define MIXMATCH_MODEL_NN_PACKED_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

class PackedMatrix {
 public:
  PackedMatrix() = default;
  explicit PackedMatrix(const Mat& w);  // W (K, N)

  int64_t rows() const { return k_; }  // K
  int64_t cols() const { return n_; }  // N

  // y (n, N) = x (n, K) W, or y += x W with `accumulate`. x and y are row-major with leading
  // dimensions ldx >= K and ldy >= N (so blocks of wider matrices work); they must not overlap.
  void Multiply(const float* x, int64_t ldx, int64_t n, float* y, int64_t ldy,
                bool accumulate) const;
  // *y = x W for a whole matrix x (n, K); resizes *y to (n, N).
  void Multiply(const Mat& x, Mat* y) const;

 private:
  int64_t k_ = 0, n_ = 0, panels_ = 0;
  std::vector<float, Eigen::aligned_allocator<float>> data_;  // panels_ * k_ * 16
};

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_PACKED_H_
