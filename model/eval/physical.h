// Physical plausibility of generated motion: bone-length error, foot sliding and
// interpenetration of the two characters.
//
// T = frames, J = joints. Poses are (T, 3J) Frames in METRES with Y up (Units::kMetres: the
// SBU camera frame of sbu_reader.h, or SbuNormalizedRawToMetres of the trainer's poses); every
// frame is valid. Thresholds and radii below are in metres.
#ifndef MIXMATCH_MODEL_EVAL_PHYSICAL_H_
#define MIXMATCH_MODEL_EVAL_PHYSICAL_H_

#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/data/motion.h"
#include "model/data/skeleton.h"

namespace mixmatch::eval {

// ---------------------------------------------------------------------------------------------
// Bone lengths. The reference length of a bone is its mean length over the frames of the
// ground-truth follower (a subject's bones do not change; the mean damps Kinect noise).

struct BoneLengthError {
  double mean_abs = 0;       // mean over frames and bones of |L_pred - L_ref| (metres)
  double mean_relative = 0;  // mean over frames and bones of |L_pred - L_ref| / L_ref
  double mean_std = 0;       // mean over bones of the std of L_pred over frames (metres): jitter
};

// Bones are (child, parent) joint pairs (Skeleton::bones()); bones with L_ref < 1e-6 are skipped.
// All zero when pred has no frames. REQUIRES: truth has at least one frame.
BoneLengthError ComputeBoneLengthError(const Frames& pred, const Frames& truth,
                                       absl::Span<const std::pair<int, int>> bones);

// ---------------------------------------------------------------------------------------------
// Foot sliding. A foot is in contact at frame t when its height (y) is below
// min_y + contact_height, with min_y the lowest height of either foot over the whole sequence
// (the floor is not in the data; Kinect's y axis is close to vertical but the camera may tilt
// slightly, which this relative threshold tolerates). A step (t-1, t) slides when the foot is in
// contact at both frames; its horizontal (x, z) speed is |p(t) - p(t-1)|_xz * fps.

struct FootSlidingOptions {
  double contact_height = 0.05;  // default 5 cm above the lowest foot height
  double fps = 15.0;             // default 15 (SBU)
};

struct FootSliding {
  double mean_speed = 0;  // mean horizontal speed over contact steps (m/s); 0 without any
  int contact_steps = 0;  // steps (t-1, t) with the foot in contact at both frames, both feet
  int steps = 0;          // all steps of both feet: 2 (T - 1)
  double contact_share() const { return steps > 0 ? double(contact_steps) / steps : 0.0; }
};

// foot_joints: the indices of the foot joints (SBU: L_FOOT 11, R_FOOT 14; see FootJoints).
FootSliding ComputeFootSliding(const Frames& motion, absl::Span<const int> foot_joints,
                               const FootSlidingOptions& options = {});
// The feet of a skeleton by name (L_FOOT/R_FOOT, or LeftFoot/RightFoot of BVH rigs);
// InvalidArgument when absent.
absl::StatusOr<std::vector<int>> FootJoints(const Skeleton& skeleton);

// ---------------------------------------------------------------------------------------------
// Interpenetration. Every bone of each person is a capsule (the segment child-parent with a
// radius). Capsules a of person A and b of person B overlap when the distance of their segments
// is below r_a + r_b; the penetration depth is r_a + r_b - distance. A frame penetrates when any
// pair overlaps; its depth is the largest depth of its pairs.

struct Capsule {
  int child = 0, parent = 0;  // joint indices
  double radius = 0;          // metres
};

// The SBU skeleton's capsules, by the bone's child joint (radii are slim half-thicknesses of an
// adult, so that touching skin counts little and only clear overlap counts):
//   HEAD (head-neck) 0.09, NECK (neck-torso, the chest) 0.10, L/R_SHOULDER (neck-shoulder) 0.05,
//   L/R_ELBOW (upper arm) 0.04, L/R_HAND (forearm) 0.035, L/R_HIP (torso-hip, the pelvis) 0.08,
//   L/R_KNEE (thigh) 0.06, L/R_FOOT (shin) 0.045.
// Other skeletons: every bone with radius default_radius.
std::vector<Capsule> DefaultCapsules(const Skeleton& skeleton, double default_radius = 0.05);

struct Interpenetration {
  double frame_share = 0;  // share of frames that penetrate
  double mean_depth = 0;   // mean over penetrating frames of the frame depth (m); 0 when none
  double max_depth = 0;    // largest frame depth (m)
  int frames = 0;
  int penetrating_frames = 0;
};

// Over the frames both persons have (the shorter of the two).
Interpenetration ComputeInterpenetration(const Frames& a, const Frames& b,
                                         const std::vector<Capsule>& capsules);

// ---------------------------------------------------------------------------------------------
// The three above pooled over a set of sequences (follower i against truth i and leader i).

struct PhysicalSummary {
  double bone_abs = 0, bone_rel = 0, bone_std = 0;  // BoneLengthError, mean over sequences
  double slide_speed = 0;                           // mean over all contact steps (m/s)
  double contact_share = 0;                         // contact steps / steps
  double pen_share = 0;                             // penetrating frames / frames
  double pen_depth = 0;                             // mean depth over penetrating frames (m)
  double pen_max = 0;                               // largest depth (m)
};

// Foot sliding is skipped (0) when the skeleton has no named feet.
// REQUIRES: the three vectors have the same size; truth[i] has at least one frame.
PhysicalSummary SummarizePhysical(const std::vector<Frames>& follower,
                                  const std::vector<Frames>& truth,
                                  const std::vector<Frames>& leader, const Skeleton& skeleton);

// Distance between segments [p0, p1] and [q0, q1] (3 doubles each); robust for degenerate
// (zero-length) and parallel segments.
double SegmentDistance(const double* p0, const double* p1, const double* q0, const double* q1);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_PHYSICAL_H_
