// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/lstm.h"

#include "absl/strings/str_format.h"
#include "model/nn/lstm_cell.h"
#include "model/nn/parallel.h"

namespace mixmatch::nn {

using internal::ColArray;

template <typename S>
LstmParams<S> LstmParams<S>::Zeros(int in_dim, int hidden) {
  LstmParams p;
  p.wx = MatT<S>::Zero(in_dim, 4 * hidden);
  p.wh = MatT<S>::Zero(hidden, 4 * hidden);
  p.b = MatT<S>::Zero(1, 4 * hidden);
  return p;
}

template <typename S>
LstmParams<S> LstmParams<S>::Init(int in_dim, int hidden, Rng* rng) {
  LstmParams p = Zeros(in_dim, hidden);
  GlorotUniform(&p.wx, rng);
  Orthogonal(&p.wh, rng);
  p.b.middleCols(hidden, hidden).setConstant(S(1));  // unit_forget_bias
  return p;
}

template <typename S>
absl::Status LstmForward(const LstmParams<S>& p, const MatT<S>& x, absl::Span<const int> lengths,
                         const NoDeduce<MatT<S>>* h0, const NoDeduce<MatT<S>>* c0, MatT<S>* y,
                         LstmCache<S>* cache) {
  int T = 0;
  if (auto s = CheckSequence("LstmForward x", x.rows(), lengths, &T); !s.ok()) return s;
  const int B = static_cast<int>(lengths.size());
  const int H = p.hidden();
  if (x.cols() != p.in_dim()) {
    return CheckShape("LstmForward x", x.rows(), x.cols(), x.rows(), p.in_dim());
  }
  if (h0 != nullptr) {
    if (auto s = CheckShape("LstmForward h0", h0->rows(), h0->cols(), B, H); !s.ok()) return s;
  }
  if (c0 != nullptr) {
    if (auto s = CheckShape("LstmForward c0", c0->rows(), c0->cols(), B, H); !s.ok()) return s;
  }
  cache->T = T;
  cache->B = B;
  cache->H = H;
  cache->lengths.assign(lengths.begin(), lengths.end());
  // Input projection for all frames: one GEMM.
  cache->gates.resize(static_cast<int64_t>(T) * B, 4 * H);
  cache->gates.noalias() = x * p.wx;
  cache->gates.rowwise() += p.b.row(0);
  cache->tanh_c.resize(static_cast<int64_t>(T) * B, H);
  cache->h.resize(static_cast<int64_t>(T + 1) * B, H);
  cache->c.resize(static_cast<int64_t>(T + 1) * B, H);
  if (h0 != nullptr) {
    cache->h.topRows(B) = *h0;
  } else {
    cache->h.topRows(B).setZero();
  }
  if (c0 != nullptr) {
    cache->c.topRows(B) = *c0;
  } else {
    cache->c.topRows(B).setZero();
  }
  y->setZero(static_cast<int64_t>(T) * B, H);
  MatT<S> c_new(B, H), h_new(B, H);
  for (int t = 0; t < T; ++t) {
    auto z = cache->gates.middleRows(static_cast<int64_t>(t) * B, B);
    z.noalias() += cache->h.middleRows(static_cast<int64_t>(t) * B, B) * p.wh;
    internal::GateActivations(z, H);
    auto tc = cache->tanh_c.middleRows(static_cast<int64_t>(t) * B, B);
    internal::CellForward(z, cache->c.middleRows(static_cast<int64_t>(t) * B, B), H, c_new, tc,
                          h_new);
    for (int b = 0; b < B; ++b) {
      const int64_t prev = static_cast<int64_t>(t) * B + b, next = prev + B;
      if (t < lengths[b]) {
        cache->h.row(next) = h_new.row(b);
        cache->c.row(next) = c_new.row(b);
        y->row(prev) = h_new.row(b);
      } else {
        cache->h.row(next) = cache->h.row(prev);
        cache->c.row(next) = cache->c.row(prev);
      }
    }
  }
  return absl::OkStatus();
}

template <typename S>
void LstmBackward(const LstmParams<S>& p, const MatT<S>& x, const LstmCache<S>& cache,
                  const MatT<S>& dy, const NoDeduce<MatT<S>>* dh_final,
                  const NoDeduce<MatT<S>>* dc_final, LstmParams<S>* grads, NoDeduce<MatT<S>>* dx,
                  NoDeduce<MatT<S>>* dh0, NoDeduce<MatT<S>>* dc0) {
  const int T = cache.T, B = cache.B, H = cache.H;
  MatT<S> dh = dh_final != nullptr ? *dh_final : MatT<S>::Zero(B, H);
  MatT<S> dc = dc_final != nullptr ? *dc_final : MatT<S>::Zero(B, H);
  MatT<S> dz_all(static_cast<int64_t>(T) * B, 4 * H);  // (T*B, 4H)
  ColArray<S> m(B);
  for (int t = T - 1; t >= 0; --t) {
    const int64_t r = static_cast<int64_t>(t) * B;
    for (int b = 0; b < B; ++b) m(b) = t < cache.lengths[b] ? S(1) : S(0);
    auto dz = dz_all.middleRows(r, B);
    internal::CellBackward<S>(cache.gates.middleRows(r, B), cache.tanh_c.middleRows(r, B),
                              cache.c.middleRows(r, B), m, dy.middleRows(r, B), H, &dh, &dc, dz);
    dh.noalias() += dz * p.wh.transpose();
    if (grads != nullptr) grads->wh.noalias() += cache.h.middleRows(r, B).transpose() * dz;
  }
  if (grads != nullptr) {
    grads->wx.noalias() += x.transpose() * dz_all;
    grads->b += dz_all.colwise().sum();
  }
  if (dx != nullptr) {
    dx->resize(x.rows(), x.cols());
    dx->noalias() = dz_all * p.wx.transpose();
  }
  if (dh0 != nullptr) *dh0 = dh;
  if (dc0 != nullptr) *dc0 = dc;
}

template <typename S>
BiLstmParams<S> BiLstmParams<S>::Zeros(int in_dim, int hidden) {
  return {LstmParams<S>::Zeros(in_dim, hidden), LstmParams<S>::Zeros(in_dim, hidden)};
}

template <typename S>
BiLstmParams<S> BiLstmParams<S>::Init(int in_dim, int hidden, Rng* rng) {
  BiLstmParams p;
  p.fw = LstmParams<S>::Init(in_dim, hidden, rng);
  p.bw = LstmParams<S>::Init(in_dim, hidden, rng);
  return p;
}

template <typename S>
std::vector<NamedTensor<S>> BiLstmParams<S>::Tensors() {
  std::vector<NamedTensor<S>> out;
  for (auto& t : fw.Tensors()) out.push_back({"fw/" + t.name, t.tensor});
  for (auto& t : bw.Tensors()) out.push_back({"bw/" + t.name, t.tensor});
  return out;
}

template <typename S>
absl::Status BiLstmForward(const BiLstmParams<S>& p, const MatT<S>& x,
                           absl::Span<const int> lengths, MatT<S>* y, BiLstmCache<S>* cache) {
  MatT<S> y_fw, y_bw, y_bw_aligned;
  absl::Status s_fw, s_bw;
  RunPair([&] { s_fw = LstmForward(p.fw, x, lengths, nullptr, nullptr, &y_fw, &cache->fw); },
          [&] {
            ReverseWithinLengths(x, lengths, &cache->x_rev);
            s_bw = LstmForward(p.bw, cache->x_rev, lengths, nullptr, nullptr, &y_bw, &cache->bw);
          });
  if (!s_fw.ok()) return s_fw;
  if (!s_bw.ok()) return s_bw;
  ReverseWithinLengths(y_bw, lengths, &y_bw_aligned);
  const int H = p.hidden();
  y->resize(x.rows(), 2 * H);
  y->leftCols(H) = y_fw;
  y->rightCols(H) = y_bw_aligned;
  return absl::OkStatus();
}

template <typename S>
void BiLstmBackward(const BiLstmParams<S>& p, const MatT<S>& x, const BiLstmCache<S>& cache,
                    const MatT<S>& dy, const NoDeduce<MatT<S>>* dh_fw,
                    const NoDeduce<MatT<S>>* dc_fw, const NoDeduce<MatT<S>>* dh_bw,
                    const NoDeduce<MatT<S>>* dc_bw, BiLstmParams<S>* grads, NoDeduce<MatT<S>>* dx) {
  const int H = p.hidden();
  const std::vector<int>& lengths = cache.fw.lengths;
  MatT<S> dy_fw = dy.leftCols(H);
  MatT<S> dy_bw_aligned = dy.rightCols(H), dy_bw;
  ReverseWithinLengths(dy_bw_aligned, lengths, &dy_bw);
  MatT<S> dx_fw, dx_rev;
  MatT<S>* want_fw = dx != nullptr ? &dx_fw : nullptr;
  MatT<S>* want_bw = dx != nullptr ? &dx_rev : nullptr;
  RunPair(
      [&] {
        LstmBackward(p.fw, x, cache.fw, dy_fw, dh_fw, dc_fw, grads ? &grads->fw : nullptr, want_fw,
                     nullptr, nullptr);
      },
      [&] {
        LstmBackward(p.bw, cache.x_rev, cache.bw, dy_bw, dh_bw, dc_bw, grads ? &grads->bw : nullptr,
                     want_bw, nullptr, nullptr);
      });
  if (dx != nullptr) {
    ReverseWithinLengths(dx_rev, lengths, dx);
    *dx += dx_fw;
  }
}

LstmStepper::LstmStepper(const LstmParams<float>& p)
    : in_dim_(p.in_dim()), hidden_(p.hidden()), b_(p.b) {
  Mat w(in_dim_ + hidden_, 4 * hidden_);
  w.topRows(in_dim_) = p.wx;
  w.bottomRows(hidden_) = p.wh;
  w_ = PackedMatrix(w);
}

LstmState LstmStepper::InitialState() const {
  return {Mat::Zero(1, hidden_), Mat::Zero(1, hidden_)};
}

absl::Status LstmStepper::StepBatch(const Mat& x, absl::Span<LstmState* const> states,
                                    LstmScratch* scratch, Mat* y) const {
  const int64_t n = static_cast<int64_t>(states.size());
  if (auto s = CheckShape("LstmStepper x", x.rows(), x.cols(), n, in_dim_); !s.ok()) return s;
  const int H = hidden_;
  scratch->xh.resize(n, in_dim_ + H);
  scratch->xh.leftCols(in_dim_) = x;
  for (int64_t i = 0; i < n; ++i) {
    const LstmState& st = *states[i];
    if (st.h.size() != H || st.c.size() != H) {
      return absl::InvalidArgumentError(absl::StrFormat("LstmStepper: state %d has wrong size", i));
    }
    scratch->xh.row(i).tail(H) = st.h.row(0);
  }
  w_.Multiply(scratch->xh, &scratch->z);
  scratch->z.rowwise() += b_.row(0);
  internal::GateActivations(scratch->z, H);
  y->resize(n, H);
  for (int64_t i = 0; i < n; ++i) {
    LstmState& st = *states[i];
    auto g = scratch->z.row(i);
    st.c = g.segment(H, H).cwiseProduct(st.c.row(0)) +
           g.segment(0, H).cwiseProduct(g.segment(2 * H, H));
    st.h = g.segment(3 * H, H).cwiseProduct(st.c.row(0).array().tanh().matrix());
    y->row(i) = st.h.row(0);
  }
  return absl::OkStatus();
}

#define MIXMATCH_INSTANTIATE(S)                                                                   \
  template struct LstmParams<S>;                                                                  \
  template struct BiLstmParams<S>;                                                                \
  template absl::Status LstmForward<S>(const LstmParams<S>&, const MatT<S>&,                      \
                                       absl::Span<const int>, const MatT<S>*, const MatT<S>*,     \
                                       MatT<S>*, LstmCache<S>*);                                  \
  template void LstmBackward<S>(const LstmParams<S>&, const MatT<S>&, const LstmCache<S>&,        \
                                const MatT<S>&, const MatT<S>*, const MatT<S>*, LstmParams<S>*,   \
                                MatT<S>*, MatT<S>*, MatT<S>*);                                    \
  template absl::Status BiLstmForward<S>(const BiLstmParams<S>&, const MatT<S>&,                  \
                                         absl::Span<const int>, MatT<S>*, BiLstmCache<S>*);       \
  template void BiLstmBackward<S>(const BiLstmParams<S>&, const MatT<S>&, const BiLstmCache<S>&,  \
                                  const MatT<S>&, const MatT<S>*, const MatT<S>*, const MatT<S>*, \
                                  const MatT<S>*, BiLstmParams<S>*, MatT<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
