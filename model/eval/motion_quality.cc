#include "model/eval/motion_quality.h"

#include <algorithm>
#include <cmath>

namespace mixmatch::eval {
namespace {

double Dist(const Frames& f, int t, int a, int s, int b) {
  double d = 0;
  for (int k = 0; k < 3; ++k) {
    const double v = static_cast<double>(f(t, 3 * a + k)) - f(s, 3 * b + k);
    d += v * v;
  }
  return std::sqrt(d);
}

}  // namespace

std::vector<double> FrameSteps(const Frames& motion) {
  std::vector<double> out;
  const int J = static_cast<int>(motion.cols() / 3);
  for (int t = 1; t < motion.rows(); ++t) {
    double sum = 0;
    for (int j = 0; j < J; ++j) sum += Dist(motion, t, j, t - 1, j);
    out.push_back(J > 0 ? sum / J : 0.0);
  }
  return out;
}

std::vector<double> MaxJointSteps(const Frames& motion) {
  std::vector<double> out;
  const int J = static_cast<int>(motion.cols() / 3);
  for (int t = 1; t < motion.rows(); ++t) {
    double m = 0;
    for (int j = 0; j < J; ++j) m = std::max(m, Dist(motion, t, j, t - 1, j));
    out.push_back(m);
  }
  return out;
}

std::vector<double> BoneChanges(const Frames& motion, absl::Span<const std::pair<int, int>> bones) {
  std::vector<double> out;
  for (int t = 1; t < motion.rows(); ++t) {
    double m = 0;
    for (const auto& [c, p] : bones) {
      m = std::max(m, std::fabs(Dist(motion, t, c, t, p) - Dist(motion, t - 1, c, t - 1, p)));
    }
    out.push_back(m);
  }
  return out;
}

double MaxBoneError(const Frames& motion, absl::Span<const std::pair<int, int>> bones,
                    absl::Span<const float> want) {
  double m = 0;
  for (int t = 0; t < motion.rows(); ++t) {
    for (const auto& [c, p] : bones) m = std::max(m, std::fabs(Dist(motion, t, c, t, p) - want[c]));
  }
  return m;
}

Spread Summarize(std::vector<double> v) {
  Spread s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto rank = [&v](double q) {
    const size_t i = static_cast<size_t>(std::ceil(q * v.size()));
    return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
  };
  s.median = rank(0.5);
  s.p90 = rank(0.9);
  s.p99 = rank(0.99);
  s.max = v.back();
  return s;
}

}  // namespace mixmatch::eval
