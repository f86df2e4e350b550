// Normalisation of a two-person sequence to the leader's frame, streaming-safe, with an exact
// inverse.
//
// For every frame t: subtract the leader's root joint (SBU: TORSO) of frame t from both persons,
// then rotate about the vertical axis by a yaw (the heading) that turns the leader's right
// direction onto +x. Frame t uses frames <= t only, so a server applies the same code frame by
// frame with StreamNormalizer. Two headings:
//
//   Heading::kReference  the authors' code: the hip line (left hip to right hip) of frame 0.
//                        A swapped left/right label at frame 0 turns the scene by ~180 degrees.
//   Heading::kRobust     the sum of the hip and shoulder lines, averaged over the first
//                        `heading_frames` frames (default 1; frame t < heading_frames uses
//                        frames 0..t, then the yaw is fixed), and a facing check: arms cannot reach
//                        far behind the body, so when the elbows and hands lie on average more than
//                        `mirror_cue` behind the torso (against the facing that the labels imply),
//                        the labels are taken as mirrored and the heading is turned by 180 degrees.
//                        The threshold is in metres: use it on metric, isotropic coordinates.
//   Heading::kAxis       the interaction axis: the leader faces the follower, that is forward is
//                        the horizontal direction from the leader's root to the follower's root
//                        at frame 0. It needs the follower's start position
//                        (StreamNormalizer::SetFollowerStart), which the whole-sequence Normalize
//                        takes from the follower. On SBU the follower stands where the recording
//                        set put it (within 6 degrees of one camera axis), while its bearing from
//                        the leader's body heading spreads by 28 degrees: this frame removes that
//                        guess. Metric units.
//
// The origin of frame t is the leader's root at frame t. With origin_at_follower_start (kAxis
// only) it is that root moved by the follower's start offset: the horizontal vector from the
// leader's root to the follower's root at frame 0, fixed for the sequence. The follower then
// starts at the origin (horizontally) and the leader's root sits at (0, y, d) for a follower
// standing d ahead, so the model reads how far away the follower stands from the leader's input,
// and a follower it generates starts where the client's follower stands.
//
// In the normalised frame the leader's right points along +x, up is +y and the leader faces -z
// (forward = up x right).
//
// The code is unit-agnostic: it works in metres (Y up) and in raw SBU units (whose y axis is the
// image's, pointing down: the rotation is about the same axis). The reference computes its AFD
// after normalising in raw units; since raw units scale x and z differently, that is not the same
// as normalising in metres, so callers normalise in the units they report in.
//
// Forward:  n = R (p - origin_t)          Inverse:  p = R^T n + origin_t
// with R the rotation about y by -yaw:  x' = c x + s z,  z' = -s x + c z  (c = cos yaw, s = sin).
#ifndef MIXMATCH_MODEL_DATA_NORMALIZE_H_
#define MIXMATCH_MODEL_DATA_NORMALIZE_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

enum class Heading {
  kReference,  // frame 0's hip line (the authors' code; the paper-comparable AFD uses it)
  kRobust,     // hips + shoulders over the first frames, with the facing check (metric units)
  kAxis,       // towards the follower's start position (metric units; needs that position)
};
const char* HeadingName(Heading h);
absl::StatusOr<Heading> ParseHeading(const std::string& name);  // "reference"|"robust"|"axis"

struct NormalizationSpec {
  int root_joint = 2;      // SBU TORSO
  int left_hip = 9;        // SBU L_HIP
  int right_hip = 12;      // SBU R_HIP
  int left_shoulder = 3;   // SBU L_SHOULDER; -1: the robust heading uses the hips only
  int right_shoulder = 6;  // SBU R_SHOULDER
  std::vector<int> arm_joints = {4, 5, 7, 8};  // SBU elbows and hands (the facing check)
  Heading heading = Heading::kReference;       // default the reference's
  int heading_frames = 1;   // kRobust: frames averaged (default 1: a fixed frame from frame 0)
  double mirror_cue = 0.2;  // kRobust: metres behind the torso (mean over arm_joints)
  bool origin_at_follower_start = false;  // kAxis: the origin moved by the start offset (above)
  // Default 0: the origin's horizontal position is that of frame t (above). L > 0: it follows
  // that point with a lag, as its exponential moving average with a time constant of L frames
  // (started at frame 0's), so the model sees the leader's own steps (a punch's approach) and
  // gives the follower's steps over ground, while over a long stream the frame still follows
  // the leader. Linear in the positions: a rigid motion of the world moves it alike.
  double origin_lag_frames = 0;
};

// From the skeleton's joint names (TORSO/L_HIP/R_HIP or, for BVH rigs, Hips/LeftUpLeg/
// RightUpLeg; shoulders and arms where named); InvalidArgument when it lacks root or hips.
absl::StatusOr<NormalizationSpec> SpecForSkeleton(const Skeleton& skeleton,
                                                  Heading heading = Heading::kReference);

// The rigid map of one frame.
struct FrameTransform {
  float origin[3] = {0, 0, 0};  // the leader's root joint at this frame (+ the start offset)
  float cos_yaw = 1, sin_yaw = 0;
};

// Normalises / denormalises one person's frame of J joints (3J floats). in and out may alias.
void NormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints);
void DenormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints);

// Streams frames of the leader; each call returns the transform for that frame.
class StreamNormalizer {
 public:
  explicit StreamNormalizer(const NormalizationSpec& spec);
  // kAxis: the follower's root (x, y, z) at frame 0; before the first Next. Without it (or with
  // the follower straight above the leader) the yaw stays the identity.
  void SetFollowerStart(const float* root_xyz);
  // `leader_frame` holds the leader's 3J coordinates at the next frame.
  FrameTransform Next(const float* leader_frame);
  bool started() const { return frames_ > 0; }
  // kRobust: the facing check turned the labels' heading by 180 degrees.
  bool mirrored() const { return mirrored_; }

  // Everything Next depends on, to save a stream and continue it elsewhere (a resumed
  // session): a normaliser set to another's state() returns the same transforms from there.
  struct State {
    int frames = 0;
    float cos_yaw = 1, sin_yaw = 0;
    bool mirrored = false;
    double right[2] = {0, 0};
    std::vector<float> arms;
    float offset[2] = {0, 0};  // origin_at_follower_start: the start offset (x, z)
    float lagged[2] = {0, 0};  // origin_lag_frames: the last frame's origin (x, z)
  };
  State state() const;
  void set_state(const State& s);

 private:
  void UpdateYaw(const float* leader_frame);
  NormalizationSpec spec_;
  int frames_ = 0;
  float cos_yaw_ = 1, sin_yaw_ = 0;
  bool mirrored_ = false;
  // kRobust, the first heading_frames frames: the summed right vector (x, z) and, per frame,
  // the arm joints' horizontal offsets from the root (x, z pairs).
  double right_[2] = {0, 0};
  std::vector<float> arms_;
  bool has_follower_start_ = false;  // kAxis
  float follower_start_[3] = {0, 0, 0};
  float offset_[2] = {0, 0};  // origin_at_follower_start: set at frame 0
  float lagged_[2] = {0, 0};  // origin_lag_frames: the last frame's origin (x, z)
  float lag_step_ = 0;        // origin_lag_frames: the moving average's weight of a new frame
};

// The point `distance` in front of a person's root at one frame (3J), facing as Heading::kRobust
// reads it from that frame alone (hips and shoulders, the facing check): where a follower would
// stand, for a client that has none of its own (a follower start for Heading::kAxis). Metric
// units, Y up. out: x, y, z (y the root's).
void PointInFront(const NormalizationSpec& spec, const float* frame, double distance, float* out);

// Whole-sequence form: the normalised copy of `seq` (both persons) and the per-frame transforms.
struct NormalizedSequence {
  MotionSequence motion;
  std::vector<FrameTransform> transforms;  // (T)
  bool mirrored = false;                   // kRobust: the facing check turned the heading
};
NormalizedSequence Normalize(const MotionSequence& seq, const NormalizationSpec& spec);
// Maps a normalised person's (T, 3J) frames back with the sequence's transforms.
// REQUIRES: frames.rows() <= transforms.size().
Frames Denormalize(const Frames& frames, const std::vector<FrameTransform>& transforms);

// The mirror image of a normalised sequence (both persons) in the leader's sagittal plane: x -> -x
// in the normalised frame (whose +x is the leader's right) and left and right joints exchanged
// (MirrorPartners), so that the copy is again a normalised sequence (the leader's right on +x).
// A training copy: a left-handed punch from a right-handed one. The id gets "~mirror".
MotionSequence MirrorNormalized(const MotionSequence& normalized);

// Checks a normalised sequence the way a person would: the two face each other, so the
// follower's root at frame 0 should be in front of the leader (z < 0 in metres, z > 0 in raw
// SBU units, whose y points down; MotionSequence::units says which). Returns "" when it is,
// else a short reason ("follower behind the leader (z = 0.41)").
std::string CheckNormalized(const MotionSequence& normalized, const NormalizationSpec& spec);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_NORMALIZE_H_
