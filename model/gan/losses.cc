// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/losses.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "model/util/json_fields.h"

namespace mixmatch::gan {

absl::Status LossConfig::Validate() const {
  if (lambda_adv < 0 || lambda_b < 0 || lambda_c < 0 || lambda_1 < 0 || lambda_2 < 0) {
    return absl::InvalidArgumentError("loss: weights must be >= 0");
  }
  return absl::OkStatus();
}

namespace {

const char* ContinuityName(nn::ContinuityMode m) {
  return m == nn::ContinuityMode::kVelocityMagnitude ? "velocity_magnitude" : "velocity_difference";
}

absl::StatusOr<nn::ContinuityMode> ParseContinuity(const std::string& name) {
  if (name == "velocity_magnitude") return nn::ContinuityMode::kVelocityMagnitude;
  if (name == "velocity_difference") return nn::ContinuityMode::kVelocityDifference;
  return absl::InvalidArgumentError(
      "loss.continuity must be velocity_magnitude or velocity_difference");
}

template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Number("lambda_adv", &c.lambda_adv);
  f.Number("lambda_b", &c.lambda_b);
  f.Number("lambda_c", &c.lambda_c);
  f.Number("lambda_1", &c.lambda_1);
  f.Number("lambda_2", &c.lambda_2, /*write=*/c.lambda_2 > 0);
  f.Bool("use_discriminator", &c.use_discriminator);
  f.Bool("use_bone", &c.use_bone);
  f.Bool("use_continuity", &c.use_continuity);
  f.Enum("continuity", &c.continuity, ContinuityName, ParseContinuity);
}

}  // namespace

Json LossConfig::ToJson() const {
  JsonWriter w;
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<LossConfig> LossConfig::FromJson(const Json& j) {
  LossConfig c;
  JsonFields f(j, "loss");
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

template <typename S>
LossTerms ReconstructionLoss(const LossConfig& c, const MatT<S>& pred, const MatT<S>& target,
                             const MatT<S>& mask, absl::Span<const std::pair<int, int>> bones,
                             nn::NoDeduce<MatT<S>>* grad, const nn::NoDeduce<MatT<S>>* l1_maps) {
  LossTerms terms;
  MatT<S> g;
  MatT<S>* gp = grad != nullptr ? &g : nullptr;
  if (grad != nullptr) grad->setZero(pred.rows(), pred.cols());
  terms.l1 =
      l1_maps != nullptr
          ? nn::MappedL1Loss(pred, target, mask, *l1_maps, nn::Reduction::kSumPerSequence, gp)
          : nn::L1Loss(pred, target, mask, nn::Reduction::kSumPerSequence, gp);
  terms.total += c.lambda_1 * terms.l1;
  if (grad != nullptr) *grad += S(c.lambda_1) * g;
  if (c.lambda_2 > 0) {
    terms.l2 = nn::MseLoss(pred, target, mask, nn::Reduction::kSumPerSequence, gp);
    terms.total += c.lambda_2 * terms.l2;
    if (grad != nullptr) *grad += S(c.lambda_2) * g;
  }
  if (c.use_bone) {
    terms.bone = nn::BoneLengthLoss(pred, target, mask, bones, gp);
    terms.total += c.lambda_b * terms.bone;
    if (grad != nullptr) *grad += S(c.lambda_b) * g;
  }
  if (c.use_continuity) {
    terms.continuity = nn::ContinuityLoss(pred, target, mask, c.continuity, gp);
    terms.total += c.lambda_c * terms.continuity;
    if (grad != nullptr) *grad += S(c.lambda_c) * g;
  }
  return terms;
}

namespace {

// The loss of D's logits (B, num_logits) against class targets (B, N + 1) and, with the binary
// head, the real/fake target; *d_logits (when non-null) = its gradient.
template <typename S>
S HeadLoss(const DiscriminatorConfig& dc, const MatT<S>& logits, const MatT<S>& targets,
           const std::vector<S>& w, bool is_real, MatT<S>* d_logits) {
  if (!dc.binary_head) return nn::SoftmaxCrossEntropy<S>(logits, targets, w, d_logits);
  const int K = dc.num_classes + 1;
  const int B = static_cast<int>(logits.rows());
  const MatT<S> cls = logits.leftCols(K);
  MatT<S> d_cls;
  S loss = nn::SoftmaxCrossEntropy<S>(cls, targets, w, d_logits ? &d_cls : nullptr);
  // BCE with logit z and target y: softplus(z) - y z, stable as max(z, 0) + log1p(exp(-|z|)).
  const S y = is_real ? S(1) : S(0);
  const S scale = S(dc.binary_weight) / B;
  if (d_logits != nullptr) d_logits->resize(B, K + 1);
  S bce = 0;
  for (int b = 0; b < B; ++b) {
    const S z = logits(b, K);
    bce += std::max(z, S(0)) + std::log1p(std::exp(-std::abs(z))) - y * z;
    if (d_logits != nullptr) (*d_logits)(b, K) = scale * (S(1) / (S(1) + std::exp(-z)) - y);
  }
  if (d_logits != nullptr) d_logits->leftCols(K) = d_cls;
  return loss + scale * bce;
}

}  // namespace

template <typename S>
absl::StatusOr<double> GeneratorAdversarialLoss(const DiscriminatorConfig& dc,
                                                const DiscriminatorParams<S>& dp,
                                                const MatT<S>& fake, absl::Span<const int> lengths,
                                                absl::Span<const int> classes, S scale,
                                                nn::NoDeduce<MatT<S>>* d_fake) {
  MatT<S> logits, d_logits;
  DiscriminatorCache<S> cache;
  if (auto s = DiscriminatorForward(dc, dp, fake, lengths, &logits, &cache); !s.ok()) return s;
  const MatT<S> targets = RealTargets<S>(dc, classes);
  const std::vector<S> w = ClassWeights<S>(dc, classes);
  const S loss =
      HeadLoss<S>(dc, logits, targets, w, /*is_real=*/true, d_fake ? &d_logits : nullptr);
  if (d_fake != nullptr) {
    d_logits *= scale;
    DiscriminatorBackward<S>(dc, dp, cache, d_logits, nullptr, d_fake);
  }
  return static_cast<double>(loss);
}

template <typename S>
absl::StatusOr<double> GeneratorClassLoss(const DiscriminatorConfig& dc,
                                          const DiscriminatorParams<S>& dp, const MatT<S>& fake,
                                          absl::Span<const int> lengths, const MatT<S>& targets,
                                          S scale, nn::NoDeduce<MatT<S>>* d_fake) {
  const int N = dc.num_classes;
  if (targets.rows() != static_cast<int>(lengths.size()) || targets.cols() != N) {
    return absl::InvalidArgumentError("GeneratorClassLoss: targets must be (B, num_classes)");
  }
  MatT<S> logits;
  DiscriminatorCache<S> cache;
  if (auto s = DiscriminatorForward(dc, dp, fake, lengths, &logits, &cache); !s.ok()) return s;
  const MatT<S> real_logits = logits.leftCols(N);
  MatT<S> d_real;
  const S loss = nn::SoftmaxCrossEntropy<S>(real_logits, targets, {}, d_fake ? &d_real : nullptr);
  if (d_fake != nullptr) {
    MatT<S> d_logits = MatT<S>::Zero(logits.rows(), logits.cols());
    d_logits.leftCols(N) = scale * d_real;
    DiscriminatorBackward<S>(dc, dp, cache, d_logits, nullptr, d_fake);
  }
  return static_cast<double>(loss);
}

template <typename S>
absl::StatusOr<double> DiscriminatorPass(const DiscriminatorConfig& dc,
                                         const DiscriminatorParams<S>& dp, const MatT<S>& x,
                                         absl::Span<const int> lengths, const MatT<S>& targets,
                                         const std::vector<S>& w, bool is_real,
                                         DiscriminatorParams<S>* grads) {
  MatT<S> logits, d_logits;
  DiscriminatorCache<S> cache;
  if (auto s = DiscriminatorForward(dc, dp, x, lengths, &logits, &cache); !s.ok()) return s;
  const S loss = HeadLoss<S>(dc, logits, targets, w, is_real, grads ? &d_logits : nullptr);
  if (grads != nullptr) DiscriminatorBackward<S>(dc, dp, cache, d_logits, grads, nullptr);
  return static_cast<double>(loss);
}

template <typename S>
absl::StatusOr<DiscriminatorLossTerms> DiscriminatorLoss(const DiscriminatorConfig& dc,
                                                         const DiscriminatorParams<S>& dp,
                                                         const MatT<S>& real, const MatT<S>& fake,
                                                         absl::Span<const int> lengths,
                                                         absl::Span<const int> classes,
                                                         DiscriminatorParams<S>* grads) {
  DiscriminatorLossTerms terms;
  const std::vector<S> w = ClassWeights<S>(dc, classes);
  const int B = static_cast<int>(lengths.size());
  auto r = DiscriminatorPass<S>(dc, dp, real, lengths, RealTargets<S>(dc, classes), w, true, grads);
  if (!r.ok()) return r.status();
  auto f = DiscriminatorPass<S>(dc, dp, fake, lengths, FakeTargets<S>(dc, B), w, false, grads);
  if (!f.ok()) return f.status();
  terms.real = *r;
  terms.fake = *f;
  terms.total = terms.real + terms.fake;
  return terms;
}

#define MIXMATCH_INSTANTIATE(S)                                                                   \
  template LossTerms ReconstructionLoss<S>(const LossConfig&, const MatT<S>&, const MatT<S>&,     \
                                           const MatT<S>&, absl::Span<const std::pair<int, int>>, \
                                           MatT<S>*, const MatT<S>*);                             \
  template absl::StatusOr<double> GeneratorAdversarialLoss<S>(                                    \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const MatT<S>&,                  \
      absl::Span<const int>, absl::Span<const int>, S, MatT<S>*);                                 \
  template absl::StatusOr<double> GeneratorClassLoss<S>(                                          \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const MatT<S>&,                  \
      absl::Span<const int>, const MatT<S>&, S, MatT<S>*);                                        \
  template absl::StatusOr<double> DiscriminatorPass<S>(                                           \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const MatT<S>&,                  \
      absl::Span<const int>, const MatT<S>&, const std::vector<S>&, bool,                         \
      DiscriminatorParams<S>*);                                                                   \
  template absl::StatusOr<DiscriminatorLossTerms> DiscriminatorLoss<S>(                           \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const MatT<S>&, const MatT<S>&,  \
      absl::Span<const int>, absl::Span<const int>, DiscriminatorParams<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::gan
