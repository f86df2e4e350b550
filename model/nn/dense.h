// Dense (linear) layer, element-wise activations and row softmax.
//
// Dimensions: N = rows (T*B for sequences, B for single frames), C = input channels,
// O = output channels.
//
// Conventions of every Forward/Backward pair in model/nn:
//   - Forward computes outputs (and fills a cache where backward needs more than the inputs).
//   - Backward ACCUMULATES (+=) into the parameter gradients, which have the same layout as the
//     parameters (the same struct type); a training step starts with ZeroGrad.
//   - Backward OVERWRITES the input gradients (dx); pass nullptr to skip them.
#ifndef MIXMATCH_MODEL_NN_DENSE_H_
#define MIXMATCH_MODEL_NN_DENSE_H_

#include <vector>

#include "absl/status/status.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

template <typename S>
struct DenseParams {
  MatT<S> w;  // (C, O)
  MatT<S> b;  // (1, O)

  // Zero-filled parameters (also the layout of the gradients).
  static DenseParams Zeros(int in_dim, int out_dim);
  // Glorot-uniform kernel, zero bias (Keras defaults).
  static DenseParams Init(int in_dim, int out_dim, Rng* rng);
  int in_dim() const { return static_cast<int>(w.rows()); }
  int out_dim() const { return static_cast<int>(w.cols()); }
  std::vector<NamedTensor<S>> Tensors() { return {{"w", &w}, {"b", &b}}; }
};

// y = x w + b.  x (N, C) -> y (N, O). InvalidArgument when x has not C columns.
template <typename S>
absl::Status DenseForward(const DenseParams<S>& p, const MatT<S>& x, MatT<S>* y);
// dy (N, O) -> grads->w += x^T dy, grads->b += colsum(dy), *dx = dy w^T (N, C).
// REQUIRES: x and dy as in the forward call.
template <typename S>
void DenseBackward(const DenseParams<S>& p, const MatT<S>& x, const MatT<S>& dy,
                   DenseParams<S>* grads, NoDeduce<MatT<S>>* dx);

enum class Activation { kLinear, kTanh, kSigmoid, kRelu };

// y = f(x) element-wise; y may alias x.
template <typename S>
void ActivationForward(Activation a, const MatT<S>& x, MatT<S>* y);
// dx = dy * f'(x), computed from the forward OUTPUT y (all four have that form); dx may alias dy.
template <typename S>
void ActivationBackward(Activation a, const MatT<S>& y, const MatT<S>& dy, MatT<S>* dx);

// Softmax over each row (max-subtracted). x (N, K) -> p (N, K); p may alias x.
template <typename S>
void SoftmaxRowsForward(const MatT<S>& x, MatT<S>* p);
// dx = p * (dp - rowsum(dp * p)).
template <typename S>
void SoftmaxRowsBackward(const MatT<S>& p, const MatT<S>& dp, MatT<S>* dx);

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_DENSE_H_
