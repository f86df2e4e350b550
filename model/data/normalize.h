// The reference normalisation, streaming-safe, with an exact inverse.
//
// For every frame t: subtract the leader's root joint (SBU: TORSO) of frame t from both persons,
// then rotate about the vertical axis by the yaw that makes the leader's hip line (left hip to
// right hip) at frame 0 lie along +x. Frame t uses frames <= t only (frame 0 fixes the yaw), so a
// server applies the same code frame by frame with StreamNormalizer.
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

#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

struct NormalizationSpec {
  int root_joint = 2;  // SBU TORSO
  int left_hip = 9;    // SBU L_HIP
  int right_hip = 12;  // SBU R_HIP
};

// From the skeleton's joint names (TORSO/L_HIP/R_HIP or, for BVH rigs, Hips/LeftUpLeg/
// RightUpLeg); InvalidArgument when the skeleton lacks them.
absl::StatusOr<NormalizationSpec> SpecForSkeleton(const Skeleton& skeleton);

// The rigid map of one frame.
struct FrameTransform {
  float origin[3] = {0, 0, 0};  // the leader's root joint at this frame
  float cos_yaw = 1, sin_yaw = 0;
};

// Normalises / denormalises one person's frame of J joints (3J floats). in and out may alias.
void NormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints);
void DenormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints);

// Streams frames of the leader; each call returns the transform for that frame.
class StreamNormalizer {
 public:
  explicit StreamNormalizer(const NormalizationSpec& spec) : spec_(spec) {}
  // `leader_frame` holds the leader's 3J coordinates at the next frame.
  FrameTransform Next(const float* leader_frame);
  bool started() const { return started_; }

 private:
  NormalizationSpec spec_;
  bool started_ = false;
  float cos_yaw_ = 1, sin_yaw_ = 0;
};

// Whole-sequence form: the normalised copy of `seq` (both persons) and the per-frame transforms.
struct NormalizedSequence {
  MotionSequence motion;
  std::vector<FrameTransform> transforms;  // (T)
};
NormalizedSequence Normalize(const MotionSequence& seq, const NormalizationSpec& spec);
// Maps a normalised person's (T, 3J) frames back with the sequence's transforms.
// REQUIRES: frames.rows() <= transforms.size().
Frames Denormalize(const Frames& frames, const std::vector<FrameTransform>& transforms);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_NORMALIZE_H_
