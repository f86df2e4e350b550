#include "model/data/synthetic.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "Eigen/Geometry"
#include "absl/strings/str_format.h"

namespace mixmatch {
namespace {

using Vec3 = Eigen::Vector3f;

// Rest pose of an SBU skeleton facing +z with its torso at the origin's floor position.
// Columns: x = person's left, y = up, z = forward.
std::vector<Vec3> RestPose() {
  return {
      {0.0f, 1.55f, 0.0f},    // HEAD
      {0.0f, 1.35f, 0.0f},    // NECK
      {0.0f, 1.05f, 0.0f},    // TORSO
      {0.18f, 1.33f, 0.0f},   // L_SHOULDER
      {0.20f, 1.05f, 0.0f},   // L_ELBOW
      {0.21f, 0.80f, 0.0f},   // L_HAND
      {-0.18f, 1.33f, 0.0f},  // R_SHOULDER
      {-0.20f, 1.05f, 0.0f},  // R_ELBOW
      {-0.21f, 0.80f, 0.0f},  // R_HAND
      {0.10f, 0.90f, 0.0f},   // L_HIP
      {0.11f, 0.50f, 0.0f},   // L_KNEE
      {0.11f, 0.08f, 0.0f},   // L_FOOT
      {-0.10f, 0.90f, 0.0f},  // R_HIP
      {-0.11f, 0.50f, 0.0f},  // R_KNEE
      {-0.11f, 0.08f, 0.0f},  // R_FOOT
  };
}

// Smooth 0 -> 1 ramp over [start, start + duration].
float Ramp(float t, float start, float duration) {
  const float u = std::clamp((t - start) / std::max(duration, 1e-3f), 0.0f, 1.0f);
  return u * u * (3 - 2 * u);
}

// Rotates the right arm (shoulder 6, elbow 7, hand 8) forward by `angle` about the shoulder.
void RaiseRightArm(std::vector<Vec3>* pose, float angle) {
  const Eigen::AngleAxisf rot(-angle, Vec3::UnitX());  // forward (+z) and up
  const Vec3 shoulder = (*pose)[6];
  for (int j : {7, 8}) (*pose)[j] = shoulder + rot * ((*pose)[j] - shoulder);
}

// Places a local pose (facing +z) in the world: yaw about y, then translate.
void PlacePerson(const std::vector<Vec3>& local, float yaw, const Vec3& at, float* out) {
  const Eigen::AngleAxisf rot(yaw, Vec3::UnitY());
  for (size_t j = 0; j < local.size(); ++j) {
    const Vec3 p = rot * local[j] + at;
    out[3 * j] = p.x();
    out[3 * j + 1] = p.y();
    out[3 * j + 2] = p.z();
  }
}

}  // namespace

const std::vector<std::string>& SyntheticClassNames() {
  static const std::vector<std::string> kNames = {"step_back", "reach_back"};
  return kNames;
}

std::vector<MotionSequence> GenerateSyntheticInteractions(const SyntheticOptions& options) {
  static const std::shared_ptr<const Skeleton> kSkeleton(&Skeleton::Sbu15(),
                                                         [](const Skeleton*) {});
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<float> uni(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(options.noise_m));
  const int num_classes = std::clamp(options.num_classes, 1, 2);
  const std::vector<Vec3> rest = RestPose();
  const int joints = static_cast<int>(rest.size());
  std::vector<MotionSequence> out;
  for (int cls = 1; cls <= num_classes; ++cls) {
    for (int n = 0; n < options.sequences_per_class; ++n) {
      MotionSequence seq;
      seq.skeleton = kSkeleton;
      seq.id = absl::StrFormat("syn/%02d/%03d", cls, n + 1);
      seq.class_id = cls;
      seq.subject_a = 1;
      seq.subject_b = 2;
      seq.take = n + 1;
      seq.fps = 15.0;
      seq.units = Units::kMetres;
      const int span = std::max(0, options.max_frames - options.min_frames);
      const int frames = options.min_frames + static_cast<int>(uni(rng) * (span + 1)) % (span + 1);
      const float reach = 1.2f + 0.3f * uni(rng);        // radians of arm raise
      const float reach_start = 1.0f + 2.0f * uni(rng);  // frames
      const float reach_dur = 0.35f * frames;
      const float delay = 2.0f + 2.0f * uni(rng);    // reaction delay, frames
      const float step = 0.25f + 0.15f * uni(rng);   // metres
      const float lunge = 0.10f + 0.10f * uni(rng);  // leader's step forward, metres
      const float yaw_jitter = 0.15f * (uni(rng) - 0.5f);
      // Leader at x = +0.6 facing -x (yaw -pi/2 turns +z into -x); follower at x = -0.6 facing +x.
      const float leader_yaw = -static_cast<float>(M_PI) / 2 + yaw_jitter;
      const float follower_yaw = static_cast<float>(M_PI) / 2 - yaw_jitter;
      seq.persons[0].resize(frames, 3 * joints);
      seq.persons[1].resize(frames, 3 * joints);
      for (int t = 0; t < frames; ++t) {
        seq.frame_indices.push_back(t);
        const float a = Ramp(static_cast<float>(t), reach_start, reach_dur);
        const float r = Ramp(static_cast<float>(t), reach_start + delay, reach_dur);
        std::vector<Vec3> lead = rest, follow = rest;
        RaiseRightArm(&lead, reach * a);
        Vec3 follower_at(-0.6f, 0.0f, 0.0f);
        if (cls == 1) {
          follower_at.x() -= step * r;  // away from the leader
        } else {
          RaiseRightArm(&follow, reach * r);
        }
        PlacePerson(lead, leader_yaw, Vec3(0.6f - lunge * a, 0.0f, 0.0f),
                    seq.persons[0].row(t).data());
        PlacePerson(follow, follower_yaw, follower_at, seq.persons[1].row(t).data());
      }
      for (Frames& p : seq.persons) {
        for (Eigen::Index i = 0; i < p.size(); ++i) p.data()[i] += noise(rng);
      }
      seq.leader = 0;
      out.push_back(std::move(seq));
    }
  }
  return out;
}

}  // namespace mixmatch
