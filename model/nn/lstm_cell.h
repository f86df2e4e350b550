// Internal: the LSTM cell math shared by the LSTM layer, the attention decoder and their step
// APIs. Not part of the public interface.
//
// Gate order everywhere in model/nn (as Keras): i (input), f (forget), g (cell candidate,
// Keras "c"), o (output); the 4H columns of every gate tensor are [i | f | g | o].
//   i = sigmoid(z_i), f = sigmoid(z_f), g = tanh(z_g), o = sigmoid(z_o)
//   c' = f * c + i * g,  h' = o * tanh(c')
#ifndef MIXMATCH_MODEL_NN_LSTM_CELL_H_
#define MIXMATCH_MODEL_NN_LSTM_CELL_H_

#include "model/nn/tensor.h"

namespace mixmatch::nn::internal {

template <typename S>
using ColArray = Eigen::Array<S, Eigen::Dynamic, 1>;

// In place: pre-activations (N, 4H) -> gate activations (N, 4H).
template <typename Derived>
inline void GateActivations(Eigen::MatrixBase<Derived>& z, int H) {
  using S = typename Derived::Scalar;
  auto ifg = z.leftCols(2 * H).array();
  ifg = (S(1) + (-ifg).exp()).inverse();
  auto g = z.middleCols(2 * H, H).array();
  g = g.tanh();
  auto o = z.rightCols(H).array();
  o = (S(1) + (-o).exp()).inverse();
}

// Cell update: gates (N, 4H) activated, c_prev (N, H) -> c_new (N, H), tanh_c (N, H), h_new.
template <typename G, typename C0, typename C1, typename TC, typename H1>
inline void CellForward(const G& gates, const C0& c_prev, int H, C1&& c_new, TC&& tanh_c,
                        H1&& h_new) {
  c_new = gates.middleCols(H, H).cwiseProduct(c_prev) +
          gates.leftCols(H).cwiseProduct(gates.middleCols(2 * H, H));
  tanh_c = c_new.array().tanh().matrix();
  h_new = gates.rightCols(H).cwiseProduct(tanh_c);
}

// Masked cell backward for one step over N rows.
//   gates (N, 4H), tanh_c (N, H), c_prev (N, H), m (N) 0/1 row mask,
//   dy (N, H): gradient of the step output (output = m * h'),
//   dh, dc (N, H): IN gradients w.r.t. the carried state after the step, OUT w.r.t. the state
//   before it (padded rows pass straight through),
//   dz (N, 4H): OUT gradients w.r.t. the gate pre-activations (zero on padded rows).
// The recurrent contribution dz * U^T must be added to dh by the caller.
template <typename S, typename G, typename TC, typename CP, typename DY, typename DZ>
inline void CellBackward(const G& gates, const TC& tanh_c, const CP& c_prev, const ColArray<S>& m,
                         const DY& dy, int H, MatT<S>* dh, MatT<S>* dc, DZ&& dz) {
  const ColArray<S> pass = S(1) - m;
  // dh_new = m * (dy + dh)
  MatT<S> dhn = ((dy + *dh).array().colwise() * m).matrix();
  auto i = gates.leftCols(H).array();
  auto f = gates.middleCols(H, H).array();
  auto g = gates.middleCols(2 * H, H).array();
  auto o = gates.rightCols(H).array();
  auto tc = tanh_c.array();
  MatT<S> dcn = ((dc->array().colwise() * m) + dhn.array() * o * (S(1) - tc.square())).matrix();
  dz.leftCols(H) = (dcn.array() * g * i * (S(1) - i)).matrix();
  dz.middleCols(H, H) = (dcn.array() * c_prev.array() * f * (S(1) - f)).matrix();
  dz.middleCols(2 * H, H) = (dcn.array() * i * (S(1) - g.square())).matrix();
  dz.rightCols(H) = (dhn.array() * tc * o * (S(1) - o)).matrix();
  *dc = ((dcn.array() * f) + (dc->array().colwise() * pass)).matrix();
  *dh = (dh->array().colwise() * pass).matrix();
}

}  // namespace mixmatch::nn::internal

#endif  // MIXMATCH_MODEL_NN_LSTM_CELL_H_
