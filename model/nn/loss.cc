// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/loss.h"

#include <algorithm>
#include <cmath>

namespace mixmatch::nn {

template <typename S>
S SoftmaxCrossEntropy(const MatT<S>& logits, const MatT<S>& targets,
                      absl::Span<const S> class_weights, NoDeduce<MatT<S>>* grad) {
  const int64_t B = logits.rows(), K = logits.cols();
  if (grad != nullptr) grad->setZero(B, K);
  double total = 0;
  for (int64_t b = 0; b < B; ++b) {
    const double mx = logits.row(b).maxCoeff();
    double z = 0;
    for (int64_t k = 0; k < K; ++k) z += std::exp(static_cast<double>(logits(b, k)) - mx);
    const double lse = mx + std::log(z);
    int64_t arg = 0;
    double tsum = 0, ce = 0;
    for (int64_t k = 0; k < K; ++k) {
      if (targets(b, k) > targets(b, arg)) arg = k;
      tsum += targets(b, k);
      ce -= targets(b, k) * (static_cast<double>(logits(b, k)) - lse);
    }
    const double w = class_weights.empty() ? 1.0 : static_cast<double>(class_weights[arg]);
    total += w * ce;
    if (grad != nullptr) {
      for (int64_t k = 0; k < K; ++k) {
        const double p = std::exp(static_cast<double>(logits(b, k)) - lse);
        (*grad)(b, k) = static_cast<S>(w * (p * tsum - targets(b, k)) / B);
      }
    }
  }
  return static_cast<S>(total / B);
}

namespace {

template <typename S>
double Normaliser(const MatT<S>& mask, int64_t C, Reduction r) {
  if (r == Reduction::kSumPerSequence) return static_cast<double>(mask.cols());
  const double n = mask.sum() * static_cast<double>(C);
  return n > 0 ? n : 0;
}

// The normaliser of a masked loss over pred's channels; *grad (when non-null) zeroed to pred's
// shape.
template <typename S>
double StartMaskedLoss(const MatT<S>& pred, const MatT<S>& mask, Reduction r, MatT<S>* grad) {
  if (grad != nullptr) grad->setZero(pred.rows(), pred.cols());
  return Normaliser(mask, pred.cols(), r);
}

// Calls f(r, w) for every valid row r = t * B + b of a (T*B, C) sequence, w = mask(t, b).
template <typename S, typename F>
void ForEachValidRow(const MatT<S>& mask, F f) {
  const int64_t T = mask.rows(), B = mask.cols();
  for (int64_t t = 0; t < T; ++t) {
    for (int64_t b = 0; b < B; ++b) {
      if (mask(t, b) != S(0)) f(t * B + b, static_cast<double>(mask(t, b)));
    }
  }
}

template <typename S, typename F, typename G>
S MaskedElementwise(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask,
                    Reduction reduction, MatT<S>* grad, F value, G deriv) {
  const int64_t C = pred.cols();
  const double norm = StartMaskedLoss(pred, mask, reduction, grad);
  if (norm <= 0) return S(0);
  double total = 0;
  ForEachValidRow<S>(mask, [&](int64_t r, double w) {
    for (int64_t c = 0; c < C; ++c) {
      const double d = static_cast<double>(pred(r, c)) - target(r, c);
      total += w * value(d);
      if (grad != nullptr) (*grad)(r, c) = static_cast<S>(w * deriv(d) / norm);
    }
  });
  return static_cast<S>(total / norm);
}

}  // namespace

template <typename S>
S L1Loss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, Reduction reduction,
         NoDeduce<MatT<S>>* grad) {
  return MaskedElementwise<S>(
      pred, target, mask, reduction, grad, [](double d) { return std::abs(d); },
      [](double d) { return d > 0 ? 1.0 : (d < 0 ? -1.0 : 0.0); });
}

template <typename S>
S MappedL1Loss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, const MatT<S>& maps,
               Reduction reduction, NoDeduce<MatT<S>>* grad) {
  const int64_t C = pred.cols();
  const double norm = StartMaskedLoss(pred, mask, reduction, grad);
  if (norm <= 0) return S(0);
  double total = 0;
  ForEachValidRow<S>(mask, [&](int64_t r, double w) {
    for (int64_t j = 0; j + 2 < C; j += 3) {
      double e[3], sign[3];
      for (int k = 0; k < 3; ++k) e[k] = static_cast<double>(pred(r, j + k)) - target(r, j + k);
      for (int i = 0; i < 3; ++i) {
        double m = 0;
        for (int k = 0; k < 3; ++k) m += static_cast<double>(maps(r, 3 * i + k)) * e[k];
        total += w * std::abs(m);
        sign[i] = m > 0 ? 1.0 : (m < 0 ? -1.0 : 0.0);
      }
      if (grad == nullptr) continue;
      for (int k = 0; k < 3; ++k) {
        double g = 0;
        for (int i = 0; i < 3; ++i) g += static_cast<double>(maps(r, 3 * i + k)) * sign[i];
        (*grad)(r, j + k) = static_cast<S>(w * g / norm);
      }
    }
  });
  return static_cast<S>(total / norm);
}

template <typename S>
S MseLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, Reduction reduction,
          NoDeduce<MatT<S>>* grad) {
  return MaskedElementwise<S>(
      pred, target, mask, reduction, grad, [](double d) { return d * d; },
      [](double d) { return 2 * d; });
}

template <typename S>
S BoneLengthLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask,
                 absl::Span<const std::pair<int, int>> bones, NoDeduce<MatT<S>>* grad) {
  const int64_t T = mask.rows(), B = mask.cols();
  if (grad != nullptr) grad->setZero(pred.rows(), pred.cols());
  double total = 0;
  for (int64_t b = 0; b < B; ++b) {
    double frames = 0;
    for (int64_t t = 0; t < T; ++t) frames += mask(t, b) != S(0) ? 1 : 0;
    if (frames == 0) continue;
    const double scale = 1.0 / (frames * static_cast<double>(B));
    for (int64_t t = 0; t < T; ++t) {
      if (mask(t, b) == S(0)) continue;
      const int64_t r = t * B + b;
      for (const auto& [child, parent] : bones) {
        double dt[3], dp[3], lt = 0, lp = 0;
        for (int k = 0; k < 3; ++k) {
          dt[k] = static_cast<double>(target(r, 3 * child + k)) - target(r, 3 * parent + k);
          dp[k] = static_cast<double>(pred(r, 3 * child + k)) - pred(r, 3 * parent + k);
          lt += dt[k] * dt[k];
          lp += dp[k] * dp[k];
        }
        lt = std::sqrt(lt);
        lp = std::sqrt(lp);
        if (lt < 1e-8) continue;
        total += std::abs(lt - lp) / lt * scale;
        if (grad != nullptr && lp > 0) {
          // d|lt - lp|/lt / d lp = -sign(lt - lp) / lt;  d lp / d child = dp / lp.
          const double g = (lt > lp ? -1.0 : (lt < lp ? 1.0 : 0.0)) / lt * scale / lp;
          for (int k = 0; k < 3; ++k) {
            (*grad)(r, 3 * child + k) += static_cast<S>(g * dp[k]);
            (*grad)(r, 3 * parent + k) -= static_cast<S>(g * dp[k]);
          }
        }
      }
    }
  }
  return static_cast<S>(total);
}

template <typename S>
S ContinuityLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask,
                 ContinuityMode mode, NoDeduce<MatT<S>>* grad) {
  constexpr double kEps = 1e-7;
  const int64_t T = mask.rows(), B = mask.cols(), J = pred.cols() / 3;
  if (grad != nullptr) grad->setZero(pred.rows(), pred.cols());
  const double scale = 1.0 / static_cast<double>(B);
  const bool diff = mode == ContinuityMode::kVelocityDifference;
  double total = 0;
  for (int64_t t = 1; t < T; ++t) {
    for (int64_t b = 0; b < B; ++b) {
      if (mask(t, b) == S(0) || mask(t - 1, b) == S(0)) continue;
      const int64_t r = t * B + b, rp = r - B;
      for (int64_t j = 0; j < J; ++j) {
        double v[3], n2 = kEps;
        for (int k = 0; k < 3; ++k) {
          const int64_t c = 3 * j + k;
          v[k] = static_cast<double>(pred(r, c)) - pred(rp, c);
          if (diff) v[k] -= static_cast<double>(target(r, c)) - target(rp, c);
          n2 += v[k] * v[k];
        }
        const double n = std::sqrt(n2);
        total += n * scale;
        if (grad != nullptr) {
          for (int k = 0; k < 3; ++k) {
            const double g = v[k] / n * scale;
            (*grad)(r, 3 * j + k) += static_cast<S>(g);
            (*grad)(rp, 3 * j + k) -= static_cast<S>(g);
          }
        }
      }
    }
  }
  return static_cast<S>(total);
}

#define MIXMATCH_INSTANTIATE(S)                                                                \
  template S SoftmaxCrossEntropy<S>(const MatT<S>&, const MatT<S>&, absl::Span<const S>,       \
                                    MatT<S>*);                                                 \
  template S L1Loss<S>(const MatT<S>&, const MatT<S>&, const MatT<S>&, Reduction, MatT<S>*);   \
  template S MseLoss<S>(const MatT<S>&, const MatT<S>&, const MatT<S>&, Reduction, MatT<S>*);  \
  template S MappedL1Loss<S>(const MatT<S>&, const MatT<S>&, const MatT<S>&, const MatT<S>&,   \
                             Reduction, MatT<S>*);                                             \
  template S BoneLengthLoss<S>(const MatT<S>&, const MatT<S>&, const MatT<S>&,                 \
                               absl::Span<const std::pair<int, int>>, MatT<S>*);               \
  template S ContinuityLoss<S>(const MatT<S>&, const MatT<S>&, const MatT<S>&, ContinuityMode, \
                               MatT<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
