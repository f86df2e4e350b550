// Motion files: reading and writing one- or two-person motion as SBU text, CSV or JSON, and
// reading BVH (through bvh_reader.h).
//
// T = frames, J = joints. Every MotionClip is in metres, Y up, right-handed (motion.h); files in
// SBU's raw units are converted on the way in and out.
//
// Formats (chosen by the file's extension, see MotionFormatForPath):
//   SBU text (.txt): one line per frame, comma-separated: the frame index, then x, y, z of the 15
//     SBU joints of one person (46 numbers) or of two persons (91 numbers: person A, then B), in
//     the data set's raw units (sbu_reader.h). Written with the leader as person A.
//   CSV (.csv): optional "# fps F" comment lines, then the header "frame,joint,x,y,z" (one person)
//     or "frame,person,joint,x,y,z" (person "leader" or "follower"), then one line per frame (and
//     person) and joint, in metres. Frames are numbered consecutively; every frame lists the same
//     joints (in any order; the first frame's order is the joint order).
//   JSON (.json): {"fps", "units" ("metres" or "sbu_raw"), "joints": [J names], "parents": [J],
//     "leader": [[3J numbers] per frame], "follower": [...] (optional)}; written one frame per
//     line. The export of `mixmatch-train data export --format json` reads as is.
//   BVH (.bvh, read only): the world joint positions after forward kinematics, times
//     MotionReadOptions::bvh_scale, as the leader.
//
// Errors are InvalidArgument and name the file: "file:line: message" for SBU text, CSV and BVH
// and for JSON syntax errors; "file: leader[3][5]: message" for JSON values. Missing files are
// NotFound.
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_MODEL_DATA_MOTION_IO_H_
#define MIXMATCH_MODEL_DATA_MOTION_IO_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/motion.h"
#include "model/util/json.h"

namespace mixmatch {

// The exporter's two-person formats (mixmatch-train data export), unchanged:
// CSV "frame,person,joint,x,y,z" and JSON {"id", "class_id", "fps", "units", "joints",
// "parents", "leader", "follower"}, in the sequence's own units.
std::string MotionToCsv(const MotionSequence& seq);
Json MotionToJson(const MotionSequence& seq);

enum class MotionFormat { kSbuText, kCsv, kJson, kBvh };

// ".txt" SBU text, ".csv", ".json", ".bvh" (case-insensitive). InvalidArgument naming the path
// otherwise.
absl::StatusOr<MotionFormat> MotionFormatForPath(absl::string_view path);
absl::string_view MotionFormatName(MotionFormat format);  // "sbu", "csv", "json", "bvh"

struct MotionClip {
  std::vector<std::string> joint_names;  // J names (SBU text: the SBU15 names)
  std::vector<int> parents;              // J parents, or empty when the file has none (CSV)
  double fps = 0;                        // frames per second; 0 when the file does not say
  Frames leader;                         // (T, 3J) metres
  Frames follower;                       // (T, 3J) metres, or 0 x 0 for a one-person file

  bool has_follower() const { return follower.rows() > 0; }
  int num_frames() const { return static_cast<int>(leader.rows()); }
  int num_joints() const { return static_cast<int>(leader.cols() / 3); }
};

struct MotionReadOptions {
  // BVH positions are multiplied by this (default 1: the file's units must be metres; 0.01 for
  // centimetres).
  double bvh_scale = 1.0;
  // Two-person SBU text: the leader is person A (0), person B (1), or chosen by the leader rule
  // of leader.h (-1, the default).
  int sbu_leader = -1;
};

// Parses `text` in `format`; `file` names it in errors. BVH goes through ParseBvh.
absl::StatusOr<MotionClip> ParseMotion(absl::string_view text, absl::string_view file,
                                       MotionFormat format, const MotionReadOptions& options = {});
// Reads `path` in the format of its extension.
absl::StatusOr<MotionClip> ReadMotionFile(const std::string& path,
                                          const MotionReadOptions& options = {});

// The clip as text. InvalidArgument for BVH (not written), for SBU text unless J = 15, and when
// follower and leader differ in shape or joint_names does not have J entries (CSV, JSON).
absl::StatusOr<std::string> FormatMotion(const MotionClip& clip, MotionFormat format);
// Writes `clip` atomically to `path` in the format of its extension.
absl::Status WriteMotionFile(const std::string& path, const MotionClip& clip);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_MOTION_IO_H_
