#include "client/frames.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace mixmatch::client {

PoseFrames ToPoseFrames(const Frames& frames) {
  PoseFrames p(static_cast<int>(frames.rows()), static_cast<int>(frames.cols()));
  std::copy(frames.data(), frames.data() + frames.size(), p.values.begin());  // both row-major
  return p;
}

Frames ToFrames(const PoseFrames& frames) {
  Frames f(frames.frames(), frames.width);
  std::copy(frames.values.begin(), frames.values.begin() + f.size(), f.data());
  return f;
}

Frames ResampleFrames(const Frames& frames, double from_fps, double to_fps) {
  const Eigen::Index T = frames.rows();
  if (T <= 1 || std::abs(from_fps - to_fps) < 1e-9 * to_fps) return frames;
  const double span = static_cast<double>(T - 1) / from_fps;
  const Eigen::Index K = static_cast<Eigen::Index>(std::floor(span * to_fps + 1e-9)) + 1;
  Frames out(K, frames.cols());
  for (Eigen::Index k = 0; k < K; ++k) {
    const double x = static_cast<double>(k) / to_fps * from_fps;
    const Eigen::Index i = std::min<Eigen::Index>(static_cast<Eigen::Index>(x), T - 1);
    const Eigen::Index j = std::min<Eigen::Index>(i + 1, T - 1);
    const float a = static_cast<float>(x - static_cast<double>(i));
    out.row(k) = (1.f - a) * frames.row(i) + a * frames.row(j);
  }
  return out;
}

absl::StatusOr<Frames> MatchJoints(const Frames& frames,
                                   const std::vector<std::string>& file_joints,
                                   const std::vector<std::string>& model_joints,
                                   const std::string& file, const JointMap* map) {
  auto m = MapJoints(frames, file_joints, model_joints, map, file);
  if (!m.ok()) return m.status();
  return std::move(m->frames);
}

}  // namespace mixmatch::client
