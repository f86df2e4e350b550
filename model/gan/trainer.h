// Training of the conditional hierarchical GAN: alternating discriminator and generator
// updates over length-bucketed batches, AFD evaluation, and checkpoints that resume exactly.
//
// Dimensions: T = frames, B = batch, J = joints, N = classes.
//
// One training step on a batch (real leader A, real follower B, one-hot label of A's class):
//   fake = G(A, label)
//   D step (unless loss.use_discriminator is off): L_D = CE(D(B), onehot) + CE(D(fake), fake
//          targets); one optimiser update of D
//   G step: L_G = lambda_adv CE(D'(fake), onehot) + lambda_b bone + lambda_c cont + lambda_1 L1
//          with D' the updated discriminator; one optimiser update of G
// Batches of an epoch: BucketByLength with seed (seed + epoch), so a run that resumes at an
// epoch boundary replays the same batches; the engine is deterministic, hence a resumed run is
// bit-identical to an uninterrupted one for the same seed and threads.
//
// threads = 2 runs the D step's real pass (forward + backward into a gradient buffer of its
// own) on a second thread while the first computes G(A) and then the fake pass; the two
// gradients are summed in a fixed order (fake + real), so results depend on the thread count
// (1 accumulates real then fake in one buffer) but never on scheduling. The generator step then
// runs inside an nn::ParallelScope: D's two LSTM directions of the adversarial pass and two
// halves of G's encoder streams in backward run on two threads (bit-identical to serial).
//
// Thread safety: none; a Trainer belongs to one thread.
#ifndef MIXMATCH_MODEL_GAN_TRAINER_H_
#define MIXMATCH_MODEL_GAN_TRAINER_H_

#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/gan/discriminator.h"
#include "model/gan/generator.h"
#include "model/gan/losses.h"
#include "model/gan/train_config.h"
#include "model/nn/checkpoint.h"
#include "model/nn/params.h"
#include "model/util/json.h"

namespace mixmatch::gan {

struct EpochStats {
  int epoch = 0;  // 1-based number of the epoch just finished
  int sequences = 0;
  double learning_rate = 0;  // the step size of the epoch (TrainConfig::lr_halflife_epochs)
  double d_loss = 0;         // mean per batch
  double g_loss = 0;         // mean per batch (weighted total)
  double teacher_loss = 0;   // mix_teacher "classifier": its cross-entropy on the real followers
  LossTerms g_terms;         // mean per batch (unweighted terms)
  double seconds = 0;        // wall time of the epoch
  double cpu_seconds = 0;    // process CPU time of the epoch (robust to a busy machine)
  // Wall time of the phases of the epoch's steps (a profile; they sum to about `seconds`).
  double g_forward_seconds = 0;   // G(A) (with threads = 2 also the fake pass of the D step)
  double d_step_seconds = 0;      // the rest of the D step (passes, sum, optimiser; and the
                                  // mix teacher's step with mix_teacher "classifier")
  double g_adv_seconds = 0;       // reconstruction loss and D(fake) forward + backward to fake
  double g_backward_seconds = 0;  // G backward and optimiser
};

struct Evaluation {
  // AFD per label index (docs/reference.md: squared distance of the whole pose vector, summed over
  // valid frames, divided by frames, averaged over the sequences of the class); NaN without
  // sequences.
  std::vector<double> afd;
  std::vector<int> count;  // sequences per label index
  // The mean of the class AFDs (classes without sequences left out; 0 when none): the one mean
  // of every table, of early stopping and of results.json, so that a class with many test
  // sequences counts as much as one with few.
  double mean_afd = 0;
};

// The learning rate of epoch `epoch` (0-based; epochs finished before it) under c's schedule.
double LearningRateAt(const TrainConfig& c, int epoch);

// Bone lengths of a person's frames (T, 3J): (J) the mean over the first `frames` frames (all
// when < 0) of each bone parent(j) -> j; 0 at roots.
std::vector<float> MeanBoneLengths(const Frames& person, const std::vector<int>& parents,
                                   int frames = -1);
// The median over seqs[indices] of their followers' mean bone lengths: the default skeleton.
std::vector<float> TypicalFollowerBones(const std::vector<MotionSequence>& seqs,
                                        const std::vector<int>& indices,
                                        const std::vector<int>& parents);

// The bone lengths an exact-bones generator gives the followers it generates.
enum class FollowerBones {
  kRest,      // the model's typical skeleton (GeneratorConfig::rest_bones): what a client gets
              // without a Rig, and the default of every evaluation
  kRecorded,  // each sequence's recorded follower's mean bone lengths (MeanBoneLengths), as in
              // training: a client that sends its character's Rig.bone_lengths
};

// Generates followers for sequences with one-hot labels of their classes (batched by length),
// or, when `label` is given, with that (1, N) label for every sequence (Interaction Mix:
// multi-hot, negative or scaled labels). `bones` matters only for exact-bones generators.
// REQUIRES: the sequences' classes are in config.class_ids.
absl::StatusOr<std::vector<Frames>> GenerateFollowers(const TrainConfig& config,
                                                      const GeneratorParams<float>& g,
                                                      const std::vector<MotionSequence>& seqs,
                                                      const std::vector<int>& indices,
                                                      const Mat* label = nullptr,
                                                      FollowerBones bones = FollowerBones::kRest);

// AFD of followers[i] (frames of seqs[indices[i]]) against the true followers.
// REQUIRES: followers.size() == indices.size(), each with the sequence's frames.
Evaluation AfdOfFollowers(const TrainConfig& config, const std::vector<MotionSequence>& seqs,
                          const std::vector<int>& indices, const std::vector<Frames>& followers);

// AFD of the generator on seqs[indices] against their true followers.
absl::StatusOr<Evaluation> EvaluateAfd(const TrainConfig& config, const GeneratorParams<float>& g,
                                       const std::vector<MotionSequence>& seqs,
                                       const std::vector<int>& indices);

// Early-stopping bookkeeping (TrainConfig::patience): the best mean validation AFD so far, its
// epoch, and the validations since. Stored in checkpoints so that --resume continues it exactly.
struct EarlyStopping {
  int best_epoch = 0;  // 0 = no validation yet
  double best_afd = std::numeric_limits<double>::infinity();
  int stale = 0;  // validations since the best one

  // Records the mean validation AFD of `epoch`; true when it is a new best (strictly lower).
  bool Update(int epoch, double mean_afd);
  // True when `patience` > 0 validations in a row brought no new best.
  bool Converged(int patience) const { return patience > 0 && stale >= patience; }
  // Metadata keys "early_stopping.best_epoch", ".best_afd" (exact, %.17g), ".stale".
  void ToMetadata(std::map<std::string, std::string>* metadata) const;
  // Absent keys (checkpoints without early stopping) give the initial state; bad values
  // InvalidArgument.
  static absl::StatusOr<EarlyStopping> FromMetadata(
      const std::map<std::string, std::string>& metadata);
};

class Trainer {
 public:
  // InvalidArgument for an invalid config.
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(const TrainConfig& config);

  // Trains one epoch on seqs[indices] (normalised sequences of the config's classes; the bone
  // loss uses the first sequence's skeleton). loss_frame "paper" needs l1_maps: per sequence of
  // seqs its (T, 9) maps of the L1 term (eval::MetricToReferenceRawMaps); InvalidArgument
  // without them, and with them under loss_frame "model".
  absl::StatusOr<EpochStats> TrainEpoch(const std::vector<MotionSequence>& seqs,
                                        const std::vector<int>& indices,
                                        const std::vector<Frames>* l1_maps = nullptr);

  const TrainConfig& config() const { return config_; }
  int epoch() const { return epoch_; }  // epochs finished
  // The generator the training reports: the weight average with ema_decay > 0, else the trained
  // weights.
  const GeneratorParams<float>& generator() const { return ema_on() ? g_ema_ : g_; }
  // The weights the optimiser updates.
  const GeneratorParams<float>& trained_generator() const { return g_; }
  bool ema_on() const { return config_.ema_decay > 0; }
  const DiscriminatorParams<float>& discriminator() const { return d_; }
  // The network whose class softmax the mix term reads (TrainConfig::mix_teacher): the
  // classifier with "classifier", else the discriminator.
  const DiscriminatorParams<float>& mix_teacher() const { return teacher_on() ? c_ : d_; }
  bool teacher_on() const { return config_.mix_teacher == "classifier"; }

  // Everything needed to resume: parameters of G and D, both optimisers' state, the epoch
  // and the config (metadata "config", JSON), format version kTrainConfigVersion. With
  // ema_decay > 0 the generator's tensors hold the average and "train/<name>" the trained
  // weights; with mix_teacher "classifier" the classifier is "teacher/<D's name>" and its
  // optimiser's state "teacher." metadata.
  nn::Checkpoint ToCheckpoint() const;
  // Restores a checkpoint written by ToCheckpoint with the same architecture.
  absl::Status Restore(const nn::Checkpoint& ckpt);

 private:
  explicit Trainer(const TrainConfig& config);
  absl::Status Setup();
  void UpdateAverage();

  TrainConfig config_;
  int epoch_ = 0;
  GeneratorParams<float> g_, g_grad_;
  GeneratorParams<float> g_ema_;  // ema_decay > 0: the weight average
  DiscriminatorParams<float> d_, d_grad_;
  DiscriminatorParams<float> d_grad_real_;  // threads = 2: the real pass's gradients
  DiscriminatorParams<float> c_, c_grad_;   // mix_teacher "classifier"
  nn::ParamRegistry g_reg_, d_reg_, c_reg_;
  std::unique_ptr<nn::Optimizer> g_opt_, d_opt_, c_opt_;
};

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_TRAINER_H_
