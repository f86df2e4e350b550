// Reader for BVH motion capture files, with forward kinematics.
//
// T = frames, J = joints, C = channels (the sum of every joint's CHANNELS count).
//
// Joints are the ROOT and the JOINTs in file (depth-first) order, so parents()[j] < j. With
// BvhOptions::include_end_sites each End Site is an extra joint named "<parent>_end", placed in
// file order too. One ROOT per file; a second ROOT is an error.
//
// Conventions (what the file's numbers mean):
//   * Rotations are in degrees. A joint's local rotation is R = R_c1 * R_c2 * R_c3 for its
//     rotation channels c1, c2, c3 in the order CHANNELS lists them (intrinsic rotations in
//     listed order, the usual BVH reading), with right-handed elemental rotations, e.g.
//     Zrotation 90 maps (1, 0, 0) to (0, 1, 0). Missing axes do not rotate.
//   * Position channels give the joint's local translation INSTEAD of its OFFSET, on the root and
//     on any other joint, axis by axis: an axis without a position channel keeps the OFFSET's
//     component. (Exporters that write 6 channels on every joint, such as MotionBuilder, put the
//     whole local translation there; adding the OFFSET would double every bone.)
//   * World transforms: p_j = p_parent + W_parent * t_j and W_j = W_parent * R_j, where t_j is the
//     local translation above; the root's parent is the identity at the origin.
//   * Positions are multiplied by BvhOptions::scale; OFFSETs and channel values are stored as
//     written in the file.
//   * Channels may come in any order and any subset (each at most once) of Xposition Yposition
//     Zposition Xrotation Yrotation Zrotation. A joint without CHANNELS has none.
//
// Format accepted: "HIERARCHY", one "ROOT name { ... }" block holding "OFFSET x y z", optional
// "CHANNELS n c1 .. cn", nested "JOINT name { ... }" and "End Site { OFFSET x y z }" blocks;
// then "MOTION", "Frames: N", "Frame Time: dt" and N non-blank lines of C numbers each (blank
// lines are skipped; more lines than N are dropped unless BvhOptions::strict_frame_count). Keywords
// are case-sensitive; OFFSET numbers, CHANNELS names and a joint's name must be on the keyword's
// line.
//
// Errors are InvalidArgument "file:line: message" (see ParseError) for: an unknown keyword, a
// missing or extra brace, a bad OFFSET, an unknown or repeated channel name, a wrong channel
// count, a frame line with more or fewer numbers than C, fewer frame lines than Frames: (or
// more, if strict_frame_count), a non-numeric, non-finite or out-of-float-range value, a missing
// MOTION section, an empty hierarchy, a second ROOT, a duplicate joint name, and absurd sizes (more
// than kBvhMaxJoints joints, a Frames: count the rest of the file cannot hold).
#ifndef MIXMATCH_MODEL_DATA_BVH_READER_H_
#define MIXMATCH_MODEL_DATA_BVH_READER_H_

#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/motion.h"
#include "model/data/skeleton.h"

namespace mixmatch {

// Larger hierarchies are rejected (real rigs have tens to a few hundred joints).
inline constexpr int kBvhMaxJoints = 10000;
// Larger position matrices (T * 3J floats, 1 GiB) are rejected.
inline constexpr int64_t kBvhMaxPositionValues = int64_t{1} << 28;

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

// "Xposition", ..., "Zrotation".
absl::string_view BvhChannelName(BvhChannel channel);

struct BvhJoint {
  std::string name;
  int parent = -1;                                   // -1 for the root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // OFFSET, as in the file (unscaled)
  std::vector<BvhChannel> channels;                  // in CHANNELS order; empty for an End Site
  int first_channel = 0;                             // column of channels[0] in channel_values
  bool end_site = false;
  int line = 0;  // line of the ROOT / JOINT / End Site keyword
};

struct BvhOptions {
  // Multiplies all positions (default 1: the file's units). The paper scaled its 2C data by 1/100
  // (centimetres to metres).
  double scale = 1.0;
  // Add every End Site as an extra joint named "<parent>_end" (default: leave them out).
  bool include_end_sites = false;
  // More well-formed frame lines than Frames: says is an error if true; by default the extra
  // lines are checked like frame lines, then dropped and counted in
  // BvhMotion::extra_frame_lines (assimp's Boxing_Toes.bvh, for one, says 3069 and has 3070).
  bool strict_frame_count = false;
  // Name of the returned skeleton (default "bvh").
  std::string skeleton_name = "bvh";
  // If set, the hierarchy must have exactly this skeleton's joint names and parents, in order,
  // and the returned motion shares it (and so its body parts). Default: a new skeleton, no parts.
  std::shared_ptr<const Skeleton> skeleton;
};

struct BvhMotion {
  std::shared_ptr<const Skeleton> skeleton;  // joint names and parents of `joints`
  std::vector<BvhJoint> joints;              // (J), parallel to the skeleton's joints
  double frame_time = 0.0;                   // seconds per frame (> 0)
  int num_frames = 0;                        // T
  int num_channels = 0;                      // C
  int extra_frame_lines = 0;                 // well-formed frame lines after the first T, dropped
  Frames channel_values;                     // (T, C) the frame lines as written
  Frames positions;                          // (T, 3J) world joint positions, times scale

  int num_joints() const { return static_cast<int>(joints.size()); }
  double fps() const { return 1.0 / frame_time; }
};

// Parses BVH text. `source` names the text in error messages (usually its file name).
absl::StatusOr<BvhMotion> ParseBvh(absl::string_view text, absl::string_view source,
                                   const BvhOptions& options);
// Reads and parses a BVH file. NotFound if it does not exist; otherwise as ParseBvh.
absl::StatusOr<BvhMotion> ReadBvhFile(const std::string& path, const BvhOptions& options);

// World positions (T, 3J) of `joints` for channel values (T, C), with the conventions above.
// Returns InvalidArgument if channel_values does not have C columns or scale is not finite.
absl::StatusOr<Frames> BvhForwardKinematics(const std::vector<BvhJoint>& joints,
                                            const Frames& channel_values, double scale);

// Replaces the skeleton's body parts (indices into motion->joints); InvalidArgument if a part is
// empty or names a joint that does not exist. motion->skeleton gets a new Skeleton.
// REQUIRES: motion != nullptr and motion->skeleton != nullptr.
absl::Status SetBvhBodyParts(std::vector<BodyPart> parts, BvhMotion* motion);

// The skeleton (names, parents, parts) in the text format of ParseSkeletonText, so a rig read
// from BVH can be used wherever a skeleton file is expected. InvalidArgument if a name would not
// survive that format (whitespace, '#', or a joint named "-").
absl::StatusOr<std::string> BvhSkeletonText(const BvhMotion& motion);
// Writes BvhSkeletonText atomically to `path`.
absl::Status WriteBvhSkeletonFile(const BvhMotion& motion, const std::string& path);

struct TwoPersonOptions {
  // Different frame counts: false (default) is an error; true keeps the first min(T1, T2) frames.
  bool trim_to_shorter = false;
};

// A two-person sequence from a leader's and a follower's BVH (2C-style data: one file each).
// persons[0] = leader (leader = 0), persons[1] = follower; fps = 1 / frame_time; units kMetres
// (choose BvhOptions::scale so the files' units become metres); frame_indices = 0..T-1; the
// skeleton is the leader's. InvalidArgument if the skeletons differ in joint names or parents,
// the frame times differ by more than 0.1% (files round them to a few digits), or the frame counts
// differ (unless trim_to_shorter).
absl::StatusOr<MotionSequence> MakeTwoPersonSequence(const BvhMotion& leader,
                                                     const BvhMotion& follower, std::string id,
                                                     const TwoPersonOptions& options = {});

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_BVH_READER_H_
