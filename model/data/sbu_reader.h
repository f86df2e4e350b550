// Reader for the SBU Kinect Interaction data set (clean skeletons).
//
// Layout: ROOT/sXXsYY/CC/NNN/skeleton_pos.txt. Each line: the video frame index, then 15 joints
// of person A and 15 of person B, x, y, z each: 91 comma-separated numbers. 15 fps.
//
// Units. The files hold the data set's normalised units; the data set documents millimetres as
//   X = 1280 - 2560 x,  Y = 960 - 1920 y,  Z = z * 10000 / 7.8125.
// Units::kMetres divides by 1000, which gives the Kinect camera frame: +X to the camera's left,
// +Y up, +Z away from the camera; right-handed. The map is affine per axis, so it is inverted
// exactly (up to float rounding) by SbuMetresToRaw. The paper's AFD is computed in raw units,
// after the reference normalisation is applied in raw units (see normalize.h).
#ifndef MIXMATCH_MODEL_DATA_SBU_READER_H_
#define MIXMATCH_MODEL_DATA_SBU_READER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/leader.h"
#include "model/data/motion.h"

namespace mixmatch {

inline constexpr int kSbuNumJoints = 15;
inline constexpr int kSbuNumColumns = 1 + 2 * kSbuNumJoints * 3;  // 91
inline constexpr double kSbuFps = 15.0;

// The eight SBU classes (folder number = index + 1).
const std::vector<std::string>& SbuClassNames();
// The six classes the paper uses (folder numbers 3..8: kick, push, shake hands, hug, exchange,
// punch).
const std::vector<int>& SbuPaperClasses();
// Classes whose roles are interchangeable (shake hands 5, hug 6): eligible for role swapping.
const std::vector<int>& SbuSymmetricClasses();

struct SbuOptions {
  Units units = Units::kMetres;  // coordinates of the returned sequences
  // Class folder numbers to keep; empty keeps all eight.
  std::vector<int> classes;
  // Optional file of leader overrides ("sXXsYY/CC/NNN A|B" per line, # comments).
  std::string leader_overrides;
  // Add a role-swapped copy of every sequence of a symmetric class (off by default).
  bool add_role_swapped = false;
};

struct SbuDataset {
  std::vector<MotionSequence> sequences;  // sorted by id; role-swapped copies follow originals
  LeaderReport leader_report;             // leader choices of the original sequences
  // Folder entries that could not be read while listing the data set ("path: reason", e.g. an
  // unreadable folder or a symbolic-link loop); they are skipped, not fatal.
  std::vector<std::string> skipped;
};

// Parses one skeleton_pos.txt. `id` is "sXXsYY/CC/NNN" (validated: subjects 1..7, class 1..8).
// Errors name the file and the line: wrong column count, empty or non-numeric field, non-finite
// value, non-consecutive frame index, empty file. The leader is chosen with ChooseLeader.
absl::StatusOr<MotionSequence> ParseSbuSequence(absl::string_view text, absl::string_view file,
                                                absl::string_view id, Units units);

// Reads the whole data set under `root`. NotFound when root or a take's file is missing;
// InvalidArgument for unknown folders or malformed files (file:line in the message).
absl::StatusOr<SbuDataset> ReadSbuDataset(const std::string& root, const SbuOptions& options);

// Per-coordinate affine maps between raw SBU units and metres (in place, any (T, 3J) block).
void SbuRawToMetres(Frames* frames);
void SbuMetresToRaw(Frames* frames);
// Converts a whole sequence (both persons) to `units`; no-op if already there.
void ConvertSbuUnits(MotionSequence* seq, Units units);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_SBU_READER_H_
