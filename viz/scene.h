// What a picture shows: one leader and one or more followers of it, as joint positions.
//
// T = frames, J = joints, K = followers. Coordinates are the motion files' (motion.h): metres,
// Y up, right-handed. Each follower is drawn beside its own copy of the leader (one panel per
// follower in pictures, one viewport per follower in the viewer page), so that followers of
// the same leader under different labels, or the real follower beside generated ones, can be
// compared side by side.
//
// Thread safety: plain values.
#ifndef MIXMATCH_VIZ_SCENE_H_
#define MIXMATCH_VIZ_SCENE_H_

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/data/motion_io.h"

namespace mixmatch::viz {

using Rgb = std::array<uint8_t, 3>;

inline constexpr Rgb kLeaderColor = {59, 130, 246};       // blue
inline constexpr Rgb kFollowerColor = {249, 115, 22};     // orange: a generated follower
inline constexpr Rgb kRealFollowerColor = {22, 163, 74};  // green: a recorded follower

struct Figure {
  std::string name;  // the panel's caption, e.g. "generated: hugging" or "real"
  Frames frames;     // (T, 3J) metres
  Rgb color = kFollowerColor;
};

struct Scene {
  std::string title;                     // e.g. the label, "shaking_hands=1,hugging=1"
  std::vector<std::string> joint_names;  // J
  std::vector<int> parents;              // J parents (-1: root); empty: joints without bones
  double fps = 15;
  Frames leader;                  // (T, 3J) metres
  std::vector<Figure> followers;  // K >= 0 (0: the leader alone), each (T, 3J)

  int num_frames() const { return static_cast<int>(leader.rows()); }
  int num_joints() const { return static_cast<int>(leader.cols() / 3); }
};

// InvalidArgument unless T >= 1, J >= 1, every follower has the leader's shape, parents (when
// given) has J entries in [-1, J), fps is finite and positive, and every value is finite.
absl::Status ValidateScene(const Scene& scene);

// A scene from motion files of the same leader: the first clip's leader, and one panel per
// clip that has a follower (named by `names[i]`, the clip's colour by `colors[i]`; clips
// without a follower add none). A scene of a leader alone has one panel without a follower.
// InvalidArgument naming the file when the clips' leaders differ in shape or joints.
struct NamedClip {
  std::string name;  // caption; also used in errors (e.g. the file name)
  MotionClip clip;
  Rgb color = kFollowerColor;
};
absl::StatusOr<Scene> SceneFromClips(const std::vector<NamedClip>& clips, std::string title);

// Every bone (child, parent) of the scene: from parents, else the SBU 15-joint skeleton's when
// the joints are its joints, else none.
std::vector<std::pair<int, int>> SceneBones(const Scene& scene);

}  // namespace mixmatch::viz

#endif  // MIXMATCH_VIZ_SCENE_H_
