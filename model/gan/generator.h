// The generator of the conditional hierarchical GAN (docs/reference.md "Generator"): the leader's
// motion and a multi-hot label in, the follower's motion out.
//
// Dimensions: T = frames, B = batch, J = joints (3J pose channels), N = label classes,
// K = encoder streams, C_k = input channels of stream k, H = hidden units per direction,
// E = encoder channels (sum over streams of 2H, or H when causal), D = decoder units.
//
// Architecture, per frame and stream k (layout (T*B, C) time-major, as model/nn):
//   x_k (T*B, C_k)    the stream's input: the leader's joints of one body part, the label
//                     repeated per frame, or the whole body with the label (see LabelPlacement)
//   u_k (T*B, C_k+X)  Dense(C_k + X, linear), X = stream_dense_extra (50); skipped by the
//                     "no per-stream Dense" ablation (u_k = x_k)
//   e_k (T*B, 2H)     BiLSTM(H per direction), or LSTM(H) when causal
//   enc (T*B, E)      concatenation [e_0 | e_1 | ...]
//   dec (T*B, D)      attention decoder (global attention, or local window W with lookahead L)
//                     with initial state = the encoder's final states (offline) or zeros
//   raw (T*B, 3J)     Dense(3J) per frame
//   out (T*B, 3J)     with exact bones (bone_parents set): BoneFk(raw, bone lengths), the root
//                     joint of raw and each bone's direction, every bone at its given length
//                     (model/nn/bone_fk.h); else raw. Times the frame mask.
// The decoder's initial state (offline) is [fw_h_0 | bw_h_0 | fw_h_1 | ...] (B, E), the same
// for the cell state: the concatenated final states of the encoder, so D must equal E.
//
// Variants: offline (the paper's, bidirectional encoders, global attention) and online (causal
// encoders, local attention over the last W encoder steps plus L frames of lookahead, zero
// initial decoder state) which can stream through GeneratorStepper.
#ifndef MIXMATCH_MODEL_GAN_GENERATOR_H_
#define MIXMATCH_MODEL_GAN_GENERATOR_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/nn/attention_decoder.h"
#include "model/nn/bone_fk.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"
#include "model/nn/tensor.h"
#include "model/util/json.h"

namespace mixmatch::gan {

using nn::Mat;
using nn::MatT;

enum class LabelPlacement {
  kSixthStream,  // the reference code: the label (N) is a sixth stream of its own
  kWholeBody,    // the paper's text: a sixth stream of the whole body (3J) with the label
  kNone,         // no label input (the "no multi-hot embedding" ablation, Men et al. 2022)
};
const char* LabelPlacementName(LabelPlacement p);
absl::StatusOr<LabelPlacement> ParseLabelPlacement(const std::string& name);

struct GeneratorConfig {
  int num_joints = 15;  // J; default the SBU skeleton
  // Joint indices of each body-part stream, in stream order. Default: the SBU reference
  // slices (left arm, right arm, left leg, right leg, trunk; 0-based), Skeleton::Sbu15().parts().
  std::vector<std::vector<int>> parts = {
      {5, 4, 3}, {6, 7, 8}, {11, 10, 9}, {12, 13, 14}, {0, 1, 2}};
  int num_classes = 6;  // N; default the paper's six SBU classes
  // Default the reference's sixth stream: measured against kWholeBody on SBU LOSO folds 1 and 2
  // (README "Measured choices"), neither was better beyond the run-to-run noise.
  LabelPlacement label = LabelPlacement::kSixthStream;
  bool stream_dense = true;               // default on (ablation: off)
  int stream_dense_extra = 50;            // default 50: Dense(C_k + 50)
  int stream_hidden = 40;                 // default 40 per direction
  bool causal = false;                    // default offline (bidirectional)
  int decoder_units = 0;                  // default 0 = E (480 for SBU)
  int attention_units = 0;                // default 0 = decoder units
  int window = 0;                         // default 0 = global attention
  int lookahead = 0;                      // default 0 (only with window > 0)
  bool init_decoder_from_encoder = true;  // default on (offline reference)
  // Exact bones: the follower skeleton's parents (J, -1 at the root). Default empty = off (the
  // output is joint positions, as the reference and model version 1).
  std::vector<int> bone_parents;
  // Pre-roll: the first leader frame is fed this many extra times before the sequence (their
  // outputs dropped), so the recurrent states have settled on the first pose when frame 0 is
  // answered: without it an online model's first answers jump (a cold zero state). Default 0
  // (model version 1); streaming-safe, no delay. Applied by GeneratorForward and the stepper.
  int preroll = 0;
  // (J) the default bone lengths in model units (entry j: bone parent(j) -> j; 0 at the root):
  // the training followers' typical skeleton. Required (positive) with bone_parents.
  std::vector<float> rest_bones;

  // The reference SBU offline model (the defaults above).
  static GeneratorConfig Offline() { return {}; }
  // The streaming variant: causal LSTM(80) per stream (E = 480 as offline), local attention
  // over the last `window` encoder steps, zero initial decoder state. Defaults W = 8, L = 0 by
  // measurement (README "Measured choices"): W in {4, 8, 16} and L = 2 gave validation AFD
  // within noise of each other, and each lookahead frame adds 1/fps (67 ms on SBU) of delay.
  static GeneratorConfig Online(int window = 8, int lookahead = 0);

  // Derived sizes.
  int num_streams() const;               // K
  int stream_input_dim(int k) const;     // C_k
  std::string stream_name(int k) const;  // "part0".."part4", "label", "whole_body"
  int encoder_dim() const;               // E
  int decoder_dim() const;               // D
  nn::AttentionOptions attention() const { return {window, lookahead}; }
  bool exact_bones() const { return !bone_parents.empty(); }

  // InvalidArgument naming the field when inconsistent.
  absl::Status Validate() const;
  Json ToJson() const;
  // Missing fields keep their defaults; unknown fields are an error.
  static absl::StatusOr<GeneratorConfig> FromJson(const Json& j);
};

// One encoder stream. Unused members are empty (0 x 0).
template <typename S>
struct StreamParams {
  nn::DenseParams<S> dense;  // (C_k, C_k + X), empty when !stream_dense
  nn::BiLstmParams<S> bi;    // offline
  nn::LstmParams<S> uni;     // causal
};

template <typename S>
struct GeneratorParams {
  std::vector<StreamParams<S>> streams;  // (K)
  nn::AttentionDecoderParams<S> decoder;
  nn::DenseParams<S> out;  // (D, 3J)

  // REQUIRES: config.Validate().ok().
  static GeneratorParams Zeros(const GeneratorConfig& config);
  static GeneratorParams Init(const GeneratorConfig& config, nn::Rng* rng);
  // Every used tensor as "g/<stream name>/dense/w", "g/<stream>/bilstm/fw/wx", "g/decoder/wa",
  // "g/out/w", ... (empty members are skipped).
  std::vector<nn::NamedTensor<S>> Tensors(const GeneratorConfig& config);
};

template <typename S>
struct GeneratorCache {
  int T = 0, B = 0;  // T includes the pre-roll frames
  int preroll = 0;
  std::vector<int> lengths;            // (B) pre-roll included
  MatT<S> row_mask;                    // (T*B, 1)
  std::vector<MatT<S>> x;              // (K) stream inputs (T*B, C_k)
  std::vector<MatT<S>> u;              // (K) Dense outputs (T*B, C_k + X); empty without Dense
  std::vector<nn::BiLstmCache<S>> bi;  // (K) offline
  std::vector<nn::LstmCache<S>> uni;   // (K) causal
  MatT<S> enc;                         // (T*B, E)
  MatT<S> s0, c0;                      // (B, D) decoder initial state (empty when zero)
  nn::AttentionDecoderCache<S> dec;
  MatT<S> dec_y;  // (T*B, D)
  MatT<S> raw;    // (T*B, 3J) Dense output before BoneFk (exact bones only)
  nn::BoneFkCache<S> fk;
};

// leader (T*B, 3J), labels (B, N) (ignored with LabelPlacement::kNone; may then be empty),
// lengths (B) -> out (T*B, 3J), zero on padded frames. With exact bones, `bones` (B, J) gives
// each sequence's bone lengths (training: the true follower's); nullptr uses rest_bones.
// InvalidArgument on shape mismatch.
template <typename S>
absl::Status GeneratorForward(const GeneratorConfig& config, const GeneratorParams<S>& p,
                              const MatT<S>& leader, const MatT<S>& labels,
                              absl::Span<const int> lengths, MatT<S>* out, GeneratorCache<S>* cache,
                              const MatT<S>* bones = nullptr);

// d_out (T*B, 3J) -> grads += parameter gradients.
// REQUIRES: cache from the matching GeneratorForward; grads = GeneratorParams::Zeros layout.
template <typename S>
void GeneratorBackward(const GeneratorConfig& config, const GeneratorParams<S>& p,
                       const GeneratorCache<S>& cache, const MatT<S>& d_out,
                       GeneratorParams<S>* grads);

// ---------------------------------------------------------------------------------------------
// Streaming inference of the online variant (float).

struct GeneratorState {
  std::vector<nn::LstmState> lstm;  // (K)
  nn::DecoderState decoder;
  Mat label;             // (1, N)
  int64_t pushed = 0;    // frames pushed, pre-roll included
  int64_t produced = 0;  // frames decoded, pre-roll included
  int64_t skip = 0;      // pre-roll outputs still to drop
};

struct GeneratorScratch {
  Mat x, u, e;  // one encoder stream at a time (N, C)
  Mat enc;      // (N, E)
  Mat dec;      // (N, D)
  Mat out;      // (N, 3J)
  std::vector<nn::LstmState*> lstm_ptrs;
  std::vector<nn::DecoderState*> dec_ptrs;
  std::vector<int> rows;
  nn::LstmScratch lstm;
  nn::DecoderScratch decoder;
};

// Immutable after creation; Thread safety: const methods, share one instance between threads,
// each stream owns its GeneratorState and each thread its GeneratorScratch.
// Frames come out L (lookahead) frames behind the leader; Flush drains the last L at the end.
// The outputs equal GeneratorForward on the whole sequence (to float rounding).
class GeneratorStepper {
 public:
  // InvalidArgument unless config.causal, window > 0 and !init_decoder_from_encoder.
  static absl::StatusOr<GeneratorStepper> Create(const GeneratorConfig& config,
                                                 const GeneratorParams<float>& params);

  const GeneratorConfig& config() const { return config_; }
  // label (1, N) (ignored with LabelPlacement::kNone).
  GeneratorState InitialState(const Mat& label) const;
  // Feeds one leader frame (3J floats). When a follower frame is ready, writes it to
  // *follower (1, 3J) and returns true.
  absl::StatusOr<bool> Push(absl::Span<const float> leader_frame, GeneratorState* state,
                            GeneratorScratch* scratch, Mat* follower) const;
  // At the end of the leader's motion: produces the next pending frame (true) or returns false
  // when every pushed frame has its follower frame.
  absl::StatusOr<bool> Flush(GeneratorState* state, GeneratorScratch* scratch, Mat* follower) const;

  // N streams at once (one GEMM per layer over the streams): leader_frames (N, 3J), row n for
  // *states[n]. Row n of *followers (N, 3J) holds stream n's new follower frame where
  // (*ready)[n] is 1 (rows of streams still filling their lookahead are zero).
  absl::Status PushBatch(const Mat& leader_frames, absl::Span<GeneratorState* const> states,
                         GeneratorScratch* scratch, Mat* followers,
                         std::vector<uint8_t>* ready) const;

 private:
  GeneratorStepper() = default;
  absl::Status StepDecoder(GeneratorState* state, GeneratorScratch* scratch, Mat* follower) const;
  absl::Status PushBatchImpl(const Mat& leader_frames, absl::Span<GeneratorState* const> states,
                             GeneratorScratch* scratch, Mat* followers, std::vector<uint8_t>* ready,
                             bool preroll) const;
  GeneratorConfig config_;
  std::vector<nn::DenseParams<float>> dense_;  // (K), empty without Dense
  std::vector<nn::LstmStepper> lstm_;          // (K)
  std::vector<nn::DecoderStepper> decoder_;    // one (DecoderStepper has no default ctor)
  nn::DenseParams<float> out_;
  std::vector<int> fk_order_;  // exact bones: BoneFkOrder(bone_parents)
  void ApplyBones(Mat* frames) const;
};

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_GENERATOR_H_
