#include "model/data/normalize.h"

#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch {

const char* HeadingName(Heading h) {
  switch (h) {
    case Heading::kRobust:
      return "robust";
    case Heading::kAxis:
      return "axis";
    case Heading::kReference:
      break;
  }
  return "reference";
}

absl::StatusOr<Heading> ParseHeading(const std::string& name) {
  if (name == "reference") return Heading::kReference;
  if (name == "robust") return Heading::kRobust;
  if (name == "axis") return Heading::kAxis;
  return absl::InvalidArgumentError(
      absl::StrCat("heading: \"", name, "\" (expected reference, robust or axis)"));
}

absl::StatusOr<NormalizationSpec> SpecForSkeleton(const Skeleton& skeleton, Heading heading) {
  // root, left hip, right hip, left shoulder, right shoulder, elbows and hands.
  static const char* kNames[][9] = {{"TORSO", "L_HIP", "R_HIP", "L_SHOULDER", "R_SHOULDER",
                                     "L_ELBOW", "L_HAND", "R_ELBOW", "R_HAND"},
                                    {"Hips", "LeftUpLeg", "RightUpLeg", "LeftArm", "RightArm",
                                     "LeftForeArm", "LeftHand", "RightForeArm", "RightHand"},
                                    {"Hips", "LHipJoint", "RHipJoint", "LeftArm", "RightArm",
                                     "LeftForeArm", "LeftHand", "RightForeArm", "RightHand"}};
  for (const auto& names : kNames) {
    NormalizationSpec spec;
    spec.heading = heading;
    spec.root_joint = skeleton.JointIndex(names[0]);
    spec.left_hip = skeleton.JointIndex(names[1]);
    spec.right_hip = skeleton.JointIndex(names[2]);
    spec.left_shoulder = skeleton.JointIndex(names[3]);
    spec.right_shoulder = skeleton.JointIndex(names[4]);
    if (spec.left_shoulder < 0 || spec.right_shoulder < 0) {
      spec.left_shoulder = spec.right_shoulder = -1;
    }
    spec.arm_joints.clear();
    for (int k = 5; k < 9; ++k) {
      if (const int j = skeleton.JointIndex(names[k]); j >= 0) spec.arm_joints.push_back(j);
    }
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

void StreamNormalizer::SetFollowerStart(const float* root_xyz) {
  has_follower_start_ = true;
  for (int k = 0; k < 3; ++k) follower_start_[k] = root_xyz[k];
}

void StreamNormalizer::UpdateYaw(const float* f) {
  if (spec_.heading == Heading::kAxis) {
    if (!has_follower_start_) return;
    // Forward (towards the follower) = (s, -c) in (x, z), as for the other headings.
    const double fx = static_cast<double>(follower_start_[0]) - f[3 * spec_.root_joint];
    const double fz = static_cast<double>(follower_start_[2]) - f[3 * spec_.root_joint + 2];
    const double len = std::hypot(fx, fz);
    if (len <= 1e-12) return;
    cos_yaw_ = static_cast<float>(-fz / len);
    sin_yaw_ = static_cast<float>(fx / len);
    return;
  }
  const auto line = [f](int l, int r, double* out) {
    out[0] += static_cast<double>(f[3 * r]) - f[3 * l];
    out[1] += static_cast<double>(f[3 * r + 2]) - f[3 * l + 2];
  };
  double right[2] = {0, 0};
  if (spec_.heading == Heading::kReference) {
    line(spec_.left_hip, spec_.right_hip, right);
  } else {
    line(spec_.left_hip, spec_.right_hip, right_);
    if (spec_.left_shoulder >= 0) line(spec_.left_shoulder, spec_.right_shoulder, right_);
    for (int j : spec_.arm_joints) {
      arms_.push_back(f[3 * j] - f[3 * spec_.root_joint]);
      arms_.push_back(f[3 * j + 2] - f[3 * spec_.root_joint + 2]);
    }
    right[0] = right_[0];
    right[1] = right_[1];
  }
  const double len = std::hypot(right[0], right[1]);
  if (len <= 1e-12) return;  // a degenerate line keeps the previous (initially identity) yaw
  double c = right[0] / len, s = right[1] / len;
  mirrored_ = false;
  if (spec_.heading == Heading::kRobust && !arms_.empty()) {
    // Forward = up x right = (s, -c) in (x, z). Mean forward offset of the arm joints.
    double cue = 0;
    for (size_t i = 0; i < arms_.size(); i += 2) cue += arms_[i] * s - arms_[i + 1] * c;
    cue /= static_cast<double>(arms_.size() / 2);
    if (cue < -spec_.mirror_cue) {
      mirrored_ = true;
      c = -c;
      s = -s;
    }
  }
  cos_yaw_ = static_cast<float>(c);
  sin_yaw_ = static_cast<float>(s);
}

StreamNormalizer::StreamNormalizer(const NormalizationSpec& spec)
    : spec_(spec),
      lag_step_(spec.origin_lag_frames > 0
                    ? static_cast<float>(-std::expm1(-1.0 / spec.origin_lag_frames))
                    : 0.0f) {}

FrameTransform StreamNormalizer::Next(const float* leader_frame) {
  const int frames = spec_.heading == Heading::kRobust ? std::max(1, spec_.heading_frames) : 1;
  if (frames_ < frames) UpdateYaw(leader_frame);
  const float* root = leader_frame + 3 * spec_.root_joint;
  if (frames_ == 0 && spec_.origin_at_follower_start && spec_.heading == Heading::kAxis &&
      has_follower_start_) {
    offset_[0] = follower_start_[0] - root[0];
    offset_[1] = follower_start_[2] - root[2];
  }
  FrameTransform tf;
  for (int k = 0; k < 3; ++k) tf.origin[k] = root[k];
  tf.origin[0] += offset_[0];
  tf.origin[2] += offset_[1];
  if (spec_.origin_lag_frames > 0) {
    if (frames_ > 0) {
      tf.origin[0] = lagged_[0] + lag_step_ * (tf.origin[0] - lagged_[0]);
      tf.origin[2] = lagged_[1] + lag_step_ * (tf.origin[2] - lagged_[1]);
    }
    lagged_[0] = tf.origin[0];
    lagged_[1] = tf.origin[2];
  }
  ++frames_;
  tf.cos_yaw = cos_yaw_;
  tf.sin_yaw = sin_yaw_;
  return tf;
}

StreamNormalizer::State StreamNormalizer::state() const {
  State s;
  s.frames = frames_;
  s.cos_yaw = cos_yaw_;
  s.sin_yaw = sin_yaw_;
  s.mirrored = mirrored_;
  s.right[0] = right_[0];
  s.right[1] = right_[1];
  s.arms = arms_;
  s.offset[0] = offset_[0];
  s.offset[1] = offset_[1];
  s.lagged[0] = lagged_[0];
  s.lagged[1] = lagged_[1];
  return s;
}

void StreamNormalizer::set_state(const State& s) {
  frames_ = s.frames;
  cos_yaw_ = s.cos_yaw;
  sin_yaw_ = s.sin_yaw;
  mirrored_ = s.mirrored;
  right_[0] = s.right[0];
  right_[1] = s.right[1];
  arms_ = s.arms;
  offset_[0] = s.offset[0];
  offset_[1] = s.offset[1];
  lagged_[0] = s.lagged[0];
  lagged_[1] = s.lagged[1];
}

void PointInFront(const NormalizationSpec& spec, const float* frame, double distance, float* out) {
  NormalizationSpec robust = spec;
  robust.heading = Heading::kRobust;
  robust.heading_frames = 1;
  StreamNormalizer norm(robust);
  const FrameTransform tf = norm.Next(frame);
  const float ahead[3] = {0, 0, static_cast<float>(-distance)};  // forward is -z
  DenormalizeFrame(tf, ahead, out, 1);
}

NormalizedSequence Normalize(const MotionSequence& seq, const NormalizationSpec& spec) {
  NormalizedSequence out;
  out.motion = seq;
  const int joints = seq.num_joints();
  StreamNormalizer norm(spec);
  if (spec.heading == Heading::kAxis && seq.num_frames() > 0) {
    norm.SetFollowerStart(seq.follower_frames().row(0).data() + 3 * spec.root_joint);
  }
  out.transforms.reserve(seq.num_frames());
  for (int t = 0; t < seq.num_frames(); ++t) {
    const FrameTransform tf = norm.Next(seq.leader_frames().row(t).data());
    for (int p = 0; p < 2; ++p) {
      NormalizeFrame(tf, seq.persons[p].row(t).data(), out.motion.persons[p].row(t).data(), joints);
    }
    out.transforms.push_back(tf);
  }
  out.mirrored = norm.mirrored();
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

MotionSequence MirrorNormalized(const MotionSequence& normalized) {
  MotionSequence m = normalized;
  m.id += "~mirror";
  const std::vector<int> partner = MirrorPartners(*normalized.skeleton);
  for (size_t p = 0; p < m.persons.size(); ++p) {
    const Frames& in = normalized.persons[p];
    Frames& out = m.persons[p];
    for (Eigen::Index t = 0; t < in.rows(); ++t) {
      for (size_t j = 0; j < partner.size(); ++j) {
        const int k = partner[j];
        out(t, 3 * j) = -in(t, 3 * k);
        out(t, 3 * j + 1) = in(t, 3 * k + 1);
        out(t, 3 * j + 2) = in(t, 3 * k + 2);
      }
    }
  }
  return m;
}

std::string CheckNormalized(const MotionSequence& normalized, const NormalizationSpec& spec) {
  if (normalized.num_frames() == 0) return "no frames";
  // Forward is -z in metres (Y up); raw SBU units have y pointing down, so there it is +z.
  // Relative to the leader's root: the origin may be moved (origin_at_follower_start).
  const float z = normalized.follower_frames()(0, 3 * spec.root_joint + 2) -
                  normalized.leader_frames()(0, 3 * spec.root_joint + 2);
  const float ahead = normalized.units == Units::kSbuRaw ? z : -z;
  if (ahead > 0) return "";
  return absl::StrFormat("follower behind the leader at frame 0 (z = %.2f)", z);
}

}  // namespace mixmatch
