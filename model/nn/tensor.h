// Tensor types, sequence layout and seeded initialisers shared by every layer of the engine.
//
// Dimension legend used across model/nn:
//   T = frames, B = batch (sequences), C = input channels, H = LSTM hidden units,
//   N = rows of a 2-D tensor (T*B for sequences), O = output channels.
//
// Sequence layout (every layer): time-major, row-major matrices of shape (T*B, C): row t*B + b is
// batch item b at frame t. Per-sequence lengths (B) say which frames are valid; the valid frames
// of item b are the prefix [0, len_b). Masks are (T, B) matrices of 0/1 (MaskFromLengths).
//
// Layers are templates on the scalar S: float for training and serving, double for the
// finite-difference gradient checks. Both are instantiated in the .cc files.
#ifndef MIXMATCH_MODEL_NN_TENSOR_H_
#define MIXMATCH_MODEL_NN_TENSOR_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/types/span.h"

namespace mixmatch::nn {

template <typename S>
using MatT = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Mat = MatT<float>;
using MatD = MatT<double>;

// Optional pointer arguments use NoDeduce so that nullptr can be passed without naming S.
template <typename T>
struct NoDeduceT {
  using type = T;
};
template <typename T>
using NoDeduce = typename NoDeduceT<T>::type;

// A named reference to one parameter tensor of a layer (for registries and checkpoints).
template <typename S>
struct NamedTensor {
  std::string name;
  MatT<S>* tensor;
};

// (T, B) mask with 1 on frames [0, len_b) of column b, 0 elsewhere.
// REQUIRES: 0 <= lengths[b] <= T.
template <typename S>
MatT<S> MaskFromLengths(absl::Span<const int> lengths, int T) {
  MatT<S> m = MatT<S>::Zero(T, static_cast<int>(lengths.size()));
  for (int b = 0; b < static_cast<int>(lengths.size()); ++b) {
    for (int t = 0; t < lengths[b] && t < T; ++t) m(t, b) = S(1);
  }
  return m;
}

// Lengths back from a prefix mask (T, B): the number of ones in each column.
template <typename S>
std::vector<int> LengthsFromMask(const MatT<S>& mask) {
  std::vector<int> lengths(mask.cols(), 0);
  for (int b = 0; b < mask.cols(); ++b) {
    for (int t = 0; t < mask.rows(); ++t) lengths[b] += mask(t, b) > S(0.5) ? 1 : 0;
  }
  return lengths;
}

// OK when x has T*B rows (B = lengths.size()) and each length lies in [0, T]; InvalidArgument
// naming `what` otherwise. Sets *T when non-null.
absl::Status CheckSequence(const char* what, int64_t rows, absl::Span<const int> lengths, int* T);
// InvalidArgument unless m is (rows, cols).
absl::Status CheckShape(const char* what, int64_t got_rows, int64_t got_cols, int64_t rows,
                        int64_t cols);

// Row-wise reversal of each sequence within its valid prefix: out row t*B + b is x row
// (len_b - 1 - t)*B + b for t < len_b and zero for padded frames. Its own inverse on valid rows.
template <typename S>
void ReverseWithinLengths(const MatT<S>& x, absl::Span<const int> lengths, MatT<S>* out);

// Deterministic, platform-independent random numbers (xoshiro256** seeded through splitmix64).
// The standard library's distributions differ between implementations, so they are not used.
// Thread safety: none; one Rng per thread.
class Rng {
 public:
  explicit Rng(uint64_t seed);
  uint64_t Next();
  double Uniform();                     // [0, 1), 53 random bits
  double Uniform(double lo, double hi)  // [lo, hi)
  {
    return lo + (hi - lo) * Uniform();
  }
  double Normal();  // standard normal (Box-Muller, no caching)

 private:
  uint64_t s_[4];
};

// Keras glorot_uniform: U(-l, l) with l = sqrt(6 / (fan_in + fan_out)), fan_in = rows,
// fan_out = cols of the (in, out) kernel.
template <typename S>
void GlorotUniform(MatT<S>* w, Rng* rng);
// Keras orthogonal (gain 1): rows (or columns, whichever are fewer) orthonormal.
template <typename S>
void Orthogonal(MatT<S>* w, Rng* rng);
// Uniform in [lo, hi).
template <typename S>
void UniformInit(MatT<S>* w, double lo, double hi, Rng* rng);

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_TENSOR_H_
