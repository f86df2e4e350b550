// The generator's configuration (model/gan/generator.h): sizes, body-part streams, where the
// label enters, the attention window, exact bones, pre-roll; JSON both ways; and the layout of
// one frame's input to each encoder stream.
#ifndef MIXMATCH_MODEL_GAN_GENERATOR_CONFIG_H_
#define MIXMATCH_MODEL_GAN_GENERATOR_CONFIG_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/nn/attention_decoder.h"
#include "model/util/json.h"

namespace mixmatch::gan {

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

// Fills stream k's input for one frame: `pose` (3J) and `label` (N) -> out (C_k).
template <typename S>
inline void StreamFrame(const GeneratorConfig& c, int k, const S* pose, const S* label, S* out) {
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

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_GENERATOR_CONFIG_H_
