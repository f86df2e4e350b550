// Joint maps: how the joints of a motion file's rig land on a model's skeleton (rigs in).
//
// A map names, for each joint of the target skeleton (the SBU 15 joints of the shipped models),
// the source joints of the rig whose mean position it is: one joint for a plain rename,
// several for a joint the rig lacks (the SBU TORSO from a spine chain). Source names compare
// case-insensitively and without a namespace prefix ("mixamorig:LeftArm" is "LeftArm").
//
// Built-in maps onto SBU15 (KnownJointMaps(); client/README.md lists every joint):
//   cmu        the CMU mocap BVH conversions (cgspeed; Debian's assimp-testmodels 01_01.bvh):
//              Hips .. Spine, Spine1, Neck, Neck1, Head, LeftArm, LeftForeArm, LeftHand,
//              LeftUpLeg, LeftLeg, LeftFoot; TORSO = mean(Spine, Spine1), NECK = Neck1. Its
//              unit is (1 / 0.45) inch = 0.0564444 m, used when no scale is given.
//   biovision  MotionBuilder / Biovision names (Hips, Ab, Chest, Neck, Head, LeftShoulder,
//              LeftElbow, LeftWrist, LeftHip, LeftKnee, LeftAnkle; Boxing_Toes.bvh);
//              TORSO = mean(Ab, Chest)
//   mixamo     Mixamo (Hips, Spine, Spine1, Spine2, Neck, Head, LeftArm, LeftForeArm,
//              LeftHand, LeftUpLeg, LeftLeg, LeftFoot); TORSO = Spine1
//   unity      Unity Humanoid bone names (Hips, Spine, Chest, Neck, Head, LeftUpperArm,
//              LeftLowerArm, LeftHand, LeftUpperLeg, LeftLowerLeg, LeftFoot);
//              TORSO = mean(Spine, Chest)
//   smpl       SMPL's 24 body joints (pelvis, left_hip, ..., right_hand), by name or, in a
//              file without names, in SMPL's standard order; TORSO = spine2, hands = wrists,
//              feet = ankles
//   smplx      SMPL-X: its first 22 body joints are SMPL's (names as smpl); unnamed files of
//              22, 55 or 127 joints in SMPL-X's standard order
// Right and left are the person's own, in every rig and in SBU.
//
// Map files (--joint-map FILE) cover any other rig:
//   # comments
//   name myrig                  # optional; default the file's name
//   units 0.01                  # optional: metres per file unit (used when no scale is given)
//   TORSO = Spine Spine1        # target = one or more source joints (their mean)
//   HEAD = Head
//
// Thread safety: free functions without shared state; KnownJointMaps() is immutable.
#ifndef MIXMATCH_MODEL_DATA_JOINT_MAP_H_
#define MIXMATCH_MODEL_DATA_JOINT_MAP_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/motion.h"

namespace mixmatch {

struct JointMap {
  std::string name;
  double metres_per_unit = 0;  // the rig's usual unit; 0: unknown (the file's or the flags')
  // (target joint, source joints averaged into it), in the map's order.
  std::vector<std::pair<std::string, std::vector<std::string>>> joints;
  // The rig's standard joint order, for files without joint names of one of `unnamed_counts`
  // joints (SMPL, SMPL-X); empty otherwise.
  std::vector<std::string> standard_order;
  std::vector<int> unnamed_counts;
};

const std::vector<JointMap>& KnownJointMaps();
// "cmu, biovision, mixamo, unity, smpl, smplx".
std::string KnownJointMapNames();

// Parses a map file. InvalidArgument "file:line: message" for a malformed line, an empty map
// or a target named twice.
absl::StatusOr<JointMap> ParseJointMap(absl::string_view text, absl::string_view file);
// A built-in map by name, or a map file's path. NotFound / InvalidArgument naming it.
absl::StatusOr<JointMap> LoadJointMap(const std::string& name_or_path);

// The index of `want` in `names` as maps compare them (case-insensitive, without a namespace
// prefix such as "mixamorig:"), or -1.
int FindRigJoint(const std::vector<std::string>& names, absl::string_view want);

// The first built-in map whose source joints are all in `names` (ignoring the target), or
// null: what a file's rig looks like before any model is known (e.g. for its unit).
const JointMap* DetectJointMap(const std::vector<std::string>& names);

struct MappedJoints {
  Frames frames;               // (T, 3J) in the target's joint order
  std::string rig;             // "same names", "same order", or the map's name
  double metres_per_unit = 0;  // the map's unit hint (0: none)
};

// Puts `frames` (T, 3J_file) of joints `names` (empty: unnamed) onto the target joints. With
// `map` null the rig is found: the target's own names, else the first built-in map whose
// source joints are all in the file, else an unnamed file of the target's joint count (taken
// in order) or of a standard count (SMPL, SMPL-X). InvalidArgument naming `file`, the target
// joints it cannot place and what they would need, and the known rigs.
absl::StatusOr<MappedJoints> MapJoints(const Frames& frames, const std::vector<std::string>& names,
                                       const std::vector<std::string>& target, const JointMap* map,
                                       const std::string& file);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_JOINT_MAP_H_
