// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/discriminator.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "model/util/json_fields.h"

namespace mixmatch::gan {

absl::Status DiscriminatorConfig::Validate() const {
  auto bad = [](const std::string& m) { return absl::InvalidArgumentError("discriminator: " + m); };
  if (num_joints <= 0) return bad("num_joints must be positive");
  if (num_classes <= 0) return bad("num_classes must be positive");
  if (hidden <= 0) return bad("hidden must be positive");
  if (layers <= 0) return bad("layers must be positive");
  if (max_frames <= 0) return bad("max_frames must be positive");
  if (!(fake_target >= 0 && fake_target <= 1)) return bad("fake_target must lie in [0, 1]");
  if (!(fake_weight > 0)) return bad("fake_weight must be positive");
  if (!(binary_weight >= 0)) return bad("binary_weight must be >= 0");
  return absl::OkStatus();
}

namespace {

template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Int("num_joints", &c.num_joints);
  f.Int("num_classes", &c.num_classes);
  f.Int("hidden", &c.hidden);
  f.Int("layers", &c.layers);
  f.Int("max_frames", &c.max_frames);
  f.Number("fake_target", &c.fake_target);
  f.Number("fake_weight", &c.fake_weight);
  f.Bool("binary_head", &c.binary_head);
  f.Number("binary_weight", &c.binary_weight);
}

}  // namespace

Json DiscriminatorConfig::ToJson() const {
  JsonWriter w;
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<DiscriminatorConfig> DiscriminatorConfig::FromJson(const Json& j) {
  DiscriminatorConfig c;
  JsonFields f(j, "discriminator");
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

template <typename S>
DiscriminatorParams<S> DiscriminatorParams<S>::Zeros(const DiscriminatorConfig& c) {
  DiscriminatorParams p;
  for (int l = 0; l < c.layers; ++l) {
    p.layers.push_back(
        nn::BiLstmParams<S>::Zeros(l == 0 ? 3 * c.num_joints : 2 * c.hidden, c.hidden));
  }
  p.head = nn::DenseParams<S>::Zeros(c.max_frames * 2 * c.hidden, c.num_classes + 1);
  if (c.binary_head) p.binary = nn::DenseParams<S>::Zeros(c.max_frames * 2 * c.hidden, 1);
  return p;
}

template <typename S>
DiscriminatorParams<S> DiscriminatorParams<S>::Init(const DiscriminatorConfig& c, nn::Rng* rng) {
  DiscriminatorParams p;
  for (int l = 0; l < c.layers; ++l) {
    p.layers.push_back(
        nn::BiLstmParams<S>::Init(l == 0 ? 3 * c.num_joints : 2 * c.hidden, c.hidden, rng));
  }
  p.head = nn::DenseParams<S>::Init(c.max_frames * 2 * c.hidden, c.num_classes + 1, rng);
  if (c.binary_head) p.binary = nn::DenseParams<S>::Init(c.max_frames * 2 * c.hidden, 1, rng);
  return p;
}

template <typename S>
std::vector<nn::NamedTensor<S>> DiscriminatorParams<S>::Tensors() {
  std::vector<nn::NamedTensor<S>> all;
  for (size_t l = 0; l < layers.size(); ++l) {
    for (auto& t : layers[l].Tensors()) {
      all.push_back({absl::StrCat("d/bilstm", l, "/", t.name), t.tensor});
    }
  }
  for (auto& t : head.Tensors()) all.push_back({"d/head/" + t.name, t.tensor});
  if (binary.w.size() > 0) {
    for (auto& t : binary.Tensors()) all.push_back({"d/binary/" + t.name, t.tensor});
  }
  return all;
}

template <typename S>
absl::Status DiscriminatorForward(const DiscriminatorConfig& c, const DiscriminatorParams<S>& p,
                                  const MatT<S>& x, absl::Span<const int> lengths, MatT<S>* logits,
                                  DiscriminatorCache<S>* cache) {
  int T = 0;
  if (auto s = nn::CheckSequence("DiscriminatorForward x", x.rows(), lengths, &T); !s.ok()) {
    return s;
  }
  if (T > c.max_frames) {
    return absl::InvalidArgumentError(
        absl::StrCat("DiscriminatorForward: ", T, " frames exceed max_frames ", c.max_frames));
  }
  if (auto s =
          nn::CheckShape("DiscriminatorForward x", x.rows(), x.cols(), x.rows(), 3 * c.num_joints);
      !s.ok()) {
    return s;
  }
  const int B = static_cast<int>(lengths.size());
  const int L = static_cast<int>(p.layers.size());
  const int F = 2 * c.hidden;
  cache->T = T;
  cache->B = B;
  cache->lengths.assign(lengths.begin(), lengths.end());
  cache->inputs.resize(L);
  cache->bi.resize(L);
  cache->inputs[0] = x;
  for (int l = 0; l < L; ++l) {
    MatT<S>* y = l + 1 < L ? &cache->inputs[l + 1] : &cache->top;
    if (auto s = nn::BiLstmForward(p.layers[l], cache->inputs[l], lengths, y, &cache->bi[l]);
        !s.ok()) {
      return s;
    }
  }
  logits->resize(B, c.num_classes + 1);
  logits->rowwise() = p.head.b.row(0);
  for (int t = 0; t < T; ++t) {
    logits->noalias() +=
        cache->top.middleRows(static_cast<int64_t>(t) * B, B) * p.head.w.middleRows(t * F, F);
  }
  if (c.binary_head) {
    MatT<S> r(B, 1);
    r.setConstant(p.binary.b(0, 0));
    for (int t = 0; t < T; ++t) {
      r.noalias() +=
          cache->top.middleRows(static_cast<int64_t>(t) * B, B) * p.binary.w.middleRows(t * F, F);
    }
    logits->conservativeResize(B, c.num_classes + 2);
    logits->col(c.num_classes + 1) = r.col(0);
  }
  return absl::OkStatus();
}

template <typename S>
void DiscriminatorBackward(const DiscriminatorConfig& c, const DiscriminatorParams<S>& p,
                           const DiscriminatorCache<S>& cache, const MatT<S>& d_logits,
                           DiscriminatorParams<S>* grads, nn::NoDeduce<MatT<S>>* dx) {
  const int T = cache.T, B = cache.B, F = 2 * c.hidden;
  const int L = static_cast<int>(p.layers.size());
  const int K = c.num_classes + 1;
  const auto d_cls = d_logits.leftCols(K);
  MatT<S> dy(static_cast<int64_t>(T) * B, F);
  for (int t = 0; t < T; ++t) {
    const auto yt = cache.top.middleRows(static_cast<int64_t>(t) * B, B);
    if (grads != nullptr) grads->head.w.middleRows(t * F, F).noalias() += yt.transpose() * d_cls;
    dy.middleRows(static_cast<int64_t>(t) * B, B).noalias() =
        d_cls * p.head.w.middleRows(t * F, F).transpose();
  }
  if (c.binary_head) {
    const auto d_r = d_logits.col(K);  // (B)
    for (int t = 0; t < T; ++t) {
      const auto yt = cache.top.middleRows(static_cast<int64_t>(t) * B, B);
      if (grads != nullptr) grads->binary.w.middleRows(t * F, F).noalias() += yt.transpose() * d_r;
      dy.middleRows(static_cast<int64_t>(t) * B, B).noalias() +=
          d_r * p.binary.w.middleRows(t * F, F).transpose();
    }
    if (grads != nullptr) grads->binary.b(0, 0) += d_r.sum();
  }
  // Padded frames' outputs are constant zeros: no gradient reaches them.
  for (int t = 0; t < T; ++t) {
    for (int b = 0; b < B; ++b) {
      if (t >= cache.lengths[b]) dy.row(static_cast<int64_t>(t) * B + b).setZero();
    }
  }
  if (grads != nullptr) grads->head.b += d_cls.colwise().sum();
  // Without grads (the generator's adversarial pass) only input gradients are computed.
  MatT<S> dx_l;
  for (int l = L - 1; l >= 0; --l) {
    nn::BiLstmParams<S>* g = grads != nullptr ? &grads->layers[l] : nullptr;
    const bool need_dx = l > 0 || dx != nullptr;
    nn::BiLstmBackward<S>(p.layers[l], cache.inputs[l], cache.bi[l], dy, nullptr, nullptr, nullptr,
                          nullptr, g, need_dx ? &dx_l : nullptr);
    if (l > 0) dy.swap(dx_l);
  }
  if (dx != nullptr) *dx = std::move(dx_l);
}

template <typename S>
MatT<S> RealTargets(const DiscriminatorConfig& c, absl::Span<const int> classes) {
  MatT<S> t = MatT<S>::Zero(static_cast<int>(classes.size()), c.num_classes + 1);
  for (size_t b = 0; b < classes.size(); ++b) t(b, classes[b]) = S(1);
  return t;
}

template <typename S>
MatT<S> FakeTargets(const DiscriminatorConfig& c, int batch) {
  MatT<S> t = MatT<S>::Constant(batch, c.num_classes + 1, S((1.0 - c.fake_target) / c.num_classes));
  t.col(c.num_classes).setConstant(S(c.fake_target));
  return t;
}

template <typename S>
std::vector<S> ClassWeights(const DiscriminatorConfig& c, absl::Span<const int> classes) {
  std::vector<int> count(c.num_classes, 0);
  for (int k : classes) {
    if (k >= 0 && k < c.num_classes) ++count[k];
  }
  std::vector<S> w(c.num_classes + 1, S(1));
  for (int k = 0; k < c.num_classes; ++k) {
    if (count[k] > 0) w[k] = S(static_cast<double>(classes.size()) / count[k]);
  }
  w[c.num_classes] = S(c.fake_weight);
  return w;
}

#define MIXMATCH_INSTANTIATE(S)                                                                \
  template struct DiscriminatorParams<S>;                                                      \
  template absl::Status DiscriminatorForward<S>(                                               \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const MatT<S>&,               \
      absl::Span<const int>, MatT<S>*, DiscriminatorCache<S>*);                                \
  template void DiscriminatorBackward<S>(                                                      \
      const DiscriminatorConfig&, const DiscriminatorParams<S>&, const DiscriminatorCache<S>&, \
      const MatT<S>&, DiscriminatorParams<S>*, MatT<S>*);                                      \
  template MatT<S> RealTargets<S>(const DiscriminatorConfig&, absl::Span<const int>);          \
  template MatT<S> FakeTargets<S>(const DiscriminatorConfig&, int);                            \
  template std::vector<S> ClassWeights<S>(const DiscriminatorConfig&, absl::Span<const int>);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::gan
