// The multi-class discriminator (docs/reference.md "Discriminator"): the follower's motion only in,
// N + 1 class logits out (N interaction classes and one "fake" class, index N).
//
// Dimensions: T = frames (T <= T_max), B = batch, J = joints, H = hidden units per direction,
// N = classes, L = stacked BiLSTM layers.
//
//   x   (T*B, 3J)        follower motion (zero on padded frames)
//   y_l (T*B, 2H)        BiLSTM layer l (l = 1..L) over y_{l-1}
//   f   (B, T_max * 2H)  flatten over time: frame t occupies columns [t*2H, (t+1)*2H); frames
//                        beyond T (and padded frames, whose BiLSTM rows are zero) contribute 0
//   z   (B, N + 1)       Dense(N + 1) logits; softmax is applied by the loss
//   r   (B, 1)           with binary_head only (the Men et al. 2022 baseline): a second head,
//                        Dense(1) over the same flattened features, the real/fake logit
//                        (sigmoid applied by the loss); the forward returns [z | r] (B, N + 2)
// The flatten + Dense is computed blockwise, z = sum_t y_L(t) W_t + b, without building f.
//
// Targets (Targets*): a real follower gets its one-hot class; a generated one 0.9 on "fake"
// and 0.1 / N on every real class. Class weights: B / count(class in this batch) for the real
// classes (1 for a class absent from the batch; it is never the argmax of a target then) and
// 2 for "fake".
#ifndef MIXMATCH_MODEL_GAN_DISCRIMINATOR_H_
#define MIXMATCH_MODEL_GAN_DISCRIMINATOR_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"
#include "model/nn/tensor.h"
#include "model/util/json.h"

namespace mixmatch::gan {

using nn::Mat;
using nn::MatT;

struct DiscriminatorConfig {
  int num_joints = 15;  // J; default SBU
  int num_classes = 6;  // N; default the paper's six SBU classes
  int hidden = 200;     // default 200 per direction
  int layers = 2;       // default 2 stacked BiLSTMs
  int max_frames = 46;  // T_max; default 46 (the longest SBU sequence, the reference's padding)
  float fake_target = 0.9f;  // default 0.9 on "fake" for generated motion
  float fake_weight = 2.0f;  // default 2: class weight of "fake"
  // Men et al. 2022 baseline: an extra binary real/fake head (sigmoid cross-entropy, weight
  // binary_weight, averaged over the batch) beside the (N + 1)-way one. Default off. The
  // baseline as the paper compares it: this on and generator.label = "none" (no label input).
  bool binary_head = false;
  float binary_weight = 1.0f;  // default 1

  int num_logits() const { return num_classes + 1 + (binary_head ? 1 : 0); }

  absl::Status Validate() const;
  Json ToJson() const;
  static absl::StatusOr<DiscriminatorConfig> FromJson(const Json& j);
};

template <typename S>
struct DiscriminatorParams {
  std::vector<nn::BiLstmParams<S>> layers;  // (L): 3J -> 2H, then 2H -> 2H
  nn::DenseParams<S> head;                  // (T_max * 2H, N + 1)
  nn::DenseParams<S> binary;                // (T_max * 2H, 1); empty without binary_head

  static DiscriminatorParams Zeros(const DiscriminatorConfig& config);
  static DiscriminatorParams Init(const DiscriminatorConfig& config, nn::Rng* rng);
  // "d/bilstm<l>/fw/wx", ..., "d/head/w", "d/head/b" (and "d/binary/w", "d/binary/b").
  std::vector<nn::NamedTensor<S>> Tensors();
};

template <typename S>
struct DiscriminatorCache {
  int T = 0, B = 0;
  std::vector<int> lengths;            // (B)
  std::vector<MatT<S>> inputs;         // (L) input of layer l: x, y_1, ..., y_{L-1}
  std::vector<nn::BiLstmCache<S>> bi;  // (L)
  MatT<S> top;                         // (T*B, 2H) y_L
};

// x (T*B, 3J), lengths (B) -> logits (B, num_logits()): N + 1 class logits, then the binary
// logit with binary_head. InvalidArgument on bad shapes or T > T_max.
template <typename S>
absl::Status DiscriminatorForward(const DiscriminatorConfig& config,
                                  const DiscriminatorParams<S>& p, const MatT<S>& x,
                                  absl::Span<const int> lengths, MatT<S>* logits,
                                  DiscriminatorCache<S>* cache);

// d_logits (B, num_logits()) -> grads += parameter gradients (when non-null), *dx = (T*B, 3J)
// (when non-null). REQUIRES: cache from the matching forward call.
template <typename S>
void DiscriminatorBackward(const DiscriminatorConfig& config, const DiscriminatorParams<S>& p,
                           const DiscriminatorCache<S>& cache, const MatT<S>& d_logits,
                           DiscriminatorParams<S>* grads, nn::NoDeduce<MatT<S>>* dx);

// (B, N + 1) targets of real followers of the given class indices (0..N-1).
template <typename S>
MatT<S> RealTargets(const DiscriminatorConfig& config, absl::Span<const int> classes);
// (B, N + 1) targets of generated followers.
template <typename S>
MatT<S> FakeTargets(const DiscriminatorConfig& config, int batch);
// (N + 1) class weights for a batch of real class indices.
template <typename S>
std::vector<S> ClassWeights(const DiscriminatorConfig& config, absl::Span<const int> classes);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_DISCRIMINATOR_H_
