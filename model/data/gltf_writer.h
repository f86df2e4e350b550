// Writing joint positions as a glTF 2.0 binary (.glb) animated character (rigs out): the
// skeleton of bvh_writer.h's solve (the same nodes, rest pose and rotations) as glTF nodes, a
// skin over them with inverse bind matrices, a stick-figure mesh (a thin box along every bone,
// bound to the bone's joint) so that the skin has something to deform, and one animation with
// a rotation channel per node and a translation channel for the root, keyed at every frame
// (LINEAR). Units metres, Y up, +Z forward in the rest pose (glTF's conventions).
//
// Layout per person k: its mesh node (mesh k, skin k), then its rig's nodes in SolvedRig order,
// the first its root joint (a child of the scene, not of the mesh node). One person
// (FormatGlb) has the mesh node "body" at 0 and the root joint at 1. One buffer, the GLB's BIN
// chunk.
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_MODEL_DATA_GLTF_WRITER_H_
#define MIXMATCH_MODEL_DATA_GLTF_WRITER_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

// One animated person of a scene.
struct GlbPerson {
  std::string name;                     // the mesh node's name, e.g. "leader", "follower"
  std::vector<std::string> joints;      // J joint names
  std::vector<int> parents;             // J parents (one root)
  Frames positions;                     // (T, 3J) metres
  std::vector<std::string> pose_names;  // as BvhWriteOptions::pose_names (default: joints)
};

// Several people in one .glb: per person a mesh node, its rig nodes, a skin and a mesh; one
// animation drives them all. Every person needs the same T. InvalidArgument as FormatBvh, or
// for no person or unequal lengths.
absl::StatusOr<std::string> FormatGlbScene(const std::vector<GlbPerson>& people, double fps);

// The .glb bytes of `positions` (T, 3J metres) for joints `names` with `parents`, at `fps`.
// `pose_names` as BvhWriteOptions::pose_names. InvalidArgument as FormatBvh.
absl::StatusOr<std::string> FormatGlb(const std::vector<std::string>& names,
                                      const std::vector<int>& parents, const Frames& positions,
                                      double fps, const std::vector<std::string>& pose_names = {});

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_GLTF_WRITER_H_
