#include "model/data/scene_reader.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <filesystem>
#include <functional>
#include <map>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace mixmatch {
namespace {

// The node's local transform at time t (ticks) from its channel, or its static one.
aiMatrix4x4 LocalAt(const aiNode* node, const aiNodeAnim* ch, double t) {
  if (ch == nullptr) return node->mTransformation;
  aiVector3D pos(0, 0, 0), scl(1, 1, 1);
  aiQuaternion rot;
  aiMatrix4x4 m = node->mTransformation;
  aiVector3D s0, p0;
  aiQuaternion r0;
  m.Decompose(s0, r0, p0);
  pos = p0, rot = r0, scl = s0;
  auto lerp = [&](const aiVectorKey* k, unsigned n, aiVector3D* out) {
    if (n == 0) return;
    if (t <= k[0].mTime || n == 1) {
      *out = k[0].mValue;
      return;
    }
    for (unsigned i = 0; i + 1 < n; ++i) {
      if (t <= k[i + 1].mTime) {
        const double f = (t - k[i].mTime) / std::max(1e-12, k[i + 1].mTime - k[i].mTime);
        *out = k[i].mValue + static_cast<float>(f) * (k[i + 1].mValue - k[i].mValue);
        return;
      }
    }
    *out = k[n - 1].mValue;
  };
  lerp(ch->mPositionKeys, ch->mNumPositionKeys, &pos);
  lerp(ch->mScalingKeys, ch->mNumScalingKeys, &scl);
  const aiQuatKey* q = ch->mRotationKeys;
  const unsigned n = ch->mNumRotationKeys;
  if (n > 0) {
    if (t <= q[0].mTime || n == 1) {
      rot = q[0].mValue;
    } else {
      rot = q[n - 1].mValue;
      for (unsigned i = 0; i + 1 < n; ++i) {
        if (t <= q[i + 1].mTime) {
          const double f = (t - q[i].mTime) / std::max(1e-12, q[i + 1].mTime - q[i].mTime);
          aiQuaternion::Interpolate(rot, q[i].mValue, q[i + 1].mValue, static_cast<float>(f));
          break;
        }
      }
    }
  }
  return aiMatrix4x4(scl, rot.Normalize(), pos);
}

}  // namespace

bool IsScenePath(absl::string_view path) {
  const std::string p = absl::AsciiStrToLower(path);
  for (const char* e : {".gltf", ".glb", ".fbx", ".dae"}) {
    if (absl::EndsWith(p, e)) return true;
  }
  return false;
}

absl::StatusOr<SceneMotion> ReadSceneMotion(const std::string& path, double scale) {
  if (!std::filesystem::exists(path)) return absl::NotFoundError(path + ": no such file");
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path, 0);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", importer.GetErrorString()));
  }
  if (scene->mNumAnimations == 0) {
    return absl::InvalidArgumentError(path + ": the scene has no animation");
  }
  // The unit: the caller's, else the file's (FBX: UnitScaleFactor centimetres per unit; glTF
  // and others: metres).
  if (!(scale > 0)) {
    scale = 1;
    if (scene->mMetaData != nullptr) {
      float f = 0;
      double d = 0;
      if (scene->mMetaData->Get("UnitScaleFactor", f) && f > 0) {
        scale = f / 100.0;
      } else if (scene->mMetaData->Get("UnitScaleFactor", d) && d > 0) {
        scale = d / 100.0;
      }
    }
  }
  const aiAnimation* anim = scene->mAnimations[0];
  std::map<std::string, const aiNodeAnim*> channels;
  for (unsigned c = 0; c < anim->mNumChannels; ++c) {
    channels[anim->mChannels[c]->mNodeName.C_Str()] = anim->mChannels[c];
  }
  // Joint nodes: the bones of skinned meshes, else the animated nodes; then every node on the
  // way from each to their lowest common ancestor.
  std::set<std::string> bones;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    for (unsigned b = 0; b < scene->mMeshes[m]->mNumBones; ++b) {
      bones.insert(scene->mMeshes[m]->mBones[b]->mName.C_Str());
    }
  }
  if (bones.empty()) {
    for (const auto& [name, ch] : channels) bones.insert(name);
  }
  std::vector<const aiNode*> marked;
  std::set<const aiNode*> in;
  std::function<void(const aiNode*)> find = [&](const aiNode* n) {
    if (bones.count(n->mName.C_Str()) > 0) marked.push_back(n);
    for (unsigned c = 0; c < n->mNumChildren; ++c) find(n->mChildren[c]);
  };
  find(scene->mRootNode);
  if (marked.empty()) return absl::InvalidArgumentError(path + ": the scene has no joints");
  for (const aiNode* n : marked) in.insert(n);
  // Close the set upwards until it has one root: add parents of roots while there are several.
  auto roots = [&]() {
    std::vector<const aiNode*> r;
    for (const aiNode* n : in) {
      if (n->mParent == nullptr || in.count(n->mParent) == 0) r.push_back(n);
    }
    return r;
  };
  for (std::vector<const aiNode*> r = roots(); r.size() > 1; r = roots()) {
    for (const aiNode* n : r) {
      if (n->mParent != nullptr) in.insert(n->mParent);
    }
  }
  // Joints in depth-first order (parents first).
  SceneMotion out;
  std::vector<const aiNode*> order;
  std::map<const aiNode*, int> index;
  std::function<void(const aiNode*)> walk = [&](const aiNode* n) {
    if (in.count(n) > 0) {
      index[n] = static_cast<int>(order.size());
      order.push_back(n);
      out.joint_names.push_back(n->mName.C_Str());
      out.parents.push_back(n->mParent != nullptr && index.count(n->mParent) ? index[n->mParent]
                                                                             : -1);
    }
    for (unsigned c = 0; c < n->mNumChildren; ++c) walk(n->mChildren[c]);
  };
  walk(scene->mRootNode);
  // Sampling: the densest channel's keys span the motion.
  const double tps = anim->mTicksPerSecond > 0 ? anim->mTicksPerSecond : 25.0;
  double t0 = 1e300, t1 = -1e300;
  unsigned most = 0;
  for (const auto& [name, ch] : channels) {
    const unsigned n = std::max({ch->mNumPositionKeys, ch->mNumRotationKeys, ch->mNumScalingKeys});
    most = std::max(most, n);
    if (ch->mNumRotationKeys > 0) {
      t0 = std::min(t0, ch->mRotationKeys[0].mTime);
      t1 = std::max(t1, ch->mRotationKeys[ch->mNumRotationKeys - 1].mTime);
    }
    if (ch->mNumPositionKeys > 0) {
      t0 = std::min(t0, ch->mPositionKeys[0].mTime);
      t1 = std::max(t1, ch->mPositionKeys[ch->mNumPositionKeys - 1].mTime);
    }
  }
  if (most == 0 || !(t1 >= t0))
    return absl::InvalidArgumentError(path + ": the animation has no keys");
  const int T = static_cast<int>(most);
  const double step = T > 1 ? (t1 - t0) / (T - 1) : 0;
  out.fps = step > 0 ? tps / step : tps;
  const int J = static_cast<int>(order.size());
  out.positions.resize(T, 3 * J);
  // Global transforms: the scene root's static chain above the first joint, then the joints.
  for (int t = 0; t < T; ++t) {
    const double time = t0 + step * t;
    std::map<const aiNode*, aiMatrix4x4> global;
    std::function<aiMatrix4x4(const aiNode*)> world = [&](const aiNode* n) -> aiMatrix4x4 {
      if (n == nullptr) return aiMatrix4x4();
      if (auto it = global.find(n); it != global.end()) return it->second;
      const auto ch = channels.find(n->mName.C_Str());
      const aiMatrix4x4 g =
          world(n->mParent) * LocalAt(n, ch == channels.end() ? nullptr : ch->second, time);
      global[n] = g;
      return g;
    };
    for (int j = 0; j < J; ++j) {
      const aiMatrix4x4 g = world(order[j]);
      out.positions(t, 3 * j) = static_cast<float>(g.a4 * scale);
      out.positions(t, 3 * j + 1) = static_cast<float>(g.b4 * scale);
      out.positions(t, 3 * j + 2) = static_cast<float>(g.c4 * scale);
    }
  }
  return out;
}

}  // namespace mixmatch
