// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/tensor.h"

#include <algorithm>
#include <cmath>

#include "Eigen/QR"
#include "absl/strings/str_format.h"

namespace mixmatch::nn {

absl::Status CheckSequence(const char* what, int64_t rows, absl::Span<const int> lengths, int* T) {
  const int64_t B = static_cast<int64_t>(lengths.size());
  if (B == 0) return absl::InvalidArgumentError(absl::StrFormat("%s: empty batch", what));
  if (rows % B != 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %d rows is not a multiple of batch %d", what, rows, B));
  }
  const int64_t frames = rows / B;
  for (int64_t b = 0; b < B; ++b) {
    if (lengths[b] < 0 || lengths[b] > frames) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: length %d of sequence %d outside [0, %d]", what, lengths[b], b, frames));
    }
  }
  if (T != nullptr) *T = static_cast<int>(frames);
  return absl::OkStatus();
}

absl::Status CheckShape(const char* what, int64_t got_rows, int64_t got_cols, int64_t rows,
                        int64_t cols) {
  if (got_rows == rows && got_cols == cols) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat("%s: shape (%d, %d), expected (%d, %d)", what,
                                                    got_rows, got_cols, rows, cols));
}

template <typename S>
void ReverseWithinLengths(const MatT<S>& x, absl::Span<const int> lengths, MatT<S>* out) {
  const int B = static_cast<int>(lengths.size());
  const int T = static_cast<int>(x.rows()) / B;
  out->setZero(x.rows(), x.cols());
  for (int b = 0; b < B; ++b) {
    const int len = lengths[b];
    for (int t = 0; t < len; ++t) out->row(t * B + b) = x.row((len - 1 - t) * B + b);
  }
  (void)T;
}

namespace {
uint64_t SplitMix64(uint64_t* x) {
  uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
}  // namespace

Rng::Rng(uint64_t seed) {
  for (auto& s : s_) s = SplitMix64(&seed);
}

uint64_t Rng::Next() {
  const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = Rotl(s_[3], 45);
  return result;
}

double Rng::Uniform() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }

double Rng::Normal() {
  double u1 = Uniform();
  while (u1 <= 0.0) u1 = Uniform();
  const double u2 = Uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

template <typename S>
void GlorotUniform(MatT<S>* w, Rng* rng) {
  const double limit = std::sqrt(6.0 / static_cast<double>(w->rows() + w->cols()));
  UniformInit(w, -limit, limit, rng);
}

template <typename S>
void UniformInit(MatT<S>* w, double lo, double hi, Rng* rng) {
  for (int64_t i = 0; i < w->size(); ++i) w->data()[i] = static_cast<S>(rng->Uniform(lo, hi));
}

template <typename S>
void Orthogonal(MatT<S>* w, Rng* rng) {
  const int64_t rows = w->rows(), cols = w->cols();
  const int64_t big = std::max(rows, cols), small = std::min(rows, cols);
  Eigen::MatrixXd a(big, small);
  for (int64_t i = 0; i < big; ++i) {
    for (int64_t j = 0; j < small; ++j) a(i, j) = rng->Normal();
  }
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(big, small);
  const Eigen::MatrixXd r = qr.matrixQR();
  for (int64_t j = 0; j < small; ++j) {
    if (r(j, j) < 0) q.col(j) *= -1.0;  // unique Q, as numpy's recipe in Keras does
  }
  if (rows >= cols) {
    *w = q.cast<S>();
  } else {
    *w = q.transpose().cast<S>();
  }
}

#define MIXMATCH_INSTANTIATE(S)                                                           \
  template void ReverseWithinLengths<S>(const MatT<S>&, absl::Span<const int>, MatT<S>*); \
  template void GlorotUniform<S>(MatT<S>*, Rng*);                                         \
  template void Orthogonal<S>(MatT<S>*, Rng*);                                            \
  template void UniformInit<S>(MatT<S>*, double, double, Rng*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
