// Streaming inference of the online generator (float): one leader frame in, a follower frame
// out once the lookahead has filled, for many streams at once (PushBatch: one GEMM per layer
// over the streams). The outputs equal GeneratorForward on the whole sequence (to float
// rounding): model/gan/generator.h.
#ifndef MIXMATCH_MODEL_GAN_GENERATOR_STEPPER_H_
#define MIXMATCH_MODEL_GAN_GENERATOR_STEPPER_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/gan/generator.h"
#include "model/nn/attention_decoder.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"

namespace mixmatch::gan {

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

#endif  // MIXMATCH_MODEL_GAN_GENERATOR_STEPPER_H_
