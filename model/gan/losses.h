// The GAN's objectives (paper eq. 4 and 5, docs/reference.md "Losses") and the ablation switches.
//
// Dimensions: T = frames, B = batch, J = joints (C = 3J), N = classes.
// Sequences are (T*B, C) time-major with a (T, B) 0/1 mask (model/nn/tensor.h).
//
// Generator:      L_G = lambda_adv * CE(D(G(x)), onehot(class))
//                       + lambda_b * L_bone + lambda_c * L_cont + lambda_1 * L_1
// Discriminator:  L_D = CE(D(real), onehot(class)) + CE(D(G(x)), fake targets)
// CE is the engine's weighted softmax cross-entropy with the discriminator's class weights
// (discriminator.h); the generator's adversarial term uses the same weights (B / count for the
// real classes).
#ifndef MIXMATCH_MODEL_GAN_LOSSES_H_
#define MIXMATCH_MODEL_GAN_LOSSES_H_

#include <utility>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/gan/discriminator.h"
#include "model/nn/loss.h"
#include "model/nn/tensor.h"
#include "model/util/json.h"

namespace mixmatch::gan {

struct LossConfig {
  double lambda_adv = 1.0;  // default 1: weight of the adversarial term
  double lambda_b = 0.01;   // default 0.01: bone loss
  double lambda_c = 1.0;    // default 1: continuity loss (the paper's choice over 0.01)
  double lambda_1 = 1.0;    // default 1: L1 loss
  // Default 0 = off. w > 0: adds w * the squared error (the sum over valid frames and channels
  // of (pred - target)^2, per sequence, as the L1 term): the AFD's own form. A deterministic
  // generator trained on L1 tends to the median of the followers it cannot tell apart, on the
  // squared error to their mean, which is what the AFD rewards.
  double lambda_2 = 0;
  // Ablations (paper section 5): each switch removes one term.
  bool use_discriminator = true;  // default on; off = "without D" (no adversarial term)
  bool use_bone = true;           // default on; off = "without bone loss"
  bool use_continuity = true;     // default on; off = "without continuity loss"
  // Default: the reference's velocity-magnitude penalty (docs/reference.md).
  nn::ContinuityMode continuity = nn::ContinuityMode::kVelocityMagnitude;

  absl::Status Validate() const;
  Json ToJson() const;
  static absl::StatusOr<LossConfig> FromJson(const Json& j);
};

// Values of the unweighted terms and the weighted total of what was computed.
struct LossTerms {
  double adv = 0, bone = 0, continuity = 0, l1 = 0;
  double l2 = 0;   // LossConfig::lambda_2's term (0 when off)
  double mix = 0;  // TrainConfig::mix_weight's term (the trainer's; 0 when off)
  double total = 0;
};

// The reconstruction part of L_G (bone, continuity, L1; adv stays 0) of pred vs target.
// *grad (when non-null) = d total / d pred, OVERWRITTEN, (T*B, 3J), zero on padded frames.
// l1_maps (when non-null, (T*B, 9)): the L1 term is nn::MappedL1Loss with these per-row maps
// (TrainConfig::loss_frame "paper").
template <typename S>
LossTerms ReconstructionLoss(const LossConfig& config, const MatT<S>& pred, const MatT<S>& target,
                             const MatT<S>& mask, absl::Span<const std::pair<int, int>> bones,
                             nn::NoDeduce<MatT<S>>* grad,
                             const nn::NoDeduce<MatT<S>>* l1_maps = nullptr);

// The generator's adversarial term for generated followers `fake` (T*B, 3J) of the given class
// indices: CE(D(fake), onehot) (plus binary_weight * BCE(sigmoid(r), real) with binary_head).
// Returns the unweighted value; *d_fake (when non-null) = scale * d CE / d fake. D's parameters are
// not touched.
template <typename S>
absl::StatusOr<double> GeneratorAdversarialLoss(const DiscriminatorConfig& dc,
                                                const DiscriminatorParams<S>& dp,
                                                const MatT<S>& fake, absl::Span<const int> lengths,
                                                absl::Span<const int> classes, S scale,
                                                nn::NoDeduce<MatT<S>>* d_fake);

// Which real classes D sees in generated followers, whether or not it takes them for fake: the
// cross-entropy of the softmax over D's N real-class logits alone (the "fake" logit and the
// binary head left out) against targets (B, N), averaged over the batch. The trainer's mix term
// (TrainConfig::mix_weight) with targets (e_a + e_b) / 2; realism stays the adversarial term's
// job. Returns the unweighted value; *d_fake (when non-null) = scale * d CE / d fake. D's
// parameters are not touched.
template <typename S>
absl::StatusOr<double> GeneratorClassLoss(const DiscriminatorConfig& dc,
                                          const DiscriminatorParams<S>& dp, const MatT<S>& fake,
                                          absl::Span<const int> lengths, const MatT<S>& targets,
                                          S scale, nn::NoDeduce<MatT<S>>* d_fake);

// One term of L_D: CE(D(x), targets) (B, N + 1) with class weights w (ClassWeights), plus,
// with dc.binary_head, binary_weight * BCE(sigmoid(r), is_real) averaged over the batch.
// Returns the value; grads (when non-null) += its gradient. The building block of
// DiscriminatorLoss, public so that the trainer can run the real and the fake pass on two
// threads.
template <typename S>
absl::StatusOr<double> DiscriminatorPass(const DiscriminatorConfig& dc,
                                         const DiscriminatorParams<S>& dp, const MatT<S>& x,
                                         absl::Span<const int> lengths, const MatT<S>& targets,
                                         const std::vector<S>& w, bool is_real,
                                         DiscriminatorParams<S>* grads);

struct DiscriminatorLossTerms {
  double real = 0, fake = 0;
  double total = 0;
};

// L_D on one batch of real and generated followers (with binary_head each pass adds its binary
// term) (both (T*B, 3J) with the same lengths).
// grads (when non-null) += d L_D / d params.
template <typename S>
absl::StatusOr<DiscriminatorLossTerms> DiscriminatorLoss(const DiscriminatorConfig& dc,
                                                         const DiscriminatorParams<S>& dp,
                                                         const MatT<S>& real, const MatT<S>& fake,
                                                         absl::Span<const int> lengths,
                                                         absl::Span<const int> classes,
                                                         DiscriminatorParams<S>* grads);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_LOSSES_H_
