#include "model/eval/physical.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

namespace mixmatch::eval {
namespace {

double JointDistance(const Frames& f, int t, int i, int j) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double d = static_cast<double>(f(t, 3 * i + a)) - f(t, 3 * j + a);
    d2 += d * d;
  }
  return std::sqrt(d2);
}

double Clamp01(double x) { return std::min(1.0, std::max(0.0, x)); }
double Dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

}  // namespace

BoneLengthError ComputeBoneLengthError(const Frames& pred, const Frames& truth,
                                       absl::Span<const std::pair<int, int>> bones) {
  BoneLengthError e;
  const int T = static_cast<int>(pred.rows());
  if (T == 0 || truth.rows() == 0) return e;
  double abs_sum = 0, rel_sum = 0, std_sum = 0;
  int64_t n = 0;
  int used_bones = 0;
  for (const auto& [c, p] : bones) {
    double ref = 0;
    for (int t = 0; t < truth.rows(); ++t) ref += JointDistance(truth, t, c, p);
    ref /= truth.rows();
    if (ref < 1e-6) continue;
    double s = 0, s2 = 0;
    for (int t = 0; t < T; ++t) {
      const double l = JointDistance(pred, t, c, p);
      abs_sum += std::abs(l - ref);
      rel_sum += std::abs(l - ref) / ref;
      s += l;
      s2 += l * l;
      ++n;
    }
    const double mean = s / T;
    std_sum += std::sqrt(std::max(0.0, s2 / T - mean * mean));
    ++used_bones;
  }
  if (n > 0) {
    e.mean_abs = abs_sum / n;
    e.mean_relative = rel_sum / n;
    e.mean_std = std_sum / used_bones;
  }
  return e;
}

FootSliding ComputeFootSliding(const Frames& motion, absl::Span<const int> foot_joints,
                               const FootSlidingOptions& options) {
  FootSliding r;
  const int T = static_cast<int>(motion.rows());
  if (T < 2 || foot_joints.empty()) return r;
  double min_y = motion(0, 3 * foot_joints[0] + 1);
  for (int f : foot_joints) {
    for (int t = 0; t < T; ++t) min_y = std::min<double>(min_y, motion(t, 3 * f + 1));
  }
  const double limit = min_y + options.contact_height;
  double speed_sum = 0;
  for (int f : foot_joints) {
    for (int t = 1; t < T; ++t) {
      ++r.steps;
      if (motion(t - 1, 3 * f + 1) >= limit || motion(t, 3 * f + 1) >= limit) continue;
      const double dx = static_cast<double>(motion(t, 3 * f)) - motion(t - 1, 3 * f);
      const double dz = static_cast<double>(motion(t, 3 * f + 2)) - motion(t - 1, 3 * f + 2);
      speed_sum += std::sqrt(dx * dx + dz * dz) * options.fps;
      ++r.contact_steps;
    }
  }
  r.mean_speed = r.contact_steps > 0 ? speed_sum / r.contact_steps : 0.0;
  return r;
}

absl::StatusOr<std::vector<int>> FootJoints(const Skeleton& skeleton) {
  for (const auto& [l, r] :
       {std::pair<const char*, const char*>{"L_FOOT", "R_FOOT"}, {"LeftFoot", "RightFoot"}}) {
    const int li = skeleton.JointIndex(l), ri = skeleton.JointIndex(r);
    if (li >= 0 && ri >= 0) return std::vector<int>{li, ri};
  }
  return absl::InvalidArgumentError("skeleton " + skeleton.name() + " has no foot joints");
}

std::vector<Capsule> DefaultCapsules(const Skeleton& skeleton, double default_radius) {
  static const std::map<std::string, double> kSbu = {
      {"HEAD", 0.09},    {"NECK", 0.10},    {"L_SHOULDER", 0.05}, {"R_SHOULDER", 0.05},
      {"L_ELBOW", 0.04}, {"R_ELBOW", 0.04}, {"L_HAND", 0.035},    {"R_HAND", 0.035},
      {"L_HIP", 0.08},   {"R_HIP", 0.08},   {"L_KNEE", 0.06},     {"R_KNEE", 0.06},
      {"L_FOOT", 0.045}, {"R_FOOT", 0.045}};
  std::vector<Capsule> caps;
  for (const auto& [c, p] : skeleton.bones()) {
    auto it = kSbu.find(skeleton.joint_names()[c]);
    caps.push_back({c, p, it == kSbu.end() ? default_radius : it->second});
  }
  return caps;
}

double SegmentDistance(const double* p0, const double* p1, const double* q0, const double* q1) {
  // Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9).
  constexpr double kEps = 1e-12;
  double d1[3], d2[3], r[3];
  for (int i = 0; i < 3; ++i) {
    d1[i] = p1[i] - p0[i];
    d2[i] = q1[i] - q0[i];
    r[i] = p0[i] - q0[i];
  }
  const double a = Dot(d1, d1), e = Dot(d2, d2), f = Dot(d2, r);
  double s = 0, t = 0;
  if (a <= kEps && e <= kEps) {
    s = t = 0;
  } else if (a <= kEps) {
    t = Clamp01(f / e);
  } else {
    const double c = Dot(d1, r);
    if (e <= kEps) {
      s = Clamp01(-c / a);
    } else {
      const double b = Dot(d1, d2);
      const double denom = a * e - b * b;  // >= 0; ~0 for parallel segments
      s = denom > kEps * a * e ? Clamp01((b * f - c * e) / denom) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = Clamp01(-c / a);
      } else if (t > 1) {
        t = 1;
        s = Clamp01((b - c) / a);
      }
    }
  }
  double d2sum = 0;
  for (int i = 0; i < 3; ++i) {
    const double d = (p0[i] + d1[i] * s) - (q0[i] + d2[i] * t);
    d2sum += d * d;
  }
  return std::sqrt(d2sum);
}

Interpenetration ComputeInterpenetration(const Frames& a, const Frames& b,
                                         const std::vector<Capsule>& capsules) {
  Interpenetration r;
  r.frames = static_cast<int>(std::min(a.rows(), b.rows()));
  double depth_sum = 0;
  auto point = [](const Frames& f, int t, int j, double* out) {
    for (int i = 0; i < 3; ++i) out[i] = f(t, 3 * j + i);
  };
  for (int t = 0; t < r.frames; ++t) {
    double depth = 0;
    for (const Capsule& ca : capsules) {
      double p0[3], p1[3];
      point(a, t, ca.child, p0);
      point(a, t, ca.parent, p1);
      for (const Capsule& cb : capsules) {
        double q0[3], q1[3];
        point(b, t, cb.child, q0);
        point(b, t, cb.parent, q1);
        depth = std::max(depth, ca.radius + cb.radius - SegmentDistance(p0, p1, q0, q1));
      }
    }
    if (depth > 0) {
      ++r.penetrating_frames;
      depth_sum += depth;
      r.max_depth = std::max(r.max_depth, depth);
    }
  }
  if (r.frames > 0) r.frame_share = static_cast<double>(r.penetrating_frames) / r.frames;
  if (r.penetrating_frames > 0) r.mean_depth = depth_sum / r.penetrating_frames;
  return r;
}

PhysicalSummary SummarizePhysical(const std::vector<Frames>& follower,
                                  const std::vector<Frames>& truth,
                                  const std::vector<Frames>& leader, const Skeleton& skeleton) {
  PhysicalSummary p;
  auto feet = FootJoints(skeleton);
  const std::vector<Capsule> caps = DefaultCapsules(skeleton);
  double speed = 0, depth = 0;
  int64_t contact = 0, steps = 0, frames = 0, pen = 0;
  const double n = static_cast<double>(follower.size());
  for (size_t i = 0; i < follower.size(); ++i) {
    const BoneLengthError b = ComputeBoneLengthError(follower[i], truth[i], skeleton.bones());
    p.bone_abs += b.mean_abs / n;
    p.bone_rel += b.mean_relative / n;
    p.bone_std += b.mean_std / n;
    if (feet.ok()) {
      const FootSliding s = ComputeFootSliding(follower[i], *feet);
      speed += s.mean_speed * s.contact_steps;
      contact += s.contact_steps;
      steps += s.steps;
    }
    const Interpenetration x = ComputeInterpenetration(leader[i], follower[i], caps);
    frames += x.frames;
    pen += x.penetrating_frames;
    depth += x.mean_depth * x.penetrating_frames;
    p.pen_max = std::max(p.pen_max, x.max_depth);
  }
  p.slide_speed = contact > 0 ? speed / static_cast<double>(contact) : 0;
  p.contact_share = steps > 0 ? static_cast<double>(contact) / static_cast<double>(steps) : 0;
  p.pen_share = frames > 0 ? static_cast<double>(pen) / static_cast<double>(frames) : 0;
  p.pen_depth = pen > 0 ? depth / static_cast<double>(pen) : 0;
  return p;
}

}  // namespace mixmatch::eval
