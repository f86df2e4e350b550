// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/dense.h"

#include <cmath>

namespace mixmatch::nn {

template <typename S>
DenseParams<S> DenseParams<S>::Zeros(int in_dim, int out_dim) {
  DenseParams p;
  p.w = MatT<S>::Zero(in_dim, out_dim);
  p.b = MatT<S>::Zero(1, out_dim);
  return p;
}

template <typename S>
DenseParams<S> DenseParams<S>::Init(int in_dim, int out_dim, Rng* rng) {
  DenseParams p = Zeros(in_dim, out_dim);
  GlorotUniform(&p.w, rng);
  return p;
}

template <typename S>
absl::Status DenseForward(const DenseParams<S>& p, const MatT<S>& x, MatT<S>* y) {
  if (x.cols() != p.w.rows()) {
    return CheckShape("DenseForward x", x.rows(), x.cols(), x.rows(), p.w.rows());
  }
  y->resize(x.rows(), p.w.cols());
  y->noalias() = x * p.w;
  y->rowwise() += p.b.row(0);
  return absl::OkStatus();
}

template <typename S>
void DenseBackward(const DenseParams<S>& p, const MatT<S>& x, const MatT<S>& dy,
                   DenseParams<S>* grads, NoDeduce<MatT<S>>* dx) {
  grads->w.noalias() += x.transpose() * dy;
  grads->b += dy.colwise().sum();
  if (dx != nullptr) {
    dx->resize(x.rows(), x.cols());
    dx->noalias() = dy * p.w.transpose();
  }
}

template <typename S>
void ActivationForward(Activation a, const MatT<S>& x, MatT<S>* y) {
  switch (a) {
    case Activation::kLinear:
      if (y != &x) *y = x;
      return;
    case Activation::kTanh:
      *y = x.array().tanh();
      return;
    case Activation::kSigmoid:
      *y = (S(1) + (-x.array()).exp()).inverse();
      return;
    case Activation::kRelu:
      *y = x.array().max(S(0));
      return;
  }
}

template <typename S>
void ActivationBackward(Activation a, const MatT<S>& y, const MatT<S>& dy, MatT<S>* dx) {
  switch (a) {
    case Activation::kLinear:
      if (dx != &dy) *dx = dy;
      return;
    case Activation::kTanh:
      *dx = dy.array() * (S(1) - y.array().square());
      return;
    case Activation::kSigmoid:
      *dx = dy.array() * y.array() * (S(1) - y.array());
      return;
    case Activation::kRelu:
      *dx = (y.array() > S(0)).select(dy, S(0));
      return;
  }
}

template <typename S>
void SoftmaxRowsForward(const MatT<S>& x, MatT<S>* p) {
  MatT<S> out(x.rows(), x.cols());
  for (int64_t r = 0; r < x.rows(); ++r) {
    const S m = x.row(r).maxCoeff();
    out.row(r) = (x.row(r).array() - m).exp();
    out.row(r) /= out.row(r).sum();
  }
  *p = std::move(out);
}

template <typename S>
void SoftmaxRowsBackward(const MatT<S>& p, const MatT<S>& dp, MatT<S>* dx) {
  MatT<S> out(p.rows(), p.cols());
  for (int64_t r = 0; r < p.rows(); ++r) {
    const S dot = (p.row(r).array() * dp.row(r).array()).sum();
    out.row(r) = p.row(r).array() * (dp.row(r).array() - dot);
  }
  *dx = std::move(out);
}

#define MIXMATCH_INSTANTIATE(S)                                                              \
  template struct DenseParams<S>;                                                            \
  template absl::Status DenseForward<S>(const DenseParams<S>&, const MatT<S>&, MatT<S>*);    \
  template void DenseBackward<S>(const DenseParams<S>&, const MatT<S>&, const MatT<S>&,      \
                                 DenseParams<S>*, MatT<S>*);                                 \
  template void ActivationForward<S>(Activation, const MatT<S>&, MatT<S>*);                  \
  template void ActivationBackward<S>(Activation, const MatT<S>&, const MatT<S>&, MatT<S>*); \
  template void SoftmaxRowsForward<S>(const MatT<S>&, MatT<S>*);                             \
  template void SoftmaxRowsBackward<S>(const MatT<S>&, const MatT<S>&, MatT<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
