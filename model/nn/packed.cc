#include "model/nn/packed.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <utility>

namespace mixmatch::nn {
namespace {

// 16 floats: one AVX-512 register where the target has them, else a pair or four of smaller
// ones (GCC and Clang vector extensions; the build's -march decides).
typedef float V16 __attribute__((vector_size(64)));
constexpr int kLanes = 16;

inline V16 Load(const float* p) {
  V16 v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
inline void Store(float* p, const V16& v) { std::memcpy(p, &v, sizeof(v)); }

// y[r][q*16 + j] (+)= sum_k x[r][k] * panel_q[k][j] for R rows and Q panels; the last panel
// holds `last` (1..16) real columns.
template <int R, int Q>
void Block(const float* x, int64_t ldx, const float* w, int64_t K, float* y, int64_t ldy, int last,
           bool accumulate) {
  V16 acc[R][Q];
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < Q; ++q) {
      if (accumulate && (q < Q - 1 || last == kLanes)) {
        acc[r][q] = Load(y + r * ldy + q * kLanes);
      } else if (accumulate) {
        float tmp[kLanes] = {};
        std::memcpy(tmp, y + r * ldy + q * kLanes, sizeof(float) * last);
        acc[r][q] = Load(tmp);
      } else {
        acc[r][q] = V16{};
      }
    }
  }
  for (int64_t k = 0; k < K; ++k) {
    V16 wv[Q];
    for (int q = 0; q < Q; ++q) wv[q] = Load(w + (q * K + k) * kLanes);
    for (int r = 0; r < R; ++r) {
      const float xs = x[r * ldx + k];
      for (int q = 0; q < Q; ++q) acc[r][q] += xs * wv[q];
    }
  }
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < Q; ++q) {
      float* out = y + r * ldy + q * kLanes;
      if (q < Q - 1 || last == kLanes) {
        Store(out, acc[r][q]);
      } else {
        float tmp[kLanes];
        Store(tmp, acc[r][q]);
        std::memcpy(out, tmp, sizeof(float) * last);
      }
    }
  }
}

using BlockFn = void (*)(const float*, int64_t, const float*, int64_t, float*, int64_t, int, bool);

// The most rows one block holds. With AVX-512's 32 vector registers, a block of 14 rows keeps
// its 2 x 14 accumulators and 2 weight vectors in registers. Without AVX-512 the block stays
// at 8 rows, the height used before this split (not measured on such a machine).
#if defined(__AVX512F__)
constexpr int kMaxRows = 14;
#else
constexpr int kMaxRows = 8;
#endif

// Block<1..kMaxRows, Q>, by row count.
template <int Q, int... R>
constexpr std::array<BlockFn, kMaxRows + 1> Blocks(std::integer_sequence<int, R...>) {
  return {{nullptr, &Block<R + 1, Q>...}};
}

// All n rows against the Q panels at w, in the fewest blocks of at most kMaxRows rows, sized
// within one row of each other (n = 9 is one block of 9, n = 16 two of 8, n = 40 three of 13
// or 14). Each block reads the panels' weights once, so a small remainder block costs about
// a full pass (at these n the weights, not the arithmetic, bound a pass of few rows): 8 + 2
// rows took 1.2x the time of one block of 10 (bench/nn_bench step_gemm m=10). Every row's sum
// runs over k in the same order in every block size, so a session's result does not depend
// on the batch it was stepped in.
template <int Q>
void Panels(const float* x, int64_t ldx, int64_t n, const float* w, int64_t K, float* y,
            int64_t ldy, int last, bool accumulate) {
  static constexpr std::array<BlockFn, kMaxRows + 1> kBlocks =
      Blocks<Q>(std::make_integer_sequence<int, kMaxRows>{});
  const int64_t blocks = (n + kMaxRows - 1) / kMaxRows;
  for (int64_t i = 0, b = 0; i < blocks; ++i) {
    const int64_t rows = (n - b) / (blocks - i);
    kBlocks[rows](x + b * ldx, ldx, w, K, y + b * ldy, ldy, last, accumulate);
    b += rows;
  }
}

}  // namespace

PackedMatrix::PackedMatrix(const Mat& w)
    : k_(w.rows()), n_(w.cols()), panels_((w.cols() + kLanes - 1) / kLanes) {
  data_.assign(static_cast<size_t>(panels_ * k_ * kLanes), 0.f);
  for (int64_t p = 0; p < panels_; ++p) {
    for (int64_t k = 0; k < k_; ++k) {
      for (int j = 0; j < kLanes; ++j) {
        const int64_t c = p * kLanes + j;
        if (c < n_) data_[static_cast<size_t>((p * k_ + k) * kLanes + j)] = w(k, c);
      }
    }
  }
}

void PackedMatrix::Multiply(const float* x, int64_t ldx, int64_t n, float* y, int64_t ldy,
                            bool accumulate) const {
  if (n <= 0 || n_ == 0) return;
  if (k_ == 0) {  // an empty sum
    if (!accumulate) {
      for (int64_t r = 0; r < n; ++r) std::memset(y + r * ldy, 0, sizeof(float) * n_);
    }
    return;
  }
  // Pairs of panels (32 columns: 8 x 2 accumulators and 2 weight registers), then the odd one.
  int64_t p = 0;
  for (; p + 2 <= panels_; p += 2) {
    const int last = static_cast<int>(std::min<int64_t>(kLanes, n_ - (p + 1) * kLanes));
    Panels<2>(x, ldx, n, data_.data() + p * k_ * kLanes, k_, y + p * kLanes, ldy, last, accumulate);
  }
  if (p < panels_) {
    const int last = static_cast<int>(n_ - p * kLanes);
    Panels<1>(x, ldx, n, data_.data() + p * k_ * kLanes, k_, y + p * kLanes, ldy, last, accumulate);
  }
}

void PackedMatrix::Multiply(const Mat& x, Mat* y) const {
  y->resize(x.rows(), n_);
  Multiply(x.data(), x.cols(), x.rows(), y->data(), n_, /*accumulate=*/false);
}

}  // namespace mixmatch::nn
