#include "model/data/bvh_writer.h"

#include <cmath>
#include <functional>
#include <map>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/data/skeleton.h"

namespace mixmatch {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

Vector3d Pos(const Frames& f, int t, int j) {
  return Vector3d(f(t, 3 * j), f(t, 3 * j + 1), f(t, 3 * j + 2));
}

// The SBU15 T-pose directions of each joint's bone (from its parent), facing +Z, left = +X.
std::map<std::string, Vector3d> SbuRest() {
  const Vector3d up(0, 1, 0), down(0, -1, 0), left(1, 0, 0), right(-1, 0, 0);
  return {{"NECK", up},
          {"HEAD", up},
          {"L_SHOULDER", left},
          {"L_ELBOW", left},
          {"L_HAND", left},
          {"R_SHOULDER", right},
          {"R_ELBOW", right},
          {"R_HAND", right},
          {"L_HIP", Vector3d(0.4, -1, 0).normalized()},
          {"R_HIP", Vector3d(-0.4, -1, 0).normalized()},
          {"L_KNEE", down},
          {"L_FOOT", down},
          {"R_KNEE", down},
          {"R_FOOT", down}};
}

}  // namespace

absl::StatusOr<SolvedRig> SolveRig(const std::vector<std::string>& names,
                                   const std::vector<int>& parents, const Frames& positions,
                                   const std::vector<float>& bone_lengths,
                                   const std::vector<std::string>& pose_names) {
  const int J = static_cast<int>(names.size());
  const int T = static_cast<int>(positions.rows());
  if (J == 0 || static_cast<int>(parents.size()) != J || positions.cols() != 3 * J || T == 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("bvh: %d names, %d parents and %d x %d positions do not fit", J,
                        parents.size(), T, positions.cols()));
  }
  if (!positions.allFinite()) return absl::InvalidArgumentError("bvh: a non-finite position");
  if (!bone_lengths.empty() && static_cast<int>(bone_lengths.size()) != J) {
    return absl::InvalidArgumentError("bvh: bone_lengths needs one length per joint");
  }
  // The skeleton's validation: one root, parents in range, no cycle.
  if (auto s = Skeleton::Create("bvh", names, parents, {}); !s.ok()) return s.status();
  int root = -1;
  std::vector<std::vector<int>> kids(J);
  for (int j = 0; j < J; ++j) {
    if (parents[j] < 0) {
      root = j;
    } else {
      kids[parents[j]].push_back(j);
    }
  }
  // Bone lengths and rest directions.
  std::vector<double> length(J, 0);
  for (int j = 0; j < J; ++j) {
    if (parents[j] < 0) continue;
    if (!bone_lengths.empty()) {
      length[j] = bone_lengths[j];
    } else {
      for (int t = 0; t < T; ++t)
        length[j] += (Pos(positions, t, j) - Pos(positions, t, parents[j])).norm();
      length[j] /= T;
    }
  }
  const std::vector<std::string>& pose = pose_names.empty() ? names : pose_names;
  const bool sbu = pose == Skeleton::Sbu15().joint_names();
  const std::map<std::string, Vector3d> sbu_rest = SbuRest();
  std::vector<Vector3d> rest(J, Vector3d(0, 1, 0));
  for (int j = 0; j < J; ++j) {
    if (parents[j] < 0) continue;
    if (sbu) {
      rest[j] = sbu_rest.at(pose[j]);
    } else {
      const Vector3d d = Pos(positions, 0, j) - Pos(positions, 0, parents[j]);
      if (d.norm() > 1e-9) rest[j] = d.normalized();
    }
  }
  // Nodes: joints, and connectors for joints with several children.
  SolvedRig rig;
  std::vector<RigNode>& nodes = rig.nodes;
  std::vector<int> node_of(J, -1);
  std::function<void(int, int)> add = [&](int j, int parent_node) {
    RigNode n;
    n.name = names[j];
    n.joint = j;
    n.parent = parent_node;
    if (parents[j] >= 0) n.offset = length[j] * rest[j];
    const int me = static_cast<int>(nodes.size());
    nodes.push_back(n);
    node_of[j] = me;
    if (parent_node >= 0) nodes[parent_node].children.push_back(me);
    if (kids[j].size() == 1) {
      nodes[me].bone_child = kids[j][0];
      add(kids[j][0], me);
    } else {
      for (int c : kids[j]) {
        RigNode k;
        k.name = absl::StrCat(names[j], ".", names[c]);
        k.joint = j;
        k.parent = me;
        k.bone_child = c;
        const int ki = static_cast<int>(nodes.size());
        nodes.push_back(k);
        nodes[me].children.push_back(ki);
        add(c, ki);
      }
    }
  };
  add(root, -1);

  // Rotations per frame (nodes are in depth-first order: parents before children).
  rig.rest_root = Pos(positions, 0, root);
  rig.root.resize(T);
  rig.local.assign(T, std::vector<Quaterniond>(nodes.size(), Quaterniond::Identity()));
  for (int t = 0; t < T; ++t) {
    rig.root[t] = Pos(positions, t, root);
    std::vector<Matrix3d> W(nodes.size());
    for (size_t i = 0; i < nodes.size(); ++i) {
      const RigNode& n = nodes[i];
      const Matrix3d Wp = n.parent >= 0 ? W[n.parent] : Matrix3d::Identity();
      W[i] = Wp;
      if (n.bone_child >= 0) {
        const Vector3d d = Pos(positions, t, n.bone_child) - Pos(positions, t, n.joint);
        if (d.norm() > 1e-9 && length[n.bone_child] > 0) {
          const Vector3d from = Wp * rest[n.bone_child];
          W[i] = Quaterniond::FromTwoVectors(from, d.normalized()).toRotationMatrix() * Wp;
        }
      }
      rig.local[t][i] = Quaterniond(Wp.transpose() * W[i]).normalized();
    }
  }
  return rig;
}

absl::StatusOr<std::string> FormatBvh(const std::vector<std::string>& names,
                                      const std::vector<int>& parents, const Frames& positions,
                                      const BvhWriteOptions& options) {
  if (!(options.fps > 0 && options.fps <= 1e6) ||
      !(options.units_per_metre > 0 && options.units_per_metre <= 1e6)) {
    return absl::InvalidArgumentError("bvh: fps and units must be in (0, 1e6]");
  }
  auto solved = SolveRig(names, parents, positions, options.bone_lengths, options.pose_names);
  if (!solved.ok()) return solved.status();
  const std::vector<RigNode>& nodes = solved->nodes;
  const int T = static_cast<int>(positions.rows());
  const double u = options.units_per_metre;
  auto rest_of = [&](int joint) {
    const RigNode* n = nullptr;
    for (const RigNode& x : nodes) {
      if (x.joint == joint && x.bone_child < 0 && x.children.empty()) n = &x;
    }
    return n != nullptr && n->offset.norm() > 1e-12 ? Vector3d(n->offset.normalized())
                                                    : Vector3d(0, 1, 0);
  };

  std::string out = "HIERARCHY\n";
  std::function<void(int, int)> write = [&](int i, int depth) {
    const RigNode& n = nodes[i];
    const std::string pad(2 * depth, ' ');
    absl::StrAppend(&out, pad, n.parent < 0 ? "ROOT " : "JOINT ", n.name, "\n", pad, "{\n");
    absl::StrAppendFormat(&out, "%s  OFFSET %.6f %.6f %.6f\n", pad, u * n.offset.x(),
                          u * n.offset.y(), u * n.offset.z());
    absl::StrAppend(&out, pad,
                    n.parent < 0 ? "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
                                   "Yrotation\n"
                                 : "  CHANNELS 3 Zrotation Xrotation Yrotation\n");
    for (int c : n.children) write(c, depth + 1);
    if (n.children.empty()) {
      const Vector3d e = 0.05 * rest_of(n.joint);
      absl::StrAppendFormat(&out, "%s  End Site\n%s  {\n%s    OFFSET %.6f %.6f %.6f\n%s  }\n", pad,
                            pad, pad, u * e.x(), u * e.y(), u * e.z(), pad);
    }
    absl::StrAppend(&out, pad, "}\n");
  };
  write(0, 0);
  absl::StrAppendFormat(&out, "MOTION\nFrames: %d\nFrame Time: %.10f\n", T, 1.0 / options.fps);
  for (int t = 0; t < T; ++t) {
    const Vector3d r = solved->root[t] * u;
    absl::StrAppendFormat(&out, "%.6f %.6f %.6f", r.x(), r.y(), r.z());
    for (size_t i = 0; i < nodes.size(); ++i) {
      // local R = Rz Rx Ry (the channel order)
      const Vector3d e =
          solved->local[t][i].toRotationMatrix().eulerAngles(2, 0, 1) * (180.0 / M_PI);
      absl::StrAppendFormat(&out, " %.6f %.6f %.6f", e.x(), e.y(), e.z());
    }
    out += "\n";
  }
  return out;
}

}  // namespace mixmatch
