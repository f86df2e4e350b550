#include "model/data/normalize.h"

#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace mixmatch {

absl::StatusOr<NormalizationSpec> SpecForSkeleton(const Skeleton& skeleton) {
  static const char* kNames[][3] = {{"TORSO", "L_HIP", "R_HIP"},
                                    {"Hips", "LeftUpLeg", "RightUpLeg"},
                                    {"Hips", "LHipJoint", "RHipJoint"}};
  for (const auto& names : kNames) {
    NormalizationSpec spec;
    spec.root_joint = skeleton.JointIndex(names[0]);
    spec.left_hip = skeleton.JointIndex(names[1]);
    spec.right_hip = skeleton.JointIndex(names[2]);
    if (spec.root_joint >= 0 && spec.left_hip >= 0 && spec.right_hip >= 0) return spec;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "skeleton ", skeleton.name(), ": no root/left-hip/right-hip joints for normalisation"));
}

void NormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints) {
  const float c = tf.cos_yaw, s = tf.sin_yaw;
  for (int j = 0; j < joints; ++j) {
    const float x = in[3 * j] - tf.origin[0];
    const float y = in[3 * j + 1] - tf.origin[1];
    const float z = in[3 * j + 2] - tf.origin[2];
    out[3 * j] = c * x + s * z;
    out[3 * j + 1] = y;
    out[3 * j + 2] = -s * x + c * z;
  }
}

void DenormalizeFrame(const FrameTransform& tf, const float* in, float* out, int joints) {
  const float c = tf.cos_yaw, s = tf.sin_yaw;
  for (int j = 0; j < joints; ++j) {
    const float x = in[3 * j], y = in[3 * j + 1], z = in[3 * j + 2];
    out[3 * j] = c * x - s * z + tf.origin[0];
    out[3 * j + 1] = y + tf.origin[1];
    out[3 * j + 2] = s * x + c * z + tf.origin[2];
  }
}

FrameTransform StreamNormalizer::Next(const float* leader_frame) {
  if (!started_) {
    const float dx = leader_frame[3 * spec_.right_hip] - leader_frame[3 * spec_.left_hip];
    const float dz = leader_frame[3 * spec_.right_hip + 2] - leader_frame[3 * spec_.left_hip + 2];
    const double len = std::sqrt(static_cast<double>(dx) * dx + static_cast<double>(dz) * dz);
    if (len > 1e-12) {  // a degenerate hip line keeps the identity rotation
      cos_yaw_ = static_cast<float>(dx / len);
      sin_yaw_ = static_cast<float>(dz / len);
    }
    started_ = true;
  }
  FrameTransform tf;
  for (int k = 0; k < 3; ++k) tf.origin[k] = leader_frame[3 * spec_.root_joint + k];
  tf.cos_yaw = cos_yaw_;
  tf.sin_yaw = sin_yaw_;
  return tf;
}

NormalizedSequence Normalize(const MotionSequence& seq, const NormalizationSpec& spec) {
  NormalizedSequence out;
  out.motion = seq;
  const int joints = seq.num_joints();
  StreamNormalizer norm(spec);
  out.transforms.reserve(seq.num_frames());
  for (int t = 0; t < seq.num_frames(); ++t) {
    const FrameTransform tf = norm.Next(seq.leader_frames().row(t).data());
    for (int p = 0; p < 2; ++p) {
      NormalizeFrame(tf, seq.persons[p].row(t).data(), out.motion.persons[p].row(t).data(), joints);
    }
    out.transforms.push_back(tf);
  }
  return out;
}

Frames Denormalize(const Frames& frames, const std::vector<FrameTransform>& transforms) {
  Frames out(frames.rows(), frames.cols());
  const int joints = static_cast<int>(frames.cols() / 3);
  for (Eigen::Index t = 0; t < frames.rows(); ++t) {
    DenormalizeFrame(transforms[t], frames.row(t).data(), out.row(t).data(), joints);
  }
  return out;
}

}  // namespace mixmatch
