// LSTM (one direction), bidirectional LSTM, and the LSTM step API for streaming inference.
//
// Dimensions: T = frames, B = batch, C = input channels, H = hidden units, N = streams.
// Layout: sequences are (T*B, C), row t*B + b = item b at frame t; lengths (B) give the valid
// prefix of each sequence (see tensor.h).
//
// Gate order (columns of every 4H tensor): [i | f | g | o], as Keras (g is Keras' "c"):
//   z = x wx + h wh + b;  i, f, o = sigmoid(z_i, z_f, z_o);  g = tanh(z_g)
//   c' = f c + i g;  h' = o tanh(c')
//
// Masking: on a padded frame (t >= len_b) the state of item b is carried unchanged, the output
// row is zero and no gradient flows through the cell. The final state of item b is the state
// after frame len_b - 1 (the initial state when len_b = 0).
//
// Cost: the input projection of all frames is one GEMM (T*B, C) x (C, 4H); the recurrence is
// one GEMM (B, H) x (H, 4H) per frame.
#ifndef MIXMATCH_MODEL_NN_LSTM_H_
#define MIXMATCH_MODEL_NN_LSTM_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "model/nn/packed.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

template <typename S>
struct LstmParams {
  MatT<S> wx;  // (C, 4H)  input kernel, gates [i | f | g | o]
  MatT<S> wh;  // (H, 4H)  recurrent kernel
  MatT<S> b;   // (1, 4H)  bias

  static LstmParams Zeros(int in_dim, int hidden);
  // Keras defaults: glorot-uniform wx, orthogonal wh, zero bias except forget gate = 1.
  static LstmParams Init(int in_dim, int hidden, Rng* rng);
  int in_dim() const { return static_cast<int>(wx.rows()); }
  int hidden() const { return static_cast<int>(wh.rows()); }
  std::vector<NamedTensor<S>> Tensors() { return {{"wx", &wx}, {"wh", &wh}, {"b", &b}}; }
};

template <typename S>
struct LstmCache {
  int T = 0, B = 0, H = 0;
  std::vector<int> lengths;  // (B)
  MatT<S> gates;             // (T*B, 4H) gate activations [i | f | g | o]
  MatT<S> tanh_c;            // (T*B, H)  tanh of the new cell state (before masking)
  MatT<S> h;                 // ((T+1)*B, H) carried hidden state; block t = state before frame t
  MatT<S> c;                 // ((T+1)*B, H) carried cell state; block T = final state

  // Final states (B, H): after frame len_b - 1 of each item.
  auto final_h() const { return h.bottomRows(B); }
  auto final_c() const { return c.bottomRows(B); }
};

// x (T*B, C), lengths (B), optional initial state h0, c0 (B, H) (zeros when null)
// -> y (T*B, H) (zero rows on padded frames), cache for backward.
// InvalidArgument on inconsistent shapes or lengths.
template <typename S>
absl::Status LstmForward(const LstmParams<S>& p, const MatT<S>& x, absl::Span<const int> lengths,
                         const NoDeduce<MatT<S>>* h0, const NoDeduce<MatT<S>>* c0, MatT<S>* y,
                         LstmCache<S>* cache);

// dy (T*B, H); optional dh_final, dc_final (B, H): gradients w.r.t. the final states.
// grads += parameter gradients; *dx = (T*B, C); *dh0, *dc0 = (B, H) gradients w.r.t. the
// initial state. Any output pointer may be null (a null grads skips the parameter gradients'
// GEMMs, for input gradients only).
// REQUIRES: x and cache from the matching LstmForward.
template <typename S>
void LstmBackward(const LstmParams<S>& p, const MatT<S>& x, const LstmCache<S>& cache,
                  const MatT<S>& dy, const NoDeduce<MatT<S>>* dh_final,
                  const NoDeduce<MatT<S>>* dc_final, LstmParams<S>* grads, NoDeduce<MatT<S>>* dx,
                  NoDeduce<MatT<S>>* dh0, NoDeduce<MatT<S>>* dc0);

// Bidirectional LSTM: the forward direction reads frames 0..len_b-1, the backward direction
// reads len_b-1..0 (reversed within the valid prefix, padding stays at the end). Outputs are
// concatenated [forward | backward] and aligned with the input frames.
template <typename S>
struct BiLstmParams {
  LstmParams<S> fw, bw;

  static BiLstmParams Zeros(int in_dim, int hidden);
  static BiLstmParams Init(int in_dim, int hidden, Rng* rng);
  int in_dim() const { return fw.in_dim(); }
  int hidden() const { return fw.hidden(); }  // per direction
  std::vector<NamedTensor<S>> Tensors();      // "fw/wx", ..., "bw/b"
};

template <typename S>
struct BiLstmCache {
  LstmCache<S> fw, bw;  // bw.final_h() is the backward state after reading frame 0
  MatT<S> x_rev;        // (T*B, C) input reversed within lengths
};

// x (T*B, C) -> y (T*B, 2H) = [forward | backward]; zero initial states.
template <typename S>
absl::Status BiLstmForward(const BiLstmParams<S>& p, const MatT<S>& x,
                           absl::Span<const int> lengths, MatT<S>* y, BiLstmCache<S>* cache);
// dy (T*B, 2H); optional gradients w.r.t. the final states of each direction (B, H).
// grads may be null (input gradients only). Forward and backward run the two directions on two
// threads inside a ParallelScope (model/nn/parallel.h), with bit-identical results.
template <typename S>
void BiLstmBackward(const BiLstmParams<S>& p, const MatT<S>& x, const BiLstmCache<S>& cache,
                    const MatT<S>& dy, const NoDeduce<MatT<S>>* dh_fw,
                    const NoDeduce<MatT<S>>* dc_fw, const NoDeduce<MatT<S>>* dh_bw,
                    const NoDeduce<MatT<S>>* dc_bw, BiLstmParams<S>* grads, NoDeduce<MatT<S>>* dx);

// ---------------------------------------------------------------------------------------------
// Streaming inference (float).

// The state of one stream. Owned by the caller; one per stream.
struct LstmState {
  Mat h;  // (1, H)
  Mat c;  // (1, H)
};

// Per-thread scratch buffers of the step functions (reused between calls, no allocation once
// warm).
struct LstmScratch {
  Mat xh;  // (N, C + H)
  Mat z;   // (N, 4H)
};

// Immutable, thread-safe LSTM for stepping: the kernels are stacked into one (C + H, 4H)
// matrix, packed once (PackedMatrix), so a step over N streams is one product
// (N, C + H) x (C + H, 4H).
// Thread safety: all methods are const; share one instance between threads, give each caller
// its own states and scratch.
class LstmStepper {
 public:
  explicit LstmStepper(const LstmParams<float>& p);

  int in_dim() const { return in_dim_; }
  int hidden() const { return hidden_; }
  LstmState InitialState() const;  // zeros

  // Advances N independent streams by one frame: x (N, C), row n belongs to *states[n].
  // y (N, H) receives the new hidden states (the outputs). InvalidArgument on shape mismatch.
  absl::Status StepBatch(const Mat& x, absl::Span<LstmState* const> states, LstmScratch* scratch,
                         Mat* y) const;
  // One stream: x (1, C) -> y (1, H).
  absl::Status Step(const Mat& x, LstmState* state, LstmScratch* scratch, Mat* y) const {
    LstmState* s[1] = {state};
    return StepBatch(x, absl::MakeConstSpan(s, 1), scratch, y);
  }

 private:
  int in_dim_, hidden_;
  PackedMatrix w_;  // (C + H, 4H) = [wx; wh]
  Mat b_;           // (1, 4H)
};

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_LSTM_H_
