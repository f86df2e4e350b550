// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/generator.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "model/nn/parallel.h"

namespace mixmatch::gan {

namespace {

int AttnDim(const GeneratorConfig& c) {
  return c.attention_units > 0 ? c.attention_units : c.decoder_dim();
}

int StreamWidth(const GeneratorConfig& c) {
  return c.causal ? c.stream_hidden : 2 * c.stream_hidden;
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

}  // namespace mixmatch::gan
