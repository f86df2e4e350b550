// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/generator.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "model/nn/parallel.h"
#include "model/util/json_fields.h"

namespace mixmatch::gan {

const char* LabelPlacementName(LabelPlacement p) {
  switch (p) {
    case LabelPlacement::kSixthStream:
      return "sixth_stream";
    case LabelPlacement::kWholeBody:
      return "whole_body";
    case LabelPlacement::kNone:
      return "none";
  }
  return "?";
}

absl::StatusOr<LabelPlacement> ParseLabelPlacement(const std::string& name) {
  for (LabelPlacement p :
       {LabelPlacement::kSixthStream, LabelPlacement::kWholeBody, LabelPlacement::kNone}) {
    if (name == LabelPlacementName(p)) return p;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown label placement '", name, "' (sixth_stream, whole_body, none)"));
}

GeneratorConfig GeneratorConfig::Online(int window, int lookahead) {
  GeneratorConfig c;
  c.causal = true;
  c.stream_hidden = 80;  // one direction of 80 keeps E = 480 as offline
  c.window = window;
  c.lookahead = lookahead;
  c.init_decoder_from_encoder = false;  // the encoder's final state lies in the future
  return c;
}

int GeneratorConfig::num_streams() const {
  return static_cast<int>(parts.size()) + (label == LabelPlacement::kNone ? 0 : 1);
}

int GeneratorConfig::stream_input_dim(int k) const {
  if (k < static_cast<int>(parts.size())) return 3 * static_cast<int>(parts[k].size());
  return label == LabelPlacement::kWholeBody ? 3 * num_joints + num_classes : num_classes;
}

std::string GeneratorConfig::stream_name(int k) const {
  if (k < static_cast<int>(parts.size())) return absl::StrCat("part", k);
  return label == LabelPlacement::kWholeBody ? "whole_body" : "label";
}

int GeneratorConfig::encoder_dim() const {
  return num_streams() * (causal ? stream_hidden : 2 * stream_hidden);
}

int GeneratorConfig::decoder_dim() const {
  return decoder_units > 0 ? decoder_units : encoder_dim();
}

absl::Status GeneratorConfig::Validate() const {
  auto bad = [](const std::string& m) { return absl::InvalidArgumentError("generator: " + m); };
  if (num_joints <= 0) return bad("num_joints must be positive");
  if (parts.empty()) return bad("parts must not be empty");
  for (const auto& part : parts) {
    if (part.empty()) return bad("a part has no joints");
    for (int j : part) {
      if (j < 0 || j >= num_joints) return bad(absl::StrCat("part joint ", j, " out of range"));
    }
  }
  if (label != LabelPlacement::kNone && num_classes <= 0) {
    return bad("num_classes must be positive");
  }
  if (stream_dense_extra < 0) return bad("stream_dense_extra must be >= 0");
  if (stream_hidden <= 0) return bad("stream_hidden must be positive");
  if (decoder_units < 0 || attention_units < 0) return bad("decoder sizes must be >= 0");
  if (preroll < 0 || preroll > 64) return bad("preroll must be in [0, 64]");
  if (exact_bones()) {
    std::vector<int> order;
    if (static_cast<int>(bone_parents.size()) != num_joints) {
      return bad(absl::StrCat("bone_parents needs ", num_joints, " entries"));
    }
    if (auto s = nn::BoneFkOrder(bone_parents, &order); !s.ok())
      return bad(std::string(s.message()));
    if (static_cast<int>(rest_bones.size()) != num_joints) {
      return bad(absl::StrCat("rest_bones needs ", num_joints, " entries"));
    }
    for (int j = 0; j < num_joints; ++j) {
      if (bone_parents[j] >= 0 && !(rest_bones[j] > 0 && rest_bones[j] < 100)) {
        return bad(absl::StrCat("rest_bones[", j, "] must be in (0, 100)"));
      }
    }
  }
  if (window < 0 || lookahead < 0) return bad("window and lookahead must be >= 0");
  if (lookahead > 0 && window == 0) return bad("lookahead needs a local window (window > 0)");
  if (init_decoder_from_encoder && decoder_dim() != encoder_dim()) {
    return bad(absl::StrCat("init_decoder_from_encoder needs decoder_units (", decoder_dim(),
                            ") == encoder channels (", encoder_dim(), ")"));
  }
  return absl::OkStatus();
}

namespace {

template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Int("num_joints", &c.num_joints);
  f.IntLists("parts", &c.parts);
  f.Int("num_classes", &c.num_classes);
  f.Enum("label", &c.label, LabelPlacementName, ParseLabelPlacement);
  f.Bool("stream_dense", &c.stream_dense);
  f.Int("stream_dense_extra", &c.stream_dense_extra);
  f.Int("stream_hidden", &c.stream_hidden);
  f.Bool("causal", &c.causal);
  f.Int("decoder_units", &c.decoder_units);
  f.Int("attention_units", &c.attention_units);
  f.Int("window", &c.window);
  f.Int("lookahead", &c.lookahead);
  f.Bool("init_decoder_from_encoder", &c.init_decoder_from_encoder);
  f.Int("preroll", &c.preroll, /*write=*/c.preroll > 0);
  f.Ints("bone_parents", &c.bone_parents, /*write=*/c.exact_bones());
  f.Floats("rest_bones", &c.rest_bones, /*write=*/c.exact_bones());
}

}  // namespace

Json GeneratorConfig::ToJson() const {
  JsonWriter w;
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<GeneratorConfig> GeneratorConfig::FromJson(const Json& j) {
  GeneratorConfig c;
  JsonFields f(j, "generator");
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

// ---------------------------------------------------------------------------------------------

namespace {

int AttnDim(const GeneratorConfig& c) {
  return c.attention_units > 0 ? c.attention_units : c.decoder_dim();
}

int StreamWidth(const GeneratorConfig& c) {
  return c.causal ? c.stream_hidden : 2 * c.stream_hidden;
}

// Fills stream k's input for one frame: `pose` (3J) and `label` (N) -> out (C_k).
template <typename S>
void StreamFrame(const GeneratorConfig& c, int k, const S* pose, const S* label, S* out) {
  if (k < static_cast<int>(c.parts.size())) {
    int o = 0;
    for (int j : c.parts[k]) {
      for (int a = 0; a < 3; ++a) out[o++] = pose[3 * j + a];
    }
    return;
  }
  int o = 0;
  if (c.label == LabelPlacement::kWholeBody) {
    for (int i = 0; i < 3 * c.num_joints; ++i) out[o++] = pose[i];
  }
  for (int i = 0; i < c.num_classes; ++i) out[o++] = label[i];
}

// x (T*B, C_k) for stream k; padded frames stay zero (the LSTMs never read them).
template <typename S>
void StreamInput(const GeneratorConfig& c, int k, const MatT<S>& leader, const MatT<S>& labels,
                 absl::Span<const int> lengths, int T, MatT<S>* x) {
  const int B = static_cast<int>(lengths.size());
  x->setZero(static_cast<int64_t>(T) * B, c.stream_input_dim(k));
  const bool needs_label = k >= static_cast<int>(c.parts.size());
  for (int t = 0; t < T; ++t) {
    for (int b = 0; b < B; ++b) {
      if (t >= lengths[b]) continue;
      const int64_t r = static_cast<int64_t>(t) * B + b;
      StreamFrame<S>(c, k, leader.row(r).data(), needs_label ? labels.row(b).data() : nullptr,
                     x->row(r).data());
    }
  }
}

}  // namespace

template <typename S>
GeneratorParams<S> GeneratorParams<S>::Zeros(const GeneratorConfig& c) {
  GeneratorParams p;
  p.streams.resize(c.num_streams());
  for (int k = 0; k < c.num_streams(); ++k) {
    int in = c.stream_input_dim(k);
    if (c.stream_dense) {
      p.streams[k].dense = nn::DenseParams<S>::Zeros(in, in + c.stream_dense_extra);
      in += c.stream_dense_extra;
    }
    if (c.causal) {
      p.streams[k].uni = nn::LstmParams<S>::Zeros(in, c.stream_hidden);
    } else {
      p.streams[k].bi = nn::BiLstmParams<S>::Zeros(in, c.stream_hidden);
    }
  }
  p.decoder = nn::AttentionDecoderParams<S>::Zeros(c.encoder_dim(), c.decoder_dim(), AttnDim(c));
  p.out = nn::DenseParams<S>::Zeros(c.decoder_dim(), 3 * c.num_joints);
  return p;
}

template <typename S>
GeneratorParams<S> GeneratorParams<S>::Init(const GeneratorConfig& c, nn::Rng* rng) {
  GeneratorParams p;
  p.streams.resize(c.num_streams());
  for (int k = 0; k < c.num_streams(); ++k) {
    int in = c.stream_input_dim(k);
    if (c.stream_dense) {
      p.streams[k].dense = nn::DenseParams<S>::Init(in, in + c.stream_dense_extra, rng);
      in += c.stream_dense_extra;
    }
    if (c.causal) {
      p.streams[k].uni = nn::LstmParams<S>::Init(in, c.stream_hidden, rng);
    } else {
      p.streams[k].bi = nn::BiLstmParams<S>::Init(in, c.stream_hidden, rng);
    }
  }
  p.decoder =
      nn::AttentionDecoderParams<S>::Init(c.encoder_dim(), c.decoder_dim(), AttnDim(c), rng);
  p.out = nn::DenseParams<S>::Init(c.decoder_dim(), 3 * c.num_joints, rng);
  return p;
}

template <typename S>
std::vector<nn::NamedTensor<S>> GeneratorParams<S>::Tensors(const GeneratorConfig& c) {
  std::vector<nn::NamedTensor<S>> all;
  auto add = [&all](const std::string& prefix, std::vector<nn::NamedTensor<S>> ts) {
    for (auto& t : ts) {
      if (t.tensor->size() > 0) all.push_back({prefix + "/" + t.name, t.tensor});
    }
  };
  for (int k = 0; k < static_cast<int>(streams.size()); ++k) {
    const std::string s = "g/" + c.stream_name(k);
    add(s + "/dense", streams[k].dense.Tensors());
    add(s + "/bilstm", streams[k].bi.Tensors());
    add(s + "/lstm", streams[k].uni.Tensors());
  }
  add("g/decoder", decoder.Tensors());
  add("g/out", out.Tensors());
  return all;
}

namespace {

template <typename S>
absl::Status ForwardCore(const GeneratorConfig& c, const GeneratorParams<S>& p,
                         const MatT<S>& leader, const MatT<S>& labels,
                         absl::Span<const int> lengths, MatT<S>* out, GeneratorCache<S>* cache,
                         const MatT<S>* bones) {
  int T = 0;
  if (auto s = nn::CheckSequence("GeneratorForward leader", leader.rows(), lengths, &T); !s.ok()) {
    return s;
  }
  const int B = static_cast<int>(lengths.size());
  if (auto s = nn::CheckShape("GeneratorForward leader", leader.rows(), leader.cols(),
                              leader.rows(), 3 * c.num_joints);
      !s.ok()) {
    return s;
  }
  if (c.label != LabelPlacement::kNone) {
    if (auto s = nn::CheckShape("GeneratorForward labels", labels.rows(), labels.cols(), B,
                                c.num_classes);
        !s.ok()) {
      return s;
    }
  }
  const int K = c.num_streams(), H = c.stream_hidden, W = StreamWidth(c);
  const int64_t rows = static_cast<int64_t>(T) * B;
  cache->T = T;
  cache->B = B;
  cache->lengths.assign(lengths.begin(), lengths.end());
  cache->row_mask.setZero(rows, 1);
  for (int t = 0; t < T; ++t) {
    for (int b = 0; b < B; ++b) cache->row_mask(t * B + b, 0) = t < lengths[b] ? S(1) : S(0);
  }
  cache->x.resize(K);
  cache->u.resize(K);
  cache->bi.resize(c.causal ? 0 : K);
  cache->uni.resize(c.causal ? K : 0);
  cache->enc.resize(rows, c.encoder_dim());
  if (c.init_decoder_from_encoder) {
    cache->s0.resize(B, c.encoder_dim());
    cache->c0.resize(B, c.encoder_dim());
  } else {
    cache->s0.resize(0, 0);
    cache->c0.resize(0, 0);
  }
  MatT<S> e;
  for (int k = 0; k < K; ++k) {
    StreamInput(c, k, leader, labels, lengths, T, &cache->x[k]);
    const MatT<S>* in = &cache->x[k];
    if (c.stream_dense) {
      if (auto s = nn::DenseForward(p.streams[k].dense, cache->x[k], &cache->u[k]); !s.ok()) {
        return s;
      }
      in = &cache->u[k];
    }
    const int off = k * W;
    if (c.causal) {
      if (auto s = nn::LstmForward<S>(p.streams[k].uni, *in, lengths, nullptr, nullptr, &e,
                                      &cache->uni[k]);
          !s.ok()) {
        return s;
      }
      if (c.init_decoder_from_encoder) {
        cache->s0.middleCols(off, H) = cache->uni[k].final_h();
        cache->c0.middleCols(off, H) = cache->uni[k].final_c();
      }
    } else {
      if (auto s = nn::BiLstmForward(p.streams[k].bi, *in, lengths, &e, &cache->bi[k]); !s.ok()) {
        return s;
      }
      if (c.init_decoder_from_encoder) {
        cache->s0.middleCols(off, H) = cache->bi[k].fw.final_h();
        cache->s0.middleCols(off + H, H) = cache->bi[k].bw.final_h();
        cache->c0.middleCols(off, H) = cache->bi[k].fw.final_c();
        cache->c0.middleCols(off + H, H) = cache->bi[k].bw.final_c();
      }
    }
    cache->enc.middleCols(off, W) = e;
  }
  const bool init = c.init_decoder_from_encoder;
  if (auto s = nn::AttentionDecoderForward<S>(
          p.decoder, c.attention(), cache->enc, lengths, init ? &cache->s0 : nullptr,
          init ? &cache->c0 : nullptr, &cache->dec_y, &cache->dec);
      !s.ok()) {
    return s;
  }
  if (!c.exact_bones()) {
    if (auto s = nn::DenseForward(p.out, cache->dec_y, out); !s.ok()) return s;
    out->array().colwise() *= cache->row_mask.col(0).array();
    return absl::OkStatus();
  }
  if (auto s = nn::DenseForward(p.out, cache->dec_y, &cache->raw); !s.ok()) return s;
  const int J = c.num_joints;
  if (bones != nullptr) {
    if (auto s = nn::CheckShape("GeneratorForward bones", bones->rows(), bones->cols(), B, J);
        !s.ok()) {
      return s;
    }
  }
  MatT<S> len(rows, J);
  for (int64_t r = 0; r < rows; ++r) {
    for (int j = 0; j < J; ++j) {
      len(r, j) = bones != nullptr ? (*bones)(r % B, j) : static_cast<S>(c.rest_bones[j]);
    }
  }
  std::vector<int> order;
  if (auto s = nn::BoneFkOrder(c.bone_parents, &order); !s.ok()) return s;
  if (auto s = nn::BoneFkForward<S>(c.bone_parents, order, cache->raw, len, out, &cache->fk);
      !s.ok()) {
    return s;
  }
  out->array().colwise() *= cache->row_mask.col(0).array();
  return absl::OkStatus();
}

template <typename S>
void BackwardCore(const GeneratorConfig& c, const GeneratorParams<S>& p,
                  const GeneratorCache<S>& cache, const MatT<S>& d_out, GeneratorParams<S>* grads) {
  const int K = c.num_streams(), H = c.stream_hidden, W = StreamWidth(c);
  const bool init = c.init_decoder_from_encoder;
  MatT<S> d_pre = (d_out.array().colwise() * cache.row_mask.col(0).array()).matrix();
  if (c.exact_bones()) {
    std::vector<int> order;
    (void)nn::BoneFkOrder(c.bone_parents, &order);  // validated in forward
    MatT<S> d_raw;
    nn::BoneFkBackward<S>(c.bone_parents, order, cache.fk, d_pre, &d_raw);
    d_pre = std::move(d_raw);
  }
  MatT<S> d_dec, d_enc, ds0, dc0;
  nn::DenseBackward(p.out, cache.dec_y, d_pre, &grads->out, &d_dec);
  nn::AttentionDecoderBackward(p.decoder, cache.enc, cache.dec, d_dec, &grads->decoder, &d_enc,
                               init ? &ds0 : nullptr, init ? &dc0 : nullptr);
  // The streams are independent: inside an nn::ParallelScope the two halves of them run on two
  // threads (each stream's gradients are written by one thread only; bit-identical).
  auto stream_backward = [&](int k) {
    const nn::ParallelScope serial(false);  // no nested threads under the stream split
    MatT<S> dy, du, dh_a, dc_a, dh_b, dc_b;
    const int off = k * W;
    dy = d_enc.middleCols(off, W);
    const MatT<S>& in = c.stream_dense ? cache.u[k] : cache.x[k];
    MatT<S>* du_ptr = c.stream_dense ? &du : nullptr;
    if (c.causal) {
      if (init) {
        dh_a = ds0.middleCols(off, H);
        dc_a = dc0.middleCols(off, H);
      }
      nn::LstmBackward(p.streams[k].uni, in, cache.uni[k], dy, init ? &dh_a : nullptr,
                       init ? &dc_a : nullptr, &grads->streams[k].uni, du_ptr, nullptr, nullptr);
    } else {
      if (init) {
        dh_a = ds0.middleCols(off, H);
        dh_b = ds0.middleCols(off + H, H);
        dc_a = dc0.middleCols(off, H);
        dc_b = dc0.middleCols(off + H, H);
      }
      nn::BiLstmBackward(p.streams[k].bi, in, cache.bi[k], dy, init ? &dh_a : nullptr,
                         init ? &dc_a : nullptr, init ? &dh_b : nullptr, init ? &dc_b : nullptr,
                         &grads->streams[k].bi, du_ptr);
    }
    if (c.stream_dense) {
      nn::DenseBackward<S>(p.streams[k].dense, cache.x[k], du, &grads->streams[k].dense, nullptr);
    }
  };
  const int half = (K + 1) / 2;
  nn::RunPair(
      [&] {
        for (int k = 0; k < half; ++k) stream_backward(k);
      },
      [&] {
        for (int k = half; k < K; ++k) stream_backward(k);
      });
}

}  // namespace

template <typename S>
absl::Status GeneratorForward(const GeneratorConfig& c, const GeneratorParams<S>& p,
                              const MatT<S>& leader, const MatT<S>& labels,
                              absl::Span<const int> lengths, MatT<S>* out, GeneratorCache<S>* cache,
                              const MatT<S>* bones) {
  const int P = c.preroll;
  if (P <= 0) {
    cache->preroll = 0;
    return ForwardCore(c, p, leader, labels, lengths, out, cache, bones);
  }
  int T = 0;
  if (auto s = nn::CheckSequence("GeneratorForward leader", leader.rows(), lengths, &T); !s.ok()) {
    return s;
  }
  const int B = static_cast<int>(lengths.size());
  // (P + T)*B rows: P copies of each sequence's first frame, then the sequence (time-major).
  MatT<S> ext(static_cast<int64_t>(P + T) * B, leader.cols());
  for (int t = 0; t < P; ++t) ext.middleRows(static_cast<int64_t>(t) * B, B) = leader.topRows(B);
  ext.bottomRows(static_cast<int64_t>(T) * B) = leader;
  std::vector<int> ext_lengths(lengths.begin(), lengths.end());
  for (int& l : ext_lengths) l += P;
  MatT<S> y;
  if (auto s = ForwardCore(c, p, ext, labels, ext_lengths, &y, cache, bones); !s.ok()) return s;
  cache->preroll = P;
  *out = y.bottomRows(static_cast<int64_t>(T) * B);
  return absl::OkStatus();
}

template <typename S>
void GeneratorBackward(const GeneratorConfig& c, const GeneratorParams<S>& p,
                       const GeneratorCache<S>& cache, const MatT<S>& d_out,
                       GeneratorParams<S>* grads) {
  if (cache.preroll <= 0) return BackwardCore(c, p, cache, d_out, grads);
  MatT<S> d_ext = MatT<S>::Zero(static_cast<int64_t>(cache.T) * cache.B, d_out.cols());
  d_ext.bottomRows(d_out.rows()) = d_out;
  BackwardCore(c, p, cache, d_ext, grads);
}

template struct GeneratorParams<float>;
template struct GeneratorParams<double>;
template absl::Status GeneratorForward<float>(const GeneratorConfig&, const GeneratorParams<float>&,
                                              const Mat&, const Mat&, absl::Span<const int>, Mat*,
                                              GeneratorCache<float>*, const Mat*);
template absl::Status GeneratorForward<double>(const GeneratorConfig&,
                                               const GeneratorParams<double>&, const nn::MatD&,
                                               const nn::MatD&, absl::Span<const int>, nn::MatD*,
                                               GeneratorCache<double>*, const nn::MatD*);
template void GeneratorBackward<float>(const GeneratorConfig&, const GeneratorParams<float>&,
                                       const GeneratorCache<float>&, const Mat&,
                                       GeneratorParams<float>*);
template void GeneratorBackward<double>(const GeneratorConfig&, const GeneratorParams<double>&,
                                        const GeneratorCache<double>&, const nn::MatD&,
                                        GeneratorParams<double>*);

// ---------------------------------------------------------------------------------------------

absl::StatusOr<GeneratorStepper> GeneratorStepper::Create(const GeneratorConfig& config,
                                                          const GeneratorParams<float>& params) {
  if (auto s = config.Validate(); !s.ok()) return s;
  if (!config.causal || config.window <= 0 || config.init_decoder_from_encoder) {
    return absl::InvalidArgumentError(
        "GeneratorStepper: needs causal encoders, a local window (window > 0) and "
        "init_decoder_from_encoder = false");
  }
  if (static_cast<int>(params.streams.size()) != config.num_streams()) {
    return absl::InvalidArgumentError("GeneratorStepper: parameters do not match the config");
  }
  GeneratorStepper st;
  st.config_ = config;
  for (const auto& sp : params.streams) {
    st.dense_.push_back(sp.dense);
    st.lstm_.emplace_back(sp.uni);
  }
  auto dec = nn::DecoderStepper::Create(params.decoder, config.attention());
  if (!dec.ok()) return dec.status();
  st.decoder_.push_back(*std::move(dec));
  st.out_ = params.out;
  if (config.exact_bones()) {
    if (auto s = nn::BoneFkOrder(config.bone_parents, &st.fk_order_); !s.ok()) return s;
  }
  return st;
}

void GeneratorStepper::ApplyBones(Mat* frames) const {
  if (fk_order_.empty()) return;
  for (Eigen::Index r = 0; r < frames->rows(); ++r) {
    nn::BoneFkPose(config_.bone_parents, fk_order_, config_.rest_bones, frames->row(r).data());
  }
}

GeneratorState GeneratorStepper::InitialState(const Mat& label) const {
  GeneratorState s;
  s.skip = config_.preroll;
  for (const auto& l : lstm_) s.lstm.push_back(l.InitialState());
  s.decoder = decoder_[0].InitialState();
  s.label = label;
  return s;
}

absl::Status GeneratorStepper::StepDecoder(GeneratorState* state, GeneratorScratch* scratch,
                                           Mat* follower) const {
  nn::DecoderState* ds[1] = {&state->decoder};
  if (auto s = decoder_[0].StepBatch(absl::MakeConstSpan(ds, 1), &scratch->decoder, &scratch->dec);
      !s.ok()) {
    return s;
  }
  ++state->produced;
  if (auto s = nn::DenseForward(out_, scratch->dec, follower); !s.ok()) return s;
  ApplyBones(follower);
  return absl::OkStatus();
}

absl::Status GeneratorStepper::PushBatch(const Mat& leader_frames,
                                         absl::Span<GeneratorState* const> states,
                                         GeneratorScratch* scratch, Mat* followers,
                                         std::vector<uint8_t>* ready) const {
  return PushBatchImpl(leader_frames, states, scratch, followers, ready, /*preroll=*/true);
}

absl::Status GeneratorStepper::PushBatchImpl(const Mat& leader_frames,
                                             absl::Span<GeneratorState* const> states,
                                             GeneratorScratch* scratch, Mat* followers,
                                             std::vector<uint8_t>* ready, bool preroll) const {
  const GeneratorConfig& c = config_;
  const int N = static_cast<int>(states.size());
  if (auto s = nn::CheckShape("GeneratorStepper::PushBatch frames", leader_frames.rows(),
                              leader_frames.cols(), N, 3 * c.num_joints);
      !s.ok()) {
    return s;
  }
  const bool with_label = c.label != LabelPlacement::kNone;
  for (const GeneratorState* st : states) {
    if (with_label && (st->label.rows() != 1 || st->label.cols() != c.num_classes)) {
      return absl::InvalidArgumentError("GeneratorStepper: a state's label is not (1, N)");
    }
    if (st->pushed - st->produced > c.lookahead) {
      return absl::FailedPreconditionError("GeneratorStepper: stream is ahead of its decoder");
    }
  }
  // Pre-roll: a stream's first frame is pushed preroll extra times first (outputs dropped).
  if (preroll && c.preroll > 0) {
    std::vector<GeneratorState*> fresh;
    Mat first;
    for (int n = 0; n < N; ++n) {
      if (states[n]->pushed == 0) fresh.push_back(states[n]);
    }
    if (!fresh.empty()) {
      first.resize(static_cast<int64_t>(fresh.size()), leader_frames.cols());
      for (int n = 0, i = 0; n < N; ++n) {
        if (states[n]->pushed == 0) first.row(i++) = leader_frames.row(n);
      }
      Mat drop;
      std::vector<uint8_t> drop_ready;
      for (int k = 0; k < c.preroll; ++k) {
        if (auto s = PushBatchImpl(first, fresh, scratch, &drop, &drop_ready, false); !s.ok()) {
          return s;
        }
      }
    }
  }
  const int H = c.stream_hidden;
  scratch->enc.resize(N, c.encoder_dim());
  scratch->lstm_ptrs.resize(N);
  for (int k = 0; k < c.num_streams(); ++k) {
    scratch->x.resize(N, c.stream_input_dim(k));
    for (int n = 0; n < N; ++n) {
      StreamFrame<float>(c, k, leader_frames.row(n).data(),
                         with_label ? states[n]->label.data() : nullptr, scratch->x.row(n).data());
      scratch->lstm_ptrs[n] = &states[n]->lstm[k];
    }
    const Mat* in = &scratch->x;
    if (c.stream_dense) {
      if (auto s = nn::DenseForward(dense_[k], scratch->x, &scratch->u); !s.ok()) return s;
      in = &scratch->u;
    }
    if (auto s = lstm_[k].StepBatch(*in, scratch->lstm_ptrs, &scratch->lstm, &scratch->e);
        !s.ok()) {
      return s;
    }
    scratch->enc.middleCols(k * H, H) = scratch->e;
  }
  scratch->dec_ptrs.resize(N);
  for (int n = 0; n < N; ++n) scratch->dec_ptrs[n] = &states[n]->decoder;
  if (auto s = decoder_[0].PushBatch(scratch->enc, scratch->dec_ptrs, &scratch->decoder); !s.ok()) {
    return s;
  }
  // Decode the streams whose lookahead is filled, as one batch.
  scratch->rows.clear();
  scratch->dec_ptrs.clear();
  ready->assign(N, 0);
  for (int n = 0; n < N; ++n) {
    ++states[n]->pushed;
    if (states[n]->pushed - states[n]->produced > c.lookahead) {
      scratch->rows.push_back(n);
      scratch->dec_ptrs.push_back(&states[n]->decoder);
      (*ready)[n] = 1;
    }
  }
  followers->setZero(N, 3 * c.num_joints);
  if (scratch->rows.empty()) return absl::OkStatus();
  if (auto s = decoder_[0].StepBatch(scratch->dec_ptrs, &scratch->decoder, &scratch->dec);
      !s.ok()) {
    return s;
  }
  if (auto s = nn::DenseForward(out_, scratch->dec, &scratch->out); !s.ok()) return s;
  ApplyBones(&scratch->out);
  for (size_t i = 0; i < scratch->rows.size(); ++i) {
    const int n = scratch->rows[i];
    ++states[n]->produced;
    if (states[n]->skip > 0) {  // a pre-roll frame's output
      --states[n]->skip;
      (*ready)[n] = 0;
      continue;
    }
    followers->row(n) = scratch->out.row(i);
  }
  return absl::OkStatus();
}

absl::StatusOr<bool> GeneratorStepper::Push(absl::Span<const float> leader_frame,
                                            GeneratorState* state, GeneratorScratch* scratch,
                                            Mat* follower) const {
  if (static_cast<int>(leader_frame.size()) != 3 * config_.num_joints) {
    return absl::InvalidArgumentError(absl::StrCat("GeneratorStepper::Push: frame has ",
                                                   leader_frame.size(), " values, want ",
                                                   3 * config_.num_joints));
  }
  const Mat frame = Eigen::Map<const Mat>(leader_frame.data(), 1, leader_frame.size());
  GeneratorState* states[1] = {state};
  std::vector<uint8_t> ready;
  if (auto s = PushBatch(frame, absl::MakeConstSpan(states, 1), scratch, follower, &ready);
      !s.ok()) {
    return s;
  }
  return ready[0] != 0;
}

absl::StatusOr<bool> GeneratorStepper::Flush(GeneratorState* state, GeneratorScratch* scratch,
                                             Mat* follower) const {
  while (state->produced < state->pushed) {
    if (auto s = StepDecoder(state, scratch, follower); !s.ok()) return s;
    if (state->skip == 0) return true;
    --state->skip;  // a pre-roll frame's output
  }
  return false;
}

}  // namespace mixmatch::gan
