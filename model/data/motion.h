// Two-person motion sequences.
//
// P = persons (always 2), T = frames, J = joints. A person's motion is a row-major (T, 3J)
// matrix: row t holds joint j's x, y, z in columns 3j, 3j+1, 3j+2, so one frame is contiguous
// (the streaming path copies frames, not columns).
//
// Coordinates (Units::kMetres): metres, Y up, right-handed. For SBU this is the Kinect camera
// frame: +X to the camera's left, +Y up, +Z away from the camera (see sbu_reader.h for the
// mapping from the data set's raw units).
#ifndef MIXMATCH_MODEL_DATA_MOTION_H_
#define MIXMATCH_MODEL_DATA_MOTION_H_

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "model/data/skeleton.h"

namespace mixmatch {

using Frames = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;  // (T, 3J)

enum class Units {
  kMetres,  // metres, Y up, right-handed
  kSbuRaw,  // the SBU files' own normalised units (x, y in ~[0, 1] with y down; z in [0, 7.8125])
};

struct MotionSequence {
  std::shared_ptr<const Skeleton> skeleton;
  std::string id;      // e.g. "s01s02/03/001"
  int class_id = -1;   // data set class id (SBU: 1..8, the folder number)
  int subject_a = -1;  // subject of raw person A (SBU: the one on the left)
  int subject_b = -1;  // subject of raw person B
  int take = -1;
  double fps = 15.0;
  Units units = Units::kMetres;
  std::array<Frames, 2> persons;   // raw order: persons[0] = A, persons[1] = B; each (T, 3J)
  int leader = 0;                  // index into persons of the leader (the actor)
  bool role_swapped = false;       // true for an added copy with leader and follower exchanged
  std::vector<int> frame_indices;  // the source's frame number of each frame (T)

  int num_frames() const { return static_cast<int>(persons[0].rows()); }
  int num_joints() const { return static_cast<int>(persons[0].cols() / 3); }
  const Frames& leader_frames() const { return persons[leader]; }
  const Frames& follower_frames() const { return persons[1 - leader]; }
};

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_MOTION_H_
