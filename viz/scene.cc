#include "viz/scene.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/data/skeleton.h"

namespace mixmatch::viz {

absl::Status ValidateScene(const Scene& scene) {
  const int64_t T = scene.leader.rows(), C = scene.leader.cols();
  if (T < 1 || C < 3 || C % 3 != 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "scene: the leader needs at least one frame of 3J numbers (has %d x %d)", T, C));
  }
  if (!std::isfinite(scene.fps) || scene.fps <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("scene: fps must be positive (is ", scene.fps, ")"));
  }
  const int J = static_cast<int>(C / 3);
  if (!scene.parents.empty()) {
    if (static_cast<int>(scene.parents.size()) != J) {
      return absl::InvalidArgumentError(
          absl::StrFormat("scene: %d parents for %d joints", scene.parents.size(), J));
    }
    for (int p : scene.parents) {
      if (p < -1 || p >= J) {
        return absl::InvalidArgumentError(absl::StrCat("scene: parent ", p, " out of range"));
      }
    }
  }
  if (!scene.leader.allFinite()) {
    return absl::InvalidArgumentError("scene: the leader has a non-finite coordinate");
  }
  for (const Figure& f : scene.followers) {
    if (f.frames.rows() != T || f.frames.cols() != C) {
      return absl::InvalidArgumentError(
          absl::StrFormat("scene: follower \"%s\" has %d x %d numbers, the leader %d x %d", f.name,
                          f.frames.rows(), f.frames.cols(), T, C));
    }
    if (!f.frames.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("scene: follower \"", f.name, "\" has a non-finite coordinate"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Scene> SceneFromClips(const std::vector<NamedClip>& clips, std::string title) {
  if (clips.empty()) return absl::InvalidArgumentError("scene: no motion given");
  const MotionClip& first = clips[0].clip;
  Scene scene;
  scene.title = std::move(title);
  scene.joint_names = first.joint_names;
  scene.parents = first.parents;
  scene.fps = first.fps > 0 ? first.fps : 15;
  scene.leader = first.leader;
  for (const NamedClip& c : clips) {
    if (c.clip.leader.rows() != first.leader.rows() ||
        c.clip.leader.cols() != first.leader.cols() || c.clip.joint_names != first.joint_names) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: its leader (%d frames, %d joints) is not the leader of %s (%d frames, %d joints)",
          c.name, c.clip.num_frames(), c.clip.num_joints(), clips[0].name, first.num_frames(),
          first.num_joints()));
    }
    if (c.clip.has_follower()) scene.followers.push_back({c.name, c.clip.follower, c.color});
  }
  if (auto s = ValidateScene(scene); !s.ok()) return s;
  return scene;
}

std::vector<std::pair<int, int>> SceneBones(const Scene& scene) {
  std::vector<std::pair<int, int>> bones;
  if (!scene.parents.empty()) {
    for (int j = 0; j < static_cast<int>(scene.parents.size()); ++j) {
      if (scene.parents[j] >= 0) bones.emplace_back(j, scene.parents[j]);
    }
    return bones;
  }
  const Skeleton& sbu = Skeleton::Sbu15();
  if (scene.joint_names == sbu.joint_names()) return sbu.bones();
  return bones;
}

}  // namespace mixmatch::viz
