// Motion-quality figures a character rig cares about: how far joints move between consecutive
// frames (the start jump against the rest of the motion) and how much bone lengths change.
//
// T = frames, J = joints; poses are (T, 3J) Frames in metres (any rigid frame: every figure is a
// distance).
#ifndef MIXMATCH_MODEL_EVAL_MOTION_QUALITY_H_
#define MIXMATCH_MODEL_EVAL_MOTION_QUALITY_H_

#include <utility>
#include <vector>

#include "absl/types/span.h"
#include "model/data/motion.h"

namespace mixmatch::eval {

// Step t (t = 1..T-1): the mean over joints of |p_j(t) - p_j(t-1)| (metres). T-1 values.
std::vector<double> FrameSteps(const Frames& motion);

// Step t: the largest |p_j(t) - p_j(t-1)| over joints (metres), the jump a viewer sees.
std::vector<double> MaxJointSteps(const Frames& motion);

// Per step t: the largest |L_b(t) - L_b(t-1)| over bones (metres). T-1 values.
std::vector<double> BoneChanges(const Frames& motion, absl::Span<const std::pair<int, int>> bones);

// Largest |L_b(t) - want_b| over frames and bones (metres); want (J) by child joint.
double MaxBoneError(const Frames& motion, absl::Span<const std::pair<int, int>> bones,
                    absl::Span<const float> want);

struct Spread {
  int n = 0;
  double median = 0, p90 = 0, p99 = 0, max = 0;
};
// Order statistics (nearest rank) of `values`; all zero when empty.
Spread Summarize(std::vector<double> values);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_MOTION_QUALITY_H_
