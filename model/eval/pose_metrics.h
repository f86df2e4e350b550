// Pose-error metrics of generated followers: the paper's AFD, AFD in metres, MPJPE, and
// per-class aggregation.
//
// T = frames, J = joints. Poses are (T, 3J) row-major Frames (model/data/motion.h); a sequence's
// frames are all valid (padding never reaches these functions).
//
// AFD (NOTES.md "Metrics", the reference's computation): for one sequence,
//   AFD = (1 / T) * sum_t |pred(t) - truth(t)|^2
// with |.|^2 the SQUARED Euclidean norm of the whole 3J pose vector (sum over joints and axes, no
// square root), and T the number of valid frames of the sequence. The paper reports it per class
// (the mean over the sequences of that class) in raw SBU units after the reference normalisation
// (normalize.h applied in Units::kSbuRaw), which is what the trainer's sequences hold.
//
// AFD in metres: the same formula on metric poses. Raw SBU units scale x, y, z differently
// (sbu_reader.h), so the normalisation done in raw units is not rigid in metres: metric poses
// are obtained by undoing the normalisation (with the sequence's own transforms) and mapping raw
// units to metres (SbuNormalizedRawToMetres). Distances in metres are invariant to the rigid
// placement, so any common rigid frame gives the same numbers.
//
// MPJPE: mean over valid frames and joints of the Euclidean joint distance (no alignment), in
// the input's units; MpjpeMm of metric poses gives millimetres.
#ifndef MIXMATCH_MODEL_EVAL_POSE_METRICS_H_
#define MIXMATCH_MODEL_EVAL_POSE_METRICS_H_

#include <vector>

#include "absl/types/span.h"
#include "model/data/motion.h"
#include "model/data/normalize.h"

namespace mixmatch::eval {

// The reference AFD of one sequence (see above). 0 when pred has no frames.
// REQUIRES: pred and truth have the same columns and truth has at least pred.rows() frames
// (only the first pred.rows() frames of truth are used).
double SequenceAfd(const Frames& pred, const Frames& truth);

// Mean Euclidean joint distance over frames and joints, in the input's units. 0 without frames.
// REQUIRES: as SequenceAfd.
double SequenceMpjpe(const Frames& pred, const Frames& truth);

// Poses normalised in raw SBU units (the trainer's data) back to the SBU metric camera frame:
// Denormalize with the sequence's transforms, then SbuRawToMetres.
// REQUIRES: transforms.size() >= frames.rows().
Frames SbuNormalizedRawToMetres(const Frames& normalized_raw,
                                const std::vector<FrameTransform>& transforms);

// Means of per-sequence values grouped by class, in a given class order.
struct ClassMeans {
  std::vector<int> class_ids;  // (N) data-set class ids, in report order
  std::vector<double> mean;    // (N) mean over the sequences of the class; NaN when none
  std::vector<int> count;      // (N) sequences of the class
  double mean_all = 0;         // mean over all sequences whose class is listed (0 when none)
  double mean_of_classes = 0;  // unweighted mean of the classes that have sequences
};

// values[i] belongs to class class_of[i]; sequences of classes not in class_ids are ignored.
// REQUIRES: values.size() == class_of.size().
ClassMeans MeanByClass(absl::Span<const double> values, absl::Span<const int> class_of,
                       const std::vector<int>& class_ids);

// Per-sequence pose errors of a set of generated followers.
struct PoseErrors {
  std::vector<double> afd;       // (M) reference AFD in the input units
  std::vector<double> afd_m;     // (M) AFD in square metres (empty without metric poses)
  std::vector<double> mpjpe_mm;  // (M) MPJPE in millimetres (empty without metric poses)
};

// afd from pred / truth in the evaluation units (raw SBU, normalised); afd_m and mpjpe_mm from
// the metric versions pred_m / truth_m when those are non-empty.
// REQUIRES: equal sizes of pred and truth (and of pred_m and truth_m when given).
PoseErrors ComputePoseErrors(const std::vector<Frames>& pred, const std::vector<Frames>& truth,
                             const std::vector<Frames>& pred_m, const std::vector<Frames>& truth_m);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_POSE_METRICS_H_
