// Leaders from animated 3D scenes (rigs in): glTF 2.0 (.gltf, .glb), FBX (.fbx) and COLLADA
// (.dae), read with assimp (Debian libassimp-dev, the common importer of these formats).
//
// The skeleton is the scene's bones: the nodes that skin a mesh (aiBone names), with the nodes
// between them and their common root; a scene without skinned meshes uses its animated nodes.
// Each joint's position is its node's global transform (parents' transforms times its own,
// position and rotation keys interpolated linearly and spherically) applied to the origin,
// times `scale`, sampled at the rate of the animation's densest channel from its first to its
// last key. The first animation of the scene is read. Names are the nodes' names; parents the
// node tree's, restricted to the joints.
//
// Units and axes: `scale` metres per file unit when positive; otherwise the file's: FBX's
// UnitScaleFactor (centimetres per unit) / 100, else metres (glTF's unit). Axes as assimp gives
// them: glTF is Y up; for FBX assimp applies the file's axis settings (Y up).
//
// Errors: NotFound for a missing file; InvalidArgument "file: message" for what assimp cannot
// import (its message), a scene without animation, or without joints.
//
// Thread safety: free functions without shared state (assimp's Importer is per call).
#ifndef MIXMATCH_MODEL_DATA_SCENE_READER_H_
#define MIXMATCH_MODEL_DATA_SCENE_READER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/motion.h"

namespace mixmatch {

struct SceneMotion {
  std::vector<std::string> joint_names;  // J
  std::vector<int> parents;              // J
  double fps = 0;
  Frames positions;  // (T, 3J), times scale
};

// True for .gltf, .glb, .fbx, .dae (case-insensitive).
bool IsScenePath(absl::string_view path);

absl::StatusOr<SceneMotion> ReadSceneMotion(const std::string& path, double scale = 0);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_SCENE_READER_H_
