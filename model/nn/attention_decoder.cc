// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/attention_decoder.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "model/nn/lstm_cell.h"

namespace mixmatch::nn {

using internal::ColArray;

template <typename S>
AttentionDecoderParams<S> AttentionDecoderParams<S>::Zeros(int enc_dim, int units, int attn_dim) {
  AttentionDecoderParams p;
  p.wa = MatT<S>::Zero(units, attn_dim);
  p.ua = MatT<S>::Zero(enc_dim, attn_dim);
  p.ba = MatT<S>::Zero(1, attn_dim);
  p.va = MatT<S>::Zero(1, attn_dim);
  p.us = MatT<S>::Zero(units, 4 * units);
  p.cc = MatT<S>::Zero(enc_dim, 4 * units);
  p.b = MatT<S>::Zero(1, 4 * units);
  return p;
}

template <typename S>
AttentionDecoderParams<S> AttentionDecoderParams<S>::Init(int enc_dim, int units, int attn_dim,
                                                          Rng* rng) {
  AttentionDecoderParams p = Zeros(enc_dim, units, attn_dim);
  GlorotUniform(&p.wa, rng);
  GlorotUniform(&p.ua, rng);
  GlorotUniform(&p.va, rng);
  Orthogonal(&p.us, rng);
  GlorotUniform(&p.cc, rng);
  p.b.middleCols(units, units).setConstant(S(1));
  return p;
}

void AttentionWindow(const AttentionOptions& o, int t, int len, int* lo, int* hi) {
  if (t >= len) {
    *lo = 0;
    *hi = -1;
    return;
  }
  if (o.window <= 0) {
    *lo = 0;
    *hi = len - 1;
    return;
  }
  *lo = std::max(0, t - o.window + 1);
  *hi = std::min(len - 1, t + o.lookahead);
}

template <typename S>
absl::Status AttentionDecoderForward(const AttentionDecoderParams<S>& p,
                                     const AttentionOptions& options, const MatT<S>& enc,
                                     absl::Span<const int> lengths, const NoDeduce<MatT<S>>* s0,
                                     const NoDeduce<MatT<S>>* c0, MatT<S>* y,
                                     AttentionDecoderCache<S>* cache) {
  int T = 0;
  if (auto s = CheckSequence("AttentionDecoder enc", enc.rows(), lengths, &T); !s.ok()) return s;
  const int B = static_cast<int>(lengths.size());
  const int D = p.units(), A = p.attn_dim(), E = p.enc_dim();
  if (enc.cols() != E) {
    return CheckShape("AttentionDecoder enc", enc.rows(), enc.cols(), enc.rows(), E);
  }
  if (options.window < 0 || options.lookahead < 0) {
    return absl::InvalidArgumentError("AttentionDecoder: negative window or lookahead");
  }
  if (s0 != nullptr) {
    if (auto s = CheckShape("AttentionDecoder s0", s0->rows(), s0->cols(), B, D); !s.ok()) {
      return s;
    }
  }
  if (c0 != nullptr) {
    if (auto s = CheckShape("AttentionDecoder c0", c0->rows(), c0->cols(), B, D); !s.ok()) {
      return s;
    }
  }
  const int64_t TB = static_cast<int64_t>(T) * B;
  AttentionDecoderCache<S>& k = *cache;
  k.T = T;
  k.B = B;
  k.D = D;
  k.options = options;
  k.lengths.assign(lengths.begin(), lengths.end());
  k.uh.resize(TB, A);
  k.uh.noalias() = enc * p.ua;  // keys of all encoder steps: one GEMM
  k.q.resize(TB, A);
  k.alpha.setZero(TB, T);
  k.ctx.setZero(TB, E);
  k.gates.resize(TB, 4 * D);
  k.tanh_c.resize(TB, D);
  k.s.resize(TB + B, D);
  k.c.resize(TB + B, D);
  if (s0 != nullptr) {
    k.s.topRows(B) = *s0;
  } else {
    k.s.topRows(B).setZero();
  }
  if (c0 != nullptr) {
    k.c.topRows(B) = *c0;
  } else {
    k.c.topRows(B).setZero();
  }
  y->setZero(TB, D);
  MatT<S> c_new(B, D), h_new(B, D);
  Eigen::Matrix<S, 1, Eigen::Dynamic> u(A);
  std::vector<S> e(T);
  for (int t = 0; t < T; ++t) {
    const int64_t r = static_cast<int64_t>(t) * B;
    auto sp = k.s.middleRows(r, B);
    auto q = k.q.middleRows(r, B);
    q.noalias() = sp * p.wa;
    q.rowwise() += p.ba.row(0);
    for (int b = 0; b < B; ++b) {
      int lo, hi;
      AttentionWindow(options, t, lengths[b], &lo, &hi);
      if (lo > hi) continue;
      S emax = -std::numeric_limits<S>::infinity();
      for (int j = lo; j <= hi; ++j) {
        u = (q.row(b) + k.uh.row(static_cast<int64_t>(j) * B + b)).array().tanh().matrix();
        e[j] = u.dot(p.va.row(0));
        emax = std::max(emax, e[j]);
      }
      S sum = 0;
      for (int j = lo; j <= hi; ++j) sum += (e[j] = std::exp(e[j] - emax));
      for (int j = lo; j <= hi; ++j) {
        const S a = e[j] / sum;
        k.alpha(r + b, j) = a;
        k.ctx.row(r + b) += a * enc.row(static_cast<int64_t>(j) * B + b);
      }
    }
    auto z = k.gates.middleRows(r, B);
    z.noalias() = sp * p.us;
    z.noalias() += k.ctx.middleRows(r, B) * p.cc;
    z.rowwise() += p.b.row(0);
    internal::GateActivations(z, D);
    auto tc = k.tanh_c.middleRows(r, B);
    internal::CellForward(z, k.c.middleRows(r, B), D, c_new, tc, h_new);
    for (int b = 0; b < B; ++b) {
      if (t < lengths[b]) {
        k.s.row(r + B + b) = h_new.row(b);
        k.c.row(r + B + b) = c_new.row(b);
        y->row(r + b) = h_new.row(b);
      } else {
        k.s.row(r + B + b) = k.s.row(r + b);
        k.c.row(r + B + b) = k.c.row(r + b);
      }
    }
  }
  return absl::OkStatus();
}

template <typename S>
void AttentionDecoderBackward(const AttentionDecoderParams<S>& p, const MatT<S>& enc,
                              const AttentionDecoderCache<S>& cache, const MatT<S>& dy,
                              AttentionDecoderParams<S>* grads, NoDeduce<MatT<S>>* d_enc,
                              NoDeduce<MatT<S>>* ds0, NoDeduce<MatT<S>>* dc0) {
  const AttentionDecoderCache<S>& k = cache;
  const int T = k.T, B = k.B, D = k.D, A = p.attn_dim(), E = p.enc_dim();
  const int64_t TB = static_cast<int64_t>(T) * B;
  MatT<S> ds = MatT<S>::Zero(B, D), dc = MatT<S>::Zero(B, D);
  MatT<S> dz(B, 4 * D), dctx(B, E), dq(B, A);
  MatT<S> duh = MatT<S>::Zero(TB, A);   // (T*B, A)
  MatT<S> denc = MatT<S>::Zero(TB, E);  // (T*B, E) through the contexts
  Eigen::Matrix<S, 1, Eigen::Dynamic> u(A), dpre(A);
  std::vector<S> da(T);
  ColArray<S> m(B);
  for (int t = T - 1; t >= 0; --t) {
    const int64_t r = static_cast<int64_t>(t) * B;
    for (int b = 0; b < B; ++b) m(b) = t < k.lengths[b] ? S(1) : S(0);
    internal::CellBackward<S>(k.gates.middleRows(r, B), k.tanh_c.middleRows(r, B),
                              k.c.middleRows(r, B), m, dy.middleRows(r, B), D, &ds, &dc, dz);
    auto sp = k.s.middleRows(r, B);
    ds.noalias() += dz * p.us.transpose();
    grads->us.noalias() += sp.transpose() * dz;
    grads->cc.noalias() += k.ctx.middleRows(r, B).transpose() * dz;
    grads->b += dz.colwise().sum();
    dctx.noalias() = dz * p.cc.transpose();
    dq.setZero();
    for (int b = 0; b < B; ++b) {
      int lo, hi;
      AttentionWindow(k.options, t, k.lengths[b], &lo, &hi);
      if (lo > hi) continue;
      S dot = 0;
      for (int j = lo; j <= hi; ++j) {
        const int64_t rj = static_cast<int64_t>(j) * B + b;
        const S a = k.alpha(r + b, j);
        da[j] = dctx.row(b).dot(enc.row(rj));
        dot += a * da[j];
        denc.row(rj) += a * dctx.row(b);
      }
      for (int j = lo; j <= hi; ++j) {
        const int64_t rj = static_cast<int64_t>(j) * B + b;
        const S de = k.alpha(r + b, j) * (da[j] - dot);
        u = (k.q.row(r + b) + k.uh.row(rj)).array().tanh().matrix();
        grads->va.row(0) += de * u;
        dpre = (de * p.va.row(0).array() * (S(1) - u.array().square())).matrix();
        dq.row(b) += dpre;
        duh.row(rj) += dpre;
      }
    }
    grads->wa.noalias() += sp.transpose() * dq;
    grads->ba += dq.colwise().sum();
    ds.noalias() += dq * p.wa.transpose();
  }
  grads->ua.noalias() += enc.transpose() * duh;
  if (d_enc != nullptr) {
    *d_enc = std::move(denc);
    d_enc->noalias() += duh * p.ua.transpose();
  }
  if (ds0 != nullptr) *ds0 = ds;
  if (dc0 != nullptr) *dc0 = dc;
}

// ---------------------------------------------------------------------------------------------

absl::StatusOr<DecoderStepper> DecoderStepper::Create(const AttentionDecoderParams<float>& p,
                                                      const AttentionOptions& options) {
  if (options.window <= 0 || options.lookahead < 0) {
    return absl::InvalidArgumentError(
        "DecoderStepper: streaming needs local attention (window > 0, lookahead >= 0)");
  }
  DecoderStepper d;
  d.options_ = options;
  d.enc_dim_ = p.enc_dim();
  d.units_ = p.units();
  d.attn_dim_ = p.attn_dim();
  d.capacity_ = options.window + options.lookahead;
  const int A = d.attn_dim_, D = d.units_;
  Mat w_sq(D, A + 4 * D);
  w_sq.leftCols(A) = p.wa;
  w_sq.rightCols(4 * D) = p.us;
  d.w_sq_ = PackedMatrix(w_sq);
  d.b_sq_.resize(1, A + 4 * D);
  d.b_sq_.leftCols(A) = p.ba;
  d.b_sq_.rightCols(4 * D) = p.b;
  d.ua_ = PackedMatrix(p.ua);
  d.va_ = p.va;
  d.cc_ = PackedMatrix(p.cc);
  return d;
}

DecoderState DecoderStepper::InitialState(const Mat* s0, const Mat* c0) const {
  DecoderState st;
  st.s = s0 != nullptr ? *s0 : Mat::Zero(1, units_);
  st.c = c0 != nullptr ? *c0 : Mat::Zero(1, units_);
  st.ring_h = Mat::Zero(capacity_, enc_dim_);
  st.ring_uh = Mat::Zero(capacity_, attn_dim_);
  return st;
}

absl::Status DecoderStepper::PushBatch(const Mat& h, absl::Span<DecoderState* const> states,
                                       DecoderScratch* scratch) const {
  const int64_t n = static_cast<int64_t>(states.size());
  if (auto s = CheckShape("DecoderStepper::PushBatch h", h.rows(), h.cols(), n, enc_dim_);
      !s.ok()) {
    return s;
  }
  for (int64_t i = 0; i < n; ++i) {
    const DecoderState& st = *states[i];
    if (st.pushed > st.steps + options_.lookahead) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "DecoderStepper: stream %d is %d frames ahead of its decoder (lookahead %d)", i,
          st.pushed - st.steps, options_.lookahead));
    }
    if (st.ring_h.rows() != capacity_ || st.ring_uh.rows() != capacity_) {
      return absl::InvalidArgumentError("DecoderStepper: state from another stepper");
    }
  }
  ua_.Multiply(h, &scratch->uh);
  for (int64_t i = 0; i < n; ++i) {
    DecoderState& st = *states[i];
    const int64_t slot = st.pushed % capacity_;
    st.ring_h.row(slot) = h.row(i);
    st.ring_uh.row(slot) = scratch->uh.row(i);
    ++st.pushed;
  }
  return absl::OkStatus();
}

absl::Status DecoderStepper::StepBatch(absl::Span<DecoderState* const> states,
                                       DecoderScratch* scratch, Mat* y) const {
  const int64_t n = static_cast<int64_t>(states.size());
  const int A = attn_dim_, D = units_;
  scratch->s.resize(n, D);
  for (int64_t i = 0; i < n; ++i) {
    const DecoderState& st = *states[i];
    if (st.pushed <= st.steps) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "DecoderStepper: stream %d has not pushed encoder frame %d", i, st.steps));
    }
    if (st.s.size() != D || st.c.size() != D) {
      return absl::InvalidArgumentError("DecoderStepper: state has the wrong size");
    }
    scratch->s.row(i) = st.s.row(0);
  }
  // [q | z] = s [wa | us] + [ba | b]: one GEMM for all streams.
  w_sq_.Multiply(scratch->s, &scratch->qz);
  scratch->qz.rowwise() += b_sq_.row(0);
  scratch->ctx.setZero(n, enc_dim_);
  scratch->scores.resize(1, capacity_);
  scratch->u.resize(1, A);
  for (int64_t i = 0; i < n; ++i) {
    const DecoderState& st = *states[i];
    const int64_t t = st.steps;
    const int64_t lo = std::max<int64_t>(0, t - options_.window + 1);
    const int64_t hi = std::min<int64_t>(st.pushed - 1, t + options_.lookahead);
    auto q = scratch->qz.row(i).head(A);
    float emax = -std::numeric_limits<float>::infinity();
    for (int64_t j = lo; j <= hi; ++j) {
      scratch->u = (q + st.ring_uh.row(j % capacity_)).array().tanh().matrix();
      const float e = scratch->u.row(0).dot(va_.row(0));
      scratch->scores(0, j - lo) = e;
      emax = std::max(emax, e);
    }
    float sum = 0;
    for (int64_t j = lo; j <= hi; ++j) {
      sum += (scratch->scores(0, j - lo) = std::exp(scratch->scores(0, j - lo) - emax));
    }
    for (int64_t j = lo; j <= hi; ++j) {
      scratch->ctx.row(i) += (scratch->scores(0, j - lo) / sum) * st.ring_h.row(j % capacity_);
    }
  }
  auto z = scratch->qz.rightCols(4 * D);
  cc_.Multiply(scratch->ctx.data(), scratch->ctx.cols(), n, scratch->qz.data() + A,
               scratch->qz.cols(), /*accumulate=*/true);
  internal::GateActivations(z, D);
  y->resize(n, D);
  for (int64_t i = 0; i < n; ++i) {
    DecoderState& st = *states[i];
    auto g = z.row(i);
    st.c = g.segment(D, D).cwiseProduct(st.c.row(0)) +
           g.segment(0, D).cwiseProduct(g.segment(2 * D, D));
    st.s = g.segment(3 * D, D).cwiseProduct(st.c.row(0).array().tanh().matrix());
    y->row(i) = st.s.row(0);
    ++st.steps;
  }
  return absl::OkStatus();
}

#define MIXMATCH_INSTANTIATE(S)                                                                    \
  template struct AttentionDecoderParams<S>;                                                       \
  template absl::Status AttentionDecoderForward<S>(                                                \
      const AttentionDecoderParams<S>&, const AttentionOptions&, const MatT<S>&,                   \
      absl::Span<const int>, const MatT<S>*, const MatT<S>*, MatT<S>*, AttentionDecoderCache<S>*); \
  template void AttentionDecoderBackward<S>(                                                       \
      const AttentionDecoderParams<S>&, const MatT<S>&, const AttentionDecoderCache<S>&,           \
      const MatT<S>&, AttentionDecoderParams<S>*, MatT<S>*, MatT<S>*, MatT<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
