// Writing joint positions as a BVH animation (rigs out): a hierarchy with offsets, and per-frame
// joint rotations solved from the positions, so that animation tools (Blender, Unity, Unreal,
// three.js's BVHLoader) import the motion as an animated skeleton.
//
// T = frames, J = joints.
//
// Hierarchy: the skeleton's root is the BVH ROOT (6 channels: position, then Zrotation
// Xrotation Yrotation); every other joint has 3 rotation channels in that order, read as
// R = Rz Rx Ry (bvh_reader.h's convention). A joint with several children (the SBU TORSO, NECK)
// reaches each child through a connector joint "<joint>.<child>" at the joint's own position
// (OFFSET 0), so every bone has a rotation of its own; leaves end in an End Site 5 cm along
// their bone.
//
// Rest pose (the OFFSETs): each bone's length along a rest direction. For the SBU 15 joints a
// T-pose facing +Z: the spine, neck and head up (+Y), arms straight out to the person's sides
// (left = +X), hips down and out, legs down. For other skeletons, the directions of the first
// frame. Lengths: BvhWriteOptions::bone_lengths, else each bone's mean length over the frames.
//
// The solve, frame by frame from the root down: a joint's world rotation W is its parent's W_p
// turned by the shortest rotation that takes the rest direction of its one bone (W_p times the
// child's offset) onto the bone's direction in the frame. Twist about a bone is therefore not
// in the positions and is chosen as none relative to the parent (minimal rotation); joints
// with several children keep their parent's rotation and their connectors swing. A bone that
// points exactly against its rest direction turns 180 degrees about an axis perpendicular to
// both. The FK of the written file gives back every position exactly when the bones have
// constant length (the model's followers do), whatever the heading (a person facing away or
// sideways is not special here); otherwise each joint lands at the written length along the
// true direction.
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_MODEL_DATA_BVH_WRITER_H_
#define MIXMATCH_MODEL_DATA_BVH_WRITER_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

// The solve above as data, for writers of other formats (gltf_writer.h): the nodes (skeleton
// joints and connectors, parents before children) with their rest offsets, and per frame each
// node's local rotation and the root's position.
struct RigNode {
  std::string name;
  int joint = -1;   // the skeleton joint at this node's position
  int parent = -1;  // node index; -1 for the root
  std::vector<int> children;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // rest offset from the parent, metres
  int bone_child = -1;  // the skeleton joint whose bone this node turns; -1: none
};
struct SolvedRig {
  std::vector<RigNode> nodes;
  Eigen::Vector3d rest_root = Eigen::Vector3d::Zero();  // the root's position in frame 0
  std::vector<Eigen::Vector3d> root;                    // (T) the root joint's position
  std::vector<std::vector<Eigen::Quaterniond>> local;   // (T, nodes) rotation from the parent
};
// InvalidArgument as FormatBvh.
// `pose_names` (default: names) choose the rest pose: the SBU T-pose when they are SBU15's.
absl::StatusOr<SolvedRig> SolveRig(const std::vector<std::string>& names,
                                   const std::vector<int>& parents, const Frames& positions,
                                   const std::vector<float>& bone_lengths = {},
                                   const std::vector<std::string>& pose_names = {});

struct BvhWriteOptions {
  double fps = 15;                  // Frame Time = 1 / fps
  std::vector<float> bone_lengths;  // (J) joint j's bone to its parent (root: ignored); metres
  double units_per_metre = 1;       // file units per metre (default 1: metres; 100: cm)
  // The joints' SBU names when `names` are another rig's (the rest pose is chosen by these).
  std::vector<std::string> pose_names;
};

// The BVH text of `positions` (T, 3J metres) for joints `names` with `parents` (one root).
// InvalidArgument for mismatched sizes, no or several roots, a cycle, non-finite values, or
// fps or units outside (0, 1e6].
absl::StatusOr<std::string> FormatBvh(const std::vector<std::string>& names,
                                      const std::vector<int>& parents, const Frames& positions,
                                      const BvhWriteOptions& options = {});

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_BVH_WRITER_H_
