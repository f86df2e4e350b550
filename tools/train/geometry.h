// The data a model sees, in the geometry its training config names (TrainConfig::units,
// heading), and the paper-comparable AFD of what it generates.
//
// A model in "sbu_raw" units sees the reference normalisation in raw SBU units: its sequences
// are the paper's frame, and the AFD is computed on them directly. A model in "metres" sees the
// SBU camera frame in metres normalised with its heading; the paper-comparable AFD maps each
// generated follower back to the reference frame in raw units first
// (eval::MetricNormalizedToReferenceRaw), so the two kinds of model report the same quantity.
#ifndef MIXMATCH_TOOLS_TRAIN_GEOMETRY_H_
#define MIXMATCH_TOOLS_TRAIN_GEOMETRY_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/data/normalize.h"
#include "model/eval/motion_quality.h"
#include "model/gan/trainer.h"

namespace mixmatch::tools {

struct ModelData {
  std::string units;                                    // "sbu_raw" or "metres"
  std::vector<MotionSequence> seqs;                     // normalised, in the model's units
  std::vector<std::vector<FrameTransform>> transforms;  // the model's, per sequence
  // Metres models only: raw units, reference normalisation (the truth of the paper's AFD).
  std::vector<MotionSequence> reference;
  std::vector<std::vector<FrameTransform>> reference_transforms;
  // Metres models only: per sequence (T, 9), the linear map of an error in the model's frame
  // into the reference frame in raw units (eval::MetricToReferenceRawMaps; the L1 maps of
  // TrainConfig::loss_frame "paper").
  std::vector<Frames> paper_maps;
  // Sequences whose normalisation still puts the follower behind the leader ("id: reason").
  std::vector<std::string> unnormalised;
  // Robust heading: sequences whose left/right labels the facing check took as mirrored (ids).
  std::vector<std::string> mirrored;
};

// `metres`: SBU sequences in either unit (MotionSequence::units; converted as needed, so a raw
// model reads raw files without a round trip). Synthetic data (not SBU) has no raw units:
// `sbu` = false normalises it as it is and keeps the AFD in the model's own units.
absl::StatusOr<ModelData> NormalizeForModel(const std::vector<MotionSequence>& metres,
                                            const gan::TrainConfig& config, bool sbu = true);

// Reads the SBU data set's paper classes (config.class_ids) in the model's units and normalises
// it for the model: ReadSbuDataset + NormalizeForModel.
absl::StatusOr<ModelData> LoadModelData(const std::string& sbu_dir, const gan::TrainConfig& config);

// With exact bones on and no bone_parents yet: sets generator.bone_parents from the skeleton
// and rest_bones to the median follower bones of data.seqs[train].
void SetDefaultBones(const ModelData& data, const std::vector<int>& train,
                     gan::TrainConfig* config);

// TrainConfig::mirror_copies: appends the mirror image (MirrorNormalized) of every sequence of
// *train to data->seqs and its index to *train. The copies keep their originals' transforms and
// reference data (they are trained on, never scored); their L1 maps are the originals' composed
// with the reflection. FailedPrecondition when the skeleton has no left/right joint pairs.
absl::Status AddMirroredCopies(ModelData* data, std::vector<int>* train);

// The L1 maps a trainer needs for config.loss_frame: &data.paper_maps for "paper" (the data
// must be SBU in metres), nullptr for "model".
absl::StatusOr<const std::vector<Frames>*> L1MapsFor(const gan::TrainConfig& config,
                                                     const ModelData& data);

// Paper-comparable AFD of followers generated in the model's frame for data.seqs[indices].
gan::Evaluation PaperAfdOfFollowers(const gan::TrainConfig& config, const ModelData& data,
                                    const std::vector<int>& indices,
                                    const std::vector<Frames>& followers);
absl::StatusOr<gan::Evaluation> PaperAfd(const gan::TrainConfig& config,
                                         const gan::GeneratorParams<float>& g,
                                         const ModelData& data, const std::vector<int>& indices,
                                         const gan::Mat* label = nullptr);

// Motion quality of followers generated with their own one-hot labels, in metres (the SBU
// camera frame), beside the real followers of the same sequences.
struct MotionQuality {
  int sequences = 0;
  eval::Spread start_jump, real_start;  // frame 0 -> 1 step per sequence (metres)
  // Frame 0: the horizontal distance of the follower's root from the real follower's, the
  // position a request sends as follower_start (metres; the real followers' is 0).
  eval::Spread start_error;
  eval::Spread steps, real_steps;              // every later step t -> t+1 (metres)
  eval::Spread bone_change;                    // per step, the largest bone-length change (metres)
  double bone_error = 0, real_bone_error = 0;  // mean |L - L_real mean| (metres)
  double bone_jitter = 0, real_bone_jitter = 0;  // mean std of a bone's length (metres)
  double max_rest_error = -1;  // exact bones: largest |L - rest_bones| (metres); -1 otherwise
  // AFD in metres (eval/pose_metrics.h) in the camera frame: per label index, mean of classes.
  std::vector<double> afd_metres;
  double afd_metres_mean = 0;
};
absl::StatusOr<MotionQuality> MeasureMotion(const gan::TrainConfig& config,
                                            const gan::GeneratorParams<float>& g,
                                            const ModelData& data, const std::vector<int>& indices);
// A model's frame back to the SBU camera frame in metres.
Frames ToCameraMetres(const ModelData& data, int index, const Frames& model_frame);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_GEOMETRY_H_
