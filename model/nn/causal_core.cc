// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/causal_core.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch::nn {

absl::Status CausalCoreConfig::Validate() const {
  if (stream_dims.empty()) return absl::InvalidArgumentError("CausalCoreConfig: no streams");
  for (int d : stream_dims) {
    if (d <= 0) return absl::InvalidArgumentError("CausalCoreConfig: stream width <= 0");
  }
  if (dense_dim <= 0 || encoder_units <= 0 || decoder_units <= 0 || attn_dim <= 0 || out_dim <= 0 ||
      window <= 0) {
    return absl::InvalidArgumentError("CausalCoreConfig: sizes and window must be positive");
  }
  return absl::OkStatus();
}

namespace {
AttentionOptions Attention(const CausalCoreConfig& c) { return {c.window, 0}; }
}  // namespace

template <typename S>
CausalCoreParams<S> CausalCoreParams<S>::Zeros(const CausalCoreConfig& c) {
  CausalCoreParams p;
  for (int d : c.stream_dims) {
    p.dense.push_back(DenseParams<S>::Zeros(d, c.dense_dim));
    p.lstm.push_back(LstmParams<S>::Zeros(c.dense_dim, c.encoder_units));
  }
  p.decoder = AttentionDecoderParams<S>::Zeros(c.enc_dim(), c.decoder_units, c.attn_dim);
  p.out = DenseParams<S>::Zeros(c.decoder_units, c.out_dim);
  return p;
}

template <typename S>
CausalCoreParams<S> CausalCoreParams<S>::Init(const CausalCoreConfig& c, Rng* rng) {
  CausalCoreParams p;
  for (int d : c.stream_dims) {
    p.dense.push_back(DenseParams<S>::Init(d, c.dense_dim, rng));
    p.lstm.push_back(LstmParams<S>::Init(c.dense_dim, c.encoder_units, rng));
  }
  p.decoder = AttentionDecoderParams<S>::Init(c.enc_dim(), c.decoder_units, c.attn_dim, rng);
  p.out = DenseParams<S>::Init(c.decoder_units, c.out_dim, rng);
  return p;
}

template <typename S>
std::vector<NamedTensor<S>> CausalCoreParams<S>::Tensors() {
  std::vector<NamedTensor<S>> out;
  auto add = [&](const std::string& prefix, std::vector<NamedTensor<S>> ts) {
    for (auto& t : ts) out.push_back({prefix + "/" + t.name, t.tensor});
  };
  for (size_t s = 0; s < dense.size(); ++s) {
    add(absl::StrCat("stream", s, "/dense"), dense[s].Tensors());
    add(absl::StrCat("stream", s, "/lstm"), lstm[s].Tensors());
  }
  add("decoder", decoder.Tensors());
  add("out", this->out.Tensors());
  return out;
}

template <typename S>
absl::Status CausalCoreForward(const CausalCoreParams<S>& p, const CausalCoreConfig& c,
                               const std::vector<MatT<S>>& inputs, absl::Span<const int> lengths,
                               MatT<S>* y, CausalCoreCache<S>* cache) {
  if (auto s = c.Validate(); !s.ok()) return s;
  const int n_streams = c.num_streams(), H = c.encoder_units;
  if (static_cast<int>(inputs.size()) != n_streams) {
    return absl::InvalidArgumentError(
        absl::StrFormat("CausalCoreForward: %d inputs, expected %d", inputs.size(), n_streams));
  }
  cache->dense.resize(n_streams);
  cache->lstm.resize(n_streams);
  cache->lengths.assign(lengths.begin(), lengths.end());
  const int64_t rows = inputs[0].rows();
  cache->enc.resize(rows, c.enc_dim());
  MatT<S> h;
  for (int s = 0; s < n_streams; ++s) {
    if (inputs[s].rows() != rows) {
      return absl::InvalidArgumentError("CausalCoreForward: streams differ in frames");
    }
    if (auto st = DenseForward(p.dense[s], inputs[s], &cache->dense[s]); !st.ok()) return st;
    if (auto st = LstmForward<S>(p.lstm[s], cache->dense[s], lengths, nullptr, nullptr, &h,
                                 &cache->lstm[s]);
        !st.ok()) {
      return st;
    }
    cache->enc.middleCols(s * H, H) = h;
  }
  if (auto st = AttentionDecoderForward<S>(p.decoder, Attention(c), cache->enc, lengths, nullptr,
                                           nullptr, &cache->dec, &cache->decoder);
      !st.ok()) {
    return st;
  }
  if (auto st = DenseForward(p.out, cache->dec, y); !st.ok()) return st;
  const int B = static_cast<int>(lengths.size());
  for (int64_t r = 0; r < rows; ++r) {
    if (r / B >= lengths[r % B]) y->row(r).setZero();  // multiplied by the frame mask
  }
  return absl::OkStatus();
}

template <typename S>
void CausalCoreBackward(const CausalCoreParams<S>& p, const CausalCoreConfig& c,
                        const std::vector<MatT<S>>& inputs, const CausalCoreCache<S>& cache,
                        const MatT<S>& dy, CausalCoreParams<S>* grads,
                        std::vector<MatT<S>>* d_inputs) {
  const int n_streams = c.num_streams(), H = c.encoder_units;
  const int B = static_cast<int>(cache.lengths.size());
  MatT<S> dym = dy;
  for (int64_t r = 0; r < dym.rows(); ++r) {
    if (r / B >= cache.lengths[r % B]) dym.row(r).setZero();
  }
  MatT<S> ddec, denc, dh, ddense;
  DenseBackward(p.out, cache.dec, dym, &grads->out, &ddec);
  AttentionDecoderBackward<S>(p.decoder, cache.enc, cache.decoder, ddec, &grads->decoder, &denc,
                              nullptr, nullptr);
  if (d_inputs != nullptr) d_inputs->resize(n_streams);
  for (int s = 0; s < n_streams; ++s) {
    dh = denc.middleCols(s * H, H);
    LstmBackward<S>(p.lstm[s], cache.dense[s], cache.lstm[s], dh, nullptr, nullptr, &grads->lstm[s],
                    &ddense, nullptr, nullptr);
    DenseBackward<S>(p.dense[s], inputs[s], ddense, &grads->dense[s],
                     d_inputs != nullptr ? &(*d_inputs)[s] : nullptr);
  }
}

absl::StatusOr<CausalCoreStepper> CausalCoreStepper::Create(const CausalCoreParams<float>& p,
                                                            const CausalCoreConfig& c) {
  if (auto s = c.Validate(); !s.ok()) return s;
  absl::StatusOr<DecoderStepper> dec = DecoderStepper::Create(p.decoder, Attention(c));
  if (!dec.ok()) return dec.status();
  std::vector<LstmStepper> lstm;
  for (const auto& l : p.lstm) lstm.emplace_back(l);
  return CausalCoreStepper(c, p.dense, std::move(lstm), *std::move(dec), p.out);
}

CausalCoreState CausalCoreStepper::InitialState() const {
  CausalCoreState st;
  for (const auto& l : lstm_) st.lstm.push_back(l.InitialState());
  st.decoder = decoder_.InitialState();
  return st;
}

absl::Status CausalCoreStepper::StepBatch(const std::vector<Mat>& frames,
                                          absl::Span<CausalCoreState* const> states,
                                          CausalCoreScratch* scratch, Mat* y) const {
  const int n_streams = config_.num_streams(), H = config_.encoder_units;
  const size_t n = states.size();
  if (static_cast<int>(frames.size()) != n_streams) {
    return absl::InvalidArgumentError("CausalCoreStepper: wrong number of input streams");
  }
  scratch->dense.resize(n_streams);
  scratch->lstm.resize(n_streams);
  scratch->enc.resize(static_cast<int64_t>(n), config_.enc_dim());
  scratch->lstm_ptrs.resize(n);
  scratch->decoder_ptrs.resize(n);
  for (size_t i = 0; i < n; ++i) {
    if (static_cast<int>(states[i]->lstm.size()) != n_streams) {
      return absl::InvalidArgumentError("CausalCoreStepper: state from another model");
    }
    scratch->decoder_ptrs[i] = &states[i]->decoder;
  }
  for (int s = 0; s < n_streams; ++s) {
    if (frames[s].rows() != static_cast<int64_t>(n)) {
      return absl::InvalidArgumentError("CausalCoreStepper: frames and states disagree");
    }
    if (auto st = DenseForward(dense_[s], frames[s], &scratch->dense[s]); !st.ok()) return st;
    for (size_t i = 0; i < n; ++i) scratch->lstm_ptrs[i] = &states[i]->lstm[s];
    if (auto st = lstm_[s].StepBatch(scratch->dense[s], scratch->lstm_ptrs, &scratch->lstm_scratch,
                                     &scratch->lstm[s]);
        !st.ok()) {
      return st;
    }
    scratch->enc.middleCols(s * H, H) = scratch->lstm[s];
  }
  if (auto st = decoder_.PushBatch(scratch->enc, scratch->decoder_ptrs, &scratch->decoder_scratch);
      !st.ok()) {
    return st;
  }
  if (auto st = decoder_.StepBatch(scratch->decoder_ptrs, &scratch->decoder_scratch, &scratch->dec);
      !st.ok()) {
    return st;
  }
  return DenseForward(out_, scratch->dec, y);
}

#define MIXMATCH_INSTANTIATE(S)                                                                   \
  template struct CausalCoreParams<S>;                                                            \
  template absl::Status CausalCoreForward<S>(const CausalCoreParams<S>&, const CausalCoreConfig&, \
                                             const std::vector<MatT<S>>&, absl::Span<const int>,  \
                                             MatT<S>*, CausalCoreCache<S>*);                      \
  template void CausalCoreBackward<S>(                                                            \
      const CausalCoreParams<S>&, const CausalCoreConfig&, const std::vector<MatT<S>>&,           \
      const CausalCoreCache<S>&, const MatT<S>&, CausalCoreParams<S>*, std::vector<MatT<S>>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
