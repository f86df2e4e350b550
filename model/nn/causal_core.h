// The causal ("online") generator core assembled from the engine's layers, trainable over
// sequences and steppable frame by frame:
//
//   stream s (s = 0..S-1):  x_s (T*B, I_s) -> Dense(I_s -> P) -> LSTM(P -> H), one direction
//   enc = [lstm_0 | ... | lstm_{S-1}]                         (T*B, S*H)
//   dec = local-attention decoder(enc), window W, no lookahead, zero initial state  (T*B, D)
//   y   = Dense(D -> O)(dec), zero on padded frames           (T*B, O)
//
// This is the streaming variant the paper calls feasible for online use (docs/reference.md): the
// reference's BiLSTM encoders and global attention become causal LSTMs and a window over the
// last W encoder frames, and the decoder cannot start from the encoder's final states (they are
// not known while streaming), so it starts from zeros. Reference sizes: S = 6 (5 body parts +
// label), H = 80 (the reference's 2 x 40), D = 480, O = 45.
//
// Dimensions: T = frames, B = batch, N = streams being stepped, S = input streams,
// I_s = input width of stream s, P = per-stream Dense width, H = encoder units per stream,
// D = decoder units, A = attention units, O = output width.
#ifndef MIXMATCH_MODEL_NN_CAUSAL_CORE_H_
#define MIXMATCH_MODEL_NN_CAUSAL_CORE_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/nn/attention_decoder.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

struct CausalCoreConfig {
  std::vector<int> stream_dims = {9, 9, 9, 9, 9, 6};  // I_s; default: 5 parts x 3 joints, label
  int dense_dim = 59;                                 // P (the reference's in_dim + 50)
  int encoder_units = 80;                             // H per stream
  int decoder_units = 480;                            // D
  int attn_dim = 480;                                 // A (= D in the reference)
  int out_dim = 45;                                   // O = J * 3
  int window = 10;                                    // W > 0 encoder frames attended
  int num_streams() const { return static_cast<int>(stream_dims.size()); }
  int enc_dim() const { return num_streams() * encoder_units; }
  // InvalidArgument when a size is not positive.
  absl::Status Validate() const;
};

template <typename S>
struct CausalCoreParams {
  std::vector<DenseParams<S>> dense;  // (S) per stream
  std::vector<LstmParams<S>> lstm;    // (S) per stream
  AttentionDecoderParams<S> decoder;
  DenseParams<S> out;

  static CausalCoreParams Zeros(const CausalCoreConfig& c);
  static CausalCoreParams Init(const CausalCoreConfig& c, Rng* rng);
  // "stream<s>/dense/w", "stream<s>/lstm/wx", ..., "decoder/wa", ..., "out/b".
  std::vector<NamedTensor<S>> Tensors();
};

template <typename S>
struct CausalCoreCache {
  std::vector<MatT<S>> dense;      // (S) (T*B, P)
  std::vector<LstmCache<S>> lstm;  // (S)
  MatT<S> enc;                     // (T*B, S*H)
  AttentionDecoderCache<S> decoder;
  MatT<S> dec;               // (T*B, D)
  std::vector<int> lengths;  // (B)
};

// inputs: (S) tensors (T*B, I_s); lengths (B) -> y (T*B, O).
template <typename S>
absl::Status CausalCoreForward(const CausalCoreParams<S>& p, const CausalCoreConfig& c,
                               const std::vector<MatT<S>>& inputs, absl::Span<const int> lengths,
                               MatT<S>* y, CausalCoreCache<S>* cache);
// dy (T*B, O) -> grads += ...; *d_inputs (S) tensors (T*B, I_s) when non-null.
template <typename S>
void CausalCoreBackward(const CausalCoreParams<S>& p, const CausalCoreConfig& c,
                        const std::vector<MatT<S>>& inputs, const CausalCoreCache<S>& cache,
                        const MatT<S>& dy, CausalCoreParams<S>* grads,
                        std::vector<MatT<S>>* d_inputs);

// Streaming state of one stream of frames (one "user"): owned by the caller.
struct CausalCoreState {
  std::vector<LstmState> lstm;  // (S)
  DecoderState decoder;
};

struct CausalCoreScratch {
  std::vector<Mat> dense;  // (S) (N, P)
  std::vector<Mat> lstm;   // (S) (N, H)
  Mat enc;                 // (N, S*H)
  Mat dec;                 // (N, D)
  LstmScratch lstm_scratch;
  DecoderScratch decoder_scratch;
  std::vector<LstmState*> lstm_ptrs;
  std::vector<DecoderState*> decoder_ptrs;
};

// Immutable, thread-safe stepper: share one instance (e.g. std::shared_ptr<const ...>) between
// threads; each caller owns its states and scratch. Step outputs equal CausalCoreForward's
// frames to float rounding (tested to 1e-5).
class CausalCoreStepper {
 public:
  static absl::StatusOr<CausalCoreStepper> Create(const CausalCoreParams<float>& p,
                                                  const CausalCoreConfig& c);
  const CausalCoreConfig& config() const { return config_; }
  CausalCoreState InitialState() const;
  // frames: (S) tensors (N, I_s), row n belongs to *states[n]; y (N, O). Every layer runs as
  // one GEMM over the N streams.
  absl::Status StepBatch(const std::vector<Mat>& frames, absl::Span<CausalCoreState* const> states,
                         CausalCoreScratch* scratch, Mat* y) const;

 private:
  CausalCoreStepper(CausalCoreConfig c, std::vector<DenseParams<float>> dense,
                    std::vector<LstmStepper> lstm, DecoderStepper decoder, DenseParams<float> out)
      : config_(std::move(c)),
        dense_(std::move(dense)),
        lstm_(std::move(lstm)),
        decoder_(std::move(decoder)),
        out_(std::move(out)) {}
  CausalCoreConfig config_;
  std::vector<DenseParams<float>> dense_;
  std::vector<LstmStepper> lstm_;
  DecoderStepper decoder_;
  DenseParams<float> out_;
};

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_CAUSAL_CORE_H_
