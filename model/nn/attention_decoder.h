// The attention LSTM decoder of the generator (docs/reference.md), its backward pass, and a step
// API for the causal (local-attention) variant.
//
// Dimensions: T = frames (encoder and decoder run over the same T frames and lengths),
// B = batch, E = encoder channels, D = decoder units, A = attention units (D in the reference),
// N = streams.
//
// At decoder frame t, with s(t-1) the decoder's carried hidden state:
//   q(t)    = s(t-1) wa + ba                                    // (B, A)
//   e(t, j) = va . tanh(q(t) + h(j) ua)      for j in window(t)  // Bahdanau score
//   a(t, .) = softmax_j e(t, .)                                  // over window(t) only
//   ctx(t)  = sum_j a(t, j) h(j)                                 // (B, E)
//   z(t)    = s(t-1) us + ctx(t) cc + b                          // (B, 4D), gates [i | f | g | o]
//   LSTM cell as in lstm.h; output y(t) = s(t)
// window(t) = [0, len_b) for global attention (window == 0), and
// (t - W, t + L] intersected with [0, len_b) for local attention (W = window, L = lookahead).
// Padded frames (t >= len_b) carry the state, output zero rows and take no gradient; padded
// encoder steps are never in a window. The fed-back previous output of the reference is always
// zero there and is omitted.
#ifndef MIXMATCH_MODEL_NN_ATTENTION_DECODER_H_
#define MIXMATCH_MODEL_NN_ATTENTION_DECODER_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/nn/packed.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

struct AttentionOptions {
  int window = 0;     // 0: global attention; W > 0: local window of the last W encoder steps
  int lookahead = 0;  // L >= 0 extra future encoder steps in the local window (0 = causal)
};

template <typename S>
struct AttentionDecoderParams {
  MatT<S> wa;  // (D, A)   query kernel (W in the score)
  MatT<S> ua;  // (E, A)   key kernel (U in the score)
  MatT<S> ba;  // (1, A)   score bias
  MatT<S> va;  // (1, A)   score vector v
  MatT<S> us;  // (D, 4D)  recurrent kernel, gates [i | f | g | o]
  MatT<S> cc;  // (E, 4D)  context kernel
  MatT<S> b;   // (1, 4D)  gate bias

  static AttentionDecoderParams Zeros(int enc_dim, int units, int attn_dim);
  // Glorot-uniform kernels (orthogonal us), zero biases except forget gate = 1.
  static AttentionDecoderParams Init(int enc_dim, int units, int attn_dim, Rng* rng);
  int enc_dim() const { return static_cast<int>(ua.rows()); }
  int units() const { return static_cast<int>(us.rows()); }
  int attn_dim() const { return static_cast<int>(wa.cols()); }
  std::vector<NamedTensor<S>> Tensors() {
    return {{"wa", &wa}, {"ua", &ua}, {"ba", &ba}, {"va", &va},
            {"us", &us}, {"cc", &cc}, {"b", &b}};
  }
};

template <typename S>
struct AttentionDecoderCache {
  int T = 0, B = 0, D = 0;
  AttentionOptions options;
  std::vector<int> lengths;  // (B)
  MatT<S> uh;                // (T*B, A)   h(j) ua for every encoder step (one GEMM)
  MatT<S> q;                 // (T*B, A)   q(t)
  MatT<S> alpha;             // (T*B, T)   attention weights a(t, j), zero outside the window
  MatT<S> ctx;               // (T*B, E)   contexts
  MatT<S> gates;             // (T*B, 4D)  gate activations
  MatT<S> tanh_c;            // (T*B, D)
  MatT<S> s;                 // ((T+1)*B, D) carried hidden state; block T is final
  MatT<S> c;                 // ((T+1)*B, D) carried cell state
};

// [lo, hi] of the encoder steps in window(t) for a sequence of length len; empty (lo > hi)
// when t >= len.
void AttentionWindow(const AttentionOptions& o, int t, int len, int* lo, int* hi);

// enc (T*B, E), lengths (B), optional initial states s0, c0 (B, D) -> y (T*B, D).
// InvalidArgument on inconsistent shapes, lengths or options.
template <typename S>
absl::Status AttentionDecoderForward(const AttentionDecoderParams<S>& p,
                                     const AttentionOptions& options, const MatT<S>& enc,
                                     absl::Span<const int> lengths, const NoDeduce<MatT<S>>* s0,
                                     const NoDeduce<MatT<S>>* c0, MatT<S>* y,
                                     AttentionDecoderCache<S>* cache);

// dy (T*B, D) -> grads += parameter gradients, *d_enc = (T*B, E), *ds0, *dc0 = (B, D).
// Output pointers may be null. REQUIRES: enc and cache from the matching forward call.
template <typename S>
void AttentionDecoderBackward(const AttentionDecoderParams<S>& p, const MatT<S>& enc,
                              const AttentionDecoderCache<S>& cache, const MatT<S>& dy,
                              AttentionDecoderParams<S>* grads, NoDeduce<MatT<S>>* d_enc,
                              NoDeduce<MatT<S>>* ds0, NoDeduce<MatT<S>>* dc0);

// ---------------------------------------------------------------------------------------------
// Streaming (local attention only, float).

// The decoder state of one stream, owned by the caller. It keeps a ring buffer of the last
// W + L encoder outputs and their key projections.
struct DecoderState {
  Mat s;               // (1, D)
  Mat c;               // (1, D)
  Mat ring_h;          // (W + L, E)  encoder output j in slot j % (W + L)
  Mat ring_uh;         // (W + L, A)  h(j) ua
  int64_t pushed = 0;  // encoder frames pushed so far
  int64_t steps = 0;   // decoder frames produced so far
};

struct DecoderScratch {
  Mat uh;      // (N, A)
  Mat s;       // (N, D)
  Mat qz;      // (N, A + 4D)  [q | z] from one GEMM with [wa | us]
  Mat ctx;     // (N, E)
  Mat scores;  // (1, W + L)
  Mat u;       // (1, A)
};

// Immutable, thread-safe local-attention decoder for stepping. For every stream, push encoder
// frame j (PushBatch) before decoder frame j - L is stepped (StepBatch); decoder frame t attends
// to the pushed encoder frames in (t - W, t + L]. The outputs equal AttentionDecoderForward
// with the same options (to float rounding) when frames are pushed as they arrive and the
// decoder steps once per frame, L frames behind (at the end of a stream, step without pushing).
// Thread safety: all methods are const; each caller owns its states and scratch.
class DecoderStepper {
 public:
  // InvalidArgument unless options.window > 0 and options.lookahead >= 0.
  static absl::StatusOr<DecoderStepper> Create(const AttentionDecoderParams<float>& p,
                                               const AttentionOptions& options);

  int enc_dim() const { return enc_dim_; }
  int units() const { return units_; }
  int attn_dim() const { return attn_dim_; }
  const AttentionOptions& options() const { return options_; }

  // Zero state when s0 / c0 (1, D) are null.
  DecoderState InitialState(const Mat* s0 = nullptr, const Mat* c0 = nullptr) const;

  // Appends one encoder frame to each stream: h (N, E), row n for *states[n] (one GEMM for the
  // key projections). FailedPrecondition when a stream already holds L frames ahead of its
  // decoder (its next step would lose a frame from the window).
  absl::Status PushBatch(const Mat& h, absl::Span<DecoderState* const> states,
                         DecoderScratch* scratch) const;
  // Advances each stream by one decoder frame: y (N, D). FailedPrecondition when a stream has
  // not pushed the encoder frame of its next decoder frame.
  absl::Status StepBatch(absl::Span<DecoderState* const> states, DecoderScratch* scratch,
                         Mat* y) const;

 private:
  DecoderStepper() = default;
  AttentionOptions options_;
  int enc_dim_ = 0, units_ = 0, attn_dim_ = 0, capacity_ = 0;
  PackedMatrix w_sq_;  // (D, A + 4D) = [wa | us]
  Mat b_sq_;           // (1, A + 4D) = [ba | b]
  PackedMatrix ua_;    // (E, A)
  Mat va_;             // (1, A)
  PackedMatrix cc_;    // (E, 4D)
};

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_ATTENTION_DECODER_H_
