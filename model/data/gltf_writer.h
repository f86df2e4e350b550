// Writing joint positions as a glTF 2.0 binary (.glb) animated character (rigs out): the
// skeleton of bvh_writer.h's solve (the same nodes, rest pose and rotations) as glTF nodes, a
// skin over them with inverse bind matrices, a stick-figure mesh (a thin box along every bone,
// bound to the bone's joint) so that the skin has something to deform, and one animation with
// a rotation channel per node and a translation channel for the root, keyed at every frame
// (LINEAR). Units metres, Y up, +Z forward in the rest pose (glTF's conventions).
//
// Layout: node 0 is the mesh node "body" (mesh 0, skin 0); nodes 1.. are the rig's nodes in
// SolvedRig order, the first the root joint (a child of the scene, not of "body"). One buffer,
// the GLB's BIN chunk.
//
// Thread safety: free functions without shared state.
#ifndef MIXMATCH_MODEL_DATA_GLTF_WRITER_H_
#define MIXMATCH_MODEL_DATA_GLTF_WRITER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

// The .glb bytes of `positions` (T, 3J metres) for joints `names` with `parents`, at `fps`.
// `pose_names` as BvhWriteOptions::pose_names. InvalidArgument as FormatBvh.
absl::StatusOr<std::string> FormatGlb(const std::vector<std::string>& names,
                                      const std::vector<int>& parents, const Frames& positions,
                                      double fps, const std::vector<float>& bone_lengths = {},
                                      const std::vector<std::string>& pose_names = {});

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_GLTF_WRITER_H_
