// The configuration of a training run, stored in every checkpoint (metadata "config", JSON):
// the generator, discriminator and loss configs, the data set's classes, the optimiser and the
// geometry of the data the model sees. Serving reads it back with the generator
// (model/serving/generator_file.h); training is in trainer.h.
#ifndef MIXMATCH_MODEL_GAN_TRAIN_CONFIG_H_
#define MIXMATCH_MODEL_GAN_TRAIN_CONFIG_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/data/normalize.h"
#include "model/gan/discriminator.h"
#include "model/gan/generator.h"
#include "model/gan/losses.h"
#include "model/nn/checkpoint.h"
#include "model/util/json.h"

namespace mixmatch::gan {

inline constexpr int kTrainConfigVersion = 1;

struct TrainConfig {
  GeneratorConfig generator;          // default GeneratorConfig::Offline() (reference SBU sizes)
  DiscriminatorConfig discriminator;  // default reference sizes
  LossConfig loss;                    // default eq. 5 weights
  // Data-set class ids in label order (label index k = class_ids[k]). Default: the paper's six
  // SBU classes 3..8. Its size must equal generator.num_classes and discriminator.num_classes.
  std::vector<int> class_ids = {3, 4, 5, 6, 7, 8};
  int batch_size = 16;                // default 16 (the reference)
  int epochs = 1600;                  // default 1600 (the paper trains 1600-2000)
  uint64_t seed = 1;                  // default 1: parameter init and batch order
  std::string optimizer = "rmsprop";  // default "rmsprop" (the reference); or "adam"
  float learning_rate = 1e-3f;        // default 1e-3 (the reference code; the paper says 1e-2)
  double clip_norm = 0;               // default 0 = no gradient clipping
  // Learning-rate schedule: default 0 = constant. H > 0: epoch e (0-based) trains with
  // learning_rate * 0.5^(e / H), for G and D alike. A function of the epoch alone, so a run
  // stopped at epoch e has trained exactly as the first e epochs of a longer one (the
  // protocol's inner runs pick a budget that its final runs then train to).
  double lr_halflife_epochs = 0;
  // Weight averaging of the generator: default 0 = off. In (0, 1): the trainer keeps the
  // exponential moving average of the generator's weights, ema = ema_decay ema + (1 - ema_decay)
  // w after every generator step (started at the initial weights), and reports it: validation,
  // best.safetensors and the generator tensors of every checkpoint (what serving loads) are the
  // average; the trained weights travel beside it for resuming ("train/" tensors). 0.99 averages
  // over about 100 steps (about 10 epochs of the 147 SBU training sequences in batches of 16).
  double ema_decay = 0;
  int pad_to = 0;              // default 0: pad each batch to its longest sequence
  int validate_every = 10;     // default 10 epochs between validation AFDs (0 = never)
  int checkpoint_every = 100;  // default 100 epochs between checkpoints (0 = only at the end)
  int threads = 1;             // default 1; 2 overlaps the D step's real pass (see above)
  // Convergence (early stopping on the validation set, held-out TRAINING subjects, never the
  // test fold): default 0 = off, train all `epochs`. P > 0: stop once P validations in a row
  // (P * validate_every epochs) have not lowered the best mean validation AFD; `epochs` is then
  // the upper bound. The train command keeps the best-validation checkpoint (best.safetensors).
  // Requires validate_every > 0.
  int patience = 0;
  // Geometry of the data the model sees (the server and tools rebuild it from the checkpoint).
  // units: "sbu_raw" (default, the reference and model version 1: raw SBU units, whose axes
  // have different scales, so a yaw of the world is a shear for the model) or "metres"
  // (isotropic: a rigid motion of the world moves the follower by exactly that motion).
  std::string units = "sbu_raw";
  // heading: "reference" (default: frame 0's hip line), "robust" (normalize.h; metres only) or
  // "axis" (towards the follower's start position: the tools take it from the recorded
  // follower, the server from the request's follower_start; metres only).
  std::string heading = "reference";
  // heading "robust": frames averaged for the heading (NormalizationSpec::heading_frames).
  // Default 1: frame 0 alone fixes the frame; more frames rotate the model's frame over the
  // first frames, which the follower shows as a start jump (measured on SBU: 3 frames gave no
  // better nearest-neighbour AFD than 1 and a larger frame 0 -> 1 jump).
  int heading_frames = 1;
  // origin: "leader" (default: every frame's origin is the leader's root) or "follower_start"
  // (heading axis only): that root moved by the follower's start offset at frame 0
  // (NormalizationSpec::origin_at_follower_start), so the model reads from the leader's input
  // how far away the follower stands, and the follower it generates starts there.
  std::string origin = "leader";
  // origin_lag_frames: default 0 (the origin at each frame's point). L > 0: the origin's
  // horizontal position follows that point with a time constant of L frames at the model's rate
  // (NormalizationSpec::origin_lag_frames), so the leader's steps show in its input.
  double origin_lag_frames = 0;
  // exact_bones: default off. On, the train command sets generator.bone_parents from the data's
  // skeleton and generator.rest_bones to the training followers' median bone lengths, and each
  // training sequence is generated with its true follower's bone lengths.
  bool exact_bones = false;
  // loss_frame: the frame of the L1 term. "model" (default): the model's own normalised frame.
  // "paper" (units metres, SBU data only): each joint's error is mapped into the paper's frame
  // first (raw SBU units after the reference normalisation, eval::MetricToReferenceRawMaps), so
  // the L1 term weighs the axes as the paper's AFD does (camera depth about 4x the image x in
  // squared error) while the model keeps its metric, facing-independent input and output. The
  // train command computes the per-frame maps (ModelData::paper_maps); bone and continuity terms
  // stay in metres.
  std::string loss_frame = "model";
  // mirror_copies: default off. On, the train command adds the mirror image of every training
  // sequence in the model's frame (MirrorNormalized: a left-handed punch from a right-handed
  // one), so an epoch sees twice the sequences. Validation and test sequences are never copied.
  bool mirror_copies = false;
  // role_swap_copies: default off. On (SBU data only), the train command adds, for every
  // training sequence of a symmetric interaction (shaking hands, hugging: SbuSymmetricClasses,
  // fixed by the data layer), the copy with leader and follower exchanged, normalised in the new
  // leader's frame. Validation and test sequences are never copied.
  bool role_swap_copies = false;
  // mix_weight: default 0 = off. w > 0: every batch also generates each leader once more with
  // its own class and one other drawn at random (the multi-hot label e_a + e_b, the label of
  // Interaction Mix) and adds w * lambda_adv * GeneratorClassLoss (losses.h: the cross-entropy
  // of D's real-class softmax against (e_a + e_b) / 2) to the generator's loss: D should see
  // both classes in the mix, whether or not it takes it for fake. A mix has no
  // recorded follower, so it has no reconstruction terms; D does not train on mixes. The draws
  // come from the seed and the epoch (a resumed run draws the same). Needs the discriminator
  // and a label; costs about one more G forward, D pass and G backward per batch.
  double mix_weight = 0;
  // mix_teacher: whose class softmax the mix term asks to see both classes. "discriminator"
  // (default): D's real-class logits, as above. "classifier": a second network with D's
  // architecture (DiscriminatorConfig) trained alongside, on each batch's real followers
  // alone (D's real pass: cross-entropy against their one-hot classes, D's class weights, its
  // own optimiser), so it never sees generated motion and is a recogniser of real followers,
  // like the evaluation's; it costs one more D pass and backward per batch and is stored in
  // checkpoints ("teacher/..."). Needs mix_weight > 0.
  std::string mix_teacher = "discriminator";

  // The label index of a data-set class id, or -1.
  int LabelIndex(int class_id) const;
  absl::Status Validate() const;
  Json ToJson() const;
  // Missing fields keep their defaults; unknown fields are an error.
  static absl::StatusOr<TrainConfig> FromJson(const Json& j);
};

// The normalisation of the model's data (units aside): the skeleton's joints with the config's
// heading, heading frames and origin. InvalidArgument for a skeleton without root and hips.
absl::StatusOr<NormalizationSpec> NormalizationFor(const TrainConfig& config,
                                                   const Skeleton& skeleton);

// The config stored in a checkpoint's metadata.
absl::StatusOr<TrainConfig> ConfigFromCheckpoint(const nn::Checkpoint& ckpt);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_TRAIN_CONFIG_H_
