// The action-recognition network whose hidden layer gives the FID features (docs/reference.md: the
// field's convention, as Action2Motion, ACTOR and ReGenNet), and recognition accuracy.
//
// Dimensions: T = frames, B = batch, J = joints (C = 3J channels), H = hidden units per
// direction, F = feature dimensions, N = classes.
//
// Architecture (the follower's motion only, like the paper's discriminator):
//   x    (T*B, C)   the follower's poses (the trainer's units: raw SBU after the reference
//                   normalisation), C = 3J; with `velocity` each frame's step from the frame
//                   before is appended (x(t) - x(t-1), zero at t = 0), C = 6J. Standardised per
//                   channel with the training set's mean and std (stored in the checkpoint:
//                   "input/mean", "input/std"); zero on padding
//   y    (T*B, 2H)  BiLSTM(H per direction) (nn/lstm.h)
//   p    (B, 2H)    masked mean of y over the valid frames of each sequence
//   f    (B, F)     tanh(Dense(F)) -- THE FEATURE LAYER (FID, diversity, multimodality)
//   z    (B, N)     Dense(N) logits; softmax cross-entropy against the one-hot class
// Training: Adam (lr 1e-3), batches of length-bucketed sequences (BucketByLength with seed
// seed + epoch), global gradient-norm clipping, Keras initialisers from nn::Rng(seed). The
// engine is deterministic, so a config and a data set give bit-identical weights.
//
// Thread safety: a trained Recognizer is immutable; its const methods may be called from many
// threads.
#ifndef MIXMATCH_MODEL_EVAL_RECOGNIZER_H_
#define MIXMATCH_MODEL_EVAL_RECOGNIZER_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/eval/pose_metrics.h"
#include "model/nn/checkpoint.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"
#include "model/util/json.h"

namespace mixmatch::eval {

inline constexpr int kRecognizerFormatVersion = 1;

struct RecognizerConfig {
  int num_joints = 15;  // J; default SBU
  // Data-set class ids in output order (output k = class_ids[k]). Default the paper's six SBU
  // classes 3..8.
  std::vector<int> class_ids = {3, 4, 5, 6, 7, 8};
  int hidden = 64;              // default 64 per direction
  int feature_dim = 16;         // default 16: per-class FID sets hold 10..40 sequences
  int epochs = 200;             // default 200
  int batch_size = 16;          // default 16
  float learning_rate = 1e-3f;  // default 1e-3 (Adam)
  double clip_norm = 5.0;       // default 5 (global gradient norm; 0 = off)
  uint64_t seed = 1;            // default 1: initialisation and batch order
  // Augmentation while training (default off): every sequence of a batch is turned about the
  // vertical axis by an angle drawn uniformly from +-augment_yaw_degrees and scaled by a factor
  // drawn uniformly from 1 +- augment_scale (about the frame's origin; one draw per sequence
  // and batch, from nn::Rng(seed + 1000003 * (epoch + 1))). The yaw needs isotropic units with
  // Y up (metres); Validate refuses a yaw above 180 and a scale outside [0, 1).
  double augment_yaw_degrees = 0;
  double augment_scale = 0;
  // Default false: the input is the poses alone; true appends each frame's step (see above).
  bool velocity = false;

  int num_classes() const { return static_cast<int>(class_ids.size()); }
  int LabelIndex(int class_id) const;                                     // -1 when not listed
  int input_channels() const { return (velocity ? 6 : 3) * num_joints; }  // C
  absl::Status Validate() const;
  Json ToJson() const;
  static absl::StatusOr<RecognizerConfig> FromJson(const Json& j);
};

struct RecognizerParams {
  nn::BiLstmParams<float> bilstm;  // C -> 2H
  nn::DenseParams<float> feature;  // (2H, F)
  nn::DenseParams<float> head;     // (F, N)

  static RecognizerParams Zeros(const RecognizerConfig& c);
  static RecognizerParams Init(const RecognizerConfig& c, nn::Rng* rng);
  // "r/bilstm/fw/wx", ..., "r/feature/w", "r/head/b".
  std::vector<nn::NamedTensor<float>> Tensors();
};

struct RecognizerOutput {
  nn::MatD features;           // (M, F) feature layer
  nn::MatD probs;              // (M, N) softmax class probabilities
  std::vector<int> predicted;  // (M) predicted data-set class id
};

struct RecognizerTrainStats {
  std::vector<double> epoch_loss;  // mean cross-entropy per batch, per epoch
  double train_accuracy = 0;       // on the training sequences after the last epoch
  double seconds = 0;
};

class Recognizer {
 public:
  // Trains on the followers of seqs[indices]. Sequences of classes outside config.class_ids are
  // skipped. InvalidArgument for an invalid config, no usable sequences or wrong joint counts.
  static absl::StatusOr<Recognizer> Train(const RecognizerConfig& config,
                                          const std::vector<MotionSequence>& seqs,
                                          const std::vector<int>& indices,
                                          RecognizerTrainStats* stats = nullptr);
  // From a checkpoint written by ToCheckpoint. InvalidArgument / NotFound when it is not one.
  static absl::StatusOr<Recognizer> FromCheckpoint(const nn::Checkpoint& ckpt);
  // Weights, input standardisation and metadata "kind" = "recognizer", "config" (JSON),
  // "recognizer_format_version", "feature_layer" (a description).
  nn::Checkpoint ToCheckpoint() const;

  const RecognizerConfig& config() const { return config_; }

  // Features, probabilities and predictions of motions (each (T_i, 3J), T_i >= 1).
  // InvalidArgument on a wrong channel count or an empty motion.
  absl::StatusOr<RecognizerOutput> Run(const std::vector<Frames>& motions) const;

 private:
  Recognizer() = default;
  RecognizerConfig config_;
  RecognizerParams params_;
  nn::Mat input_mean_, input_std_;  // (1, 3J)
};

// Accuracy of the recognizer on motions whose true classes are class_of: per class (the config's
// class order) and overall (mean_all). Uses Run.
absl::StatusOr<ClassMeans> RecognitionAccuracy(const Recognizer& r,
                                               const std::vector<Frames>& motions,
                                               const std::vector<int>& class_of);
// The same from outputs Run already gave (out.predicted[i] against class_of[i]), per class in
// class_ids' order.
ClassMeans RecognitionAccuracy(const RecognizerOutput& out, const std::vector<int>& class_of,
                               const std::vector<int>& class_ids);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_RECOGNIZER_H_
