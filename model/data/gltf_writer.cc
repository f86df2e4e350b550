#include "model/data/gltf_writer.h"

#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "model/data/bvh_writer.h"
#include "model/util/json.h"

namespace mixmatch {
namespace {

using Eigen::Vector3d;

// The BIN chunk and the accessors over it.
class Binary {
 public:
  // Appends `count` elements of `type` ("SCALAR", "VEC3", ...) of component `ctype`
  // (5126 float, 5123 unsigned short, 5125 unsigned int); returns the accessor index.
  template <typename T>
  int Add(const std::vector<T>& data, int ctype, const char* type, int count, Json min = Json(),
          Json max = Json(), int target = 0) {
    while (bytes_.size() % 4 != 0) bytes_.push_back(0);
    Json view = Json::Object();
    view.set("buffer", 0);
    view.set("byteOffset", static_cast<int64_t>(bytes_.size()));
    view.set("byteLength", static_cast<int64_t>(data.size() * sizeof(T)));
    if (target != 0) view.set("target", target);
    const size_t at = bytes_.size();
    bytes_.resize(at + data.size() * sizeof(T));
    std::memcpy(bytes_.data() + at, data.data(), data.size() * sizeof(T));
    views_.push_back(std::move(view));
    Json acc = Json::Object();
    acc.set("bufferView", static_cast<int64_t>(views_.size() - 1));
    acc.set("componentType", ctype);
    acc.set("count", count);
    acc.set("type", type);
    if (!min.is_null()) acc.set("min", std::move(min));
    if (!max.is_null()) acc.set("max", std::move(max));
    accessors_.push_back(std::move(acc));
    return static_cast<int>(accessors_.size() - 1);
  }
  Json Views() const { return List(views_); }
  Json Accessors() const { return List(accessors_); }
  const std::string& bytes() const { return bytes_; }

 private:
  static Json List(const std::vector<Json>& v) {
    Json a = Json::Array();
    for (const Json& j : v) a.push_back(j);
    return a;
  }
  std::string bytes_;
  std::vector<Json> views_, accessors_;
};

Json Vec(std::initializer_list<double> v) {
  Json a = Json::Array();
  for (double x : v) a.push_back(x);
  return a;
}

void PutU32(std::string* s, uint32_t v) {
  for (int i = 0; i < 4; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

}  // namespace

absl::StatusOr<std::string> FormatGlbScene(const std::vector<GlbPerson>& people, double fps) {
  if (!(fps > 0 && fps <= 1e6)) return absl::InvalidArgumentError("glb: fps must be in (0, 1e6]");
  if (people.empty()) return absl::InvalidArgumentError("glb: no person");
  const int T = static_cast<int>(people[0].positions.rows());
  for (const GlbPerson& p : people) {
    if (p.positions.rows() != T) {
      return absl::InvalidArgumentError("glb: the people have different numbers of frames");
    }
  }
  Binary bin;
  std::vector<float> times(T);
  for (int t = 0; t < T; ++t) times[t] = static_cast<float>(t / fps);
  const int a_time = bin.Add(times, 5126, "SCALAR", T, Vec({0}), Vec({T > 0 ? times.back() : 0.f}));
  Json samplers = Json::Array(), channels = Json::Array();
  auto channel = [&](int accessor, int node, const char* path) {
    Json s = Json::Object();
    s.set("input", a_time);
    s.set("output", accessor);
    s.set("interpolation", "LINEAR");
    samplers.push_back(std::move(s));
    Json c = Json::Object(), target = Json::Object();
    target.set("node", node);
    target.set("path", path);
    c.set("sampler", static_cast<int64_t>(samplers.items().size() - 1));
    c.set("target", std::move(target));
    channels.push_back(std::move(c));
  };
  Json jn = Json::Array(), skins = Json::Array(), meshes = Json::Array(),
       scene_nodes = Json::Array();
  for (size_t k = 0; k < people.size(); ++k) {
    const GlbPerson& person = people[k];
    auto rig = SolveRig(person.joints, person.parents, person.positions, {}, person.pose_names);
    if (!rig.ok()) return rig.status();
    const std::vector<RigNode>& nodes = rig->nodes;
    const int N = static_cast<int>(nodes.size());
    const int mesh_node = static_cast<int>(jn.items().size()), first = mesh_node + 1;
    // Rest (bind) world positions: every rest rotation is the identity.
    std::vector<Vector3d> rest(N);
    for (int i = 0; i < N; ++i) {
      rest[i] = nodes[i].parent < 0 ? rig->rest_root : rest[nodes[i].parent] + nodes[i].offset;
    }
    // The stick figure: a box 3 cm thick along every bone (parent node -> node), bound to the
    // parent node.
    std::vector<float> pos;
    std::vector<uint16_t> joints;
    std::vector<float> weights;
    std::vector<uint32_t> index;
    Vector3d lo = Vector3d::Constant(1e30), hi = Vector3d::Constant(-1e30);
    for (int i = 0; i < N; ++i) {
      const int p = nodes[i].parent;
      if (p < 0 || nodes[i].offset.norm() < 1e-6) continue;
      const Vector3d a = rest[p], b = rest[i], d = (b - a).normalized();
      Vector3d u = d.cross(Vector3d::UnitX());
      if (u.norm() < 0.1) u = d.cross(Vector3d::UnitY());
      u = 0.015 * u.normalized();
      const Vector3d v = 0.015 * d.cross(u).normalized();
      const uint32_t base = static_cast<uint32_t>(pos.size() / 3);
      const Vector3d ends[2] = {a, b};
      const Vector3d corners[4] = {u + v, u - v, -u - v, -u + v};
      for (const Vector3d& end : ends) {
        for (const Vector3d& c : corners) {
          const Vector3d q = end + c;
          for (int m = 0; m < 3; ++m) pos.push_back(static_cast<float>(q[m]));
          lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
          for (int m = 0; m < 4; ++m) joints.push_back(m == 0 ? static_cast<uint16_t>(p) : 0);
          for (int m = 0; m < 4; ++m) weights.push_back(m == 0 ? 1.f : 0.f);
        }
      }
      // 4 side faces (quads as two triangles each) and the two caps.
      const int quads[6][4] = {{0, 1, 5, 4}, {1, 2, 6, 5}, {2, 3, 7, 6},
                               {3, 0, 4, 7}, {3, 2, 1, 0}, {4, 5, 6, 7}};
      for (const auto& q : quads) {
        for (int m : {q[0], q[1], q[2], q[0], q[2], q[3]}) index.push_back(base + m);
      }
    }
    if (pos.empty()) {
      return absl::InvalidArgumentError("glb: the skeleton has no bone of length > 0");
    }
    const int nv = static_cast<int>(pos.size() / 3);
    const int a_pos = bin.Add(pos, 5126, "VEC3", nv, Vec({lo.x(), lo.y(), lo.z()}),
                              Vec({hi.x(), hi.y(), hi.z()}), 34962);
    const int a_joints = bin.Add(joints, 5123, "VEC4", nv, Json(), Json(), 34962);
    const int a_weights = bin.Add(weights, 5126, "VEC4", nv, Json(), Json(), 34962);
    const int a_index =
        bin.Add(index, 5125, "SCALAR", static_cast<int>(index.size()), Json(), Json(), 34963);
    // Inverse bind matrices (column-major): translations by -rest.
    std::vector<float> ibm;
    for (int i = 0; i < N; ++i) {
      const float m[16] = {1,
                           0,
                           0,
                           0,
                           0,
                           1,
                           0,
                           0,
                           0,
                           0,
                           1,
                           0,
                           static_cast<float>(-rest[i].x()),
                           static_cast<float>(-rest[i].y()),
                           static_cast<float>(-rest[i].z()),
                           1};
      ibm.insert(ibm.end(), m, m + 16);
    }
    const int a_ibm = bin.Add(ibm, 5126, "MAT4", N);
    std::vector<float> root_t;
    for (int t = 0; t < T; ++t) {
      for (int m = 0; m < 3; ++m) root_t.push_back(static_cast<float>(rig->root[t][m]));
    }
    channel(bin.Add(root_t, 5126, "VEC3", T), first, "translation");
    for (int i = 0; i < N; ++i) {
      std::vector<float> q;
      for (int t = 0; t < T; ++t) {
        Eigen::Quaterniond r = rig->local[t][i];
        // Keep consecutive keys in one hemisphere so that interpolation takes the short way.
        if (t > 0) {
          const float* prev = &q[4 * (t - 1)];
          if (prev[0] * r.x() + prev[1] * r.y() + prev[2] * r.z() + prev[3] * r.w() < 0) {
            r.coeffs() *= -1;
          }
        }
        for (double c : {r.x(), r.y(), r.z(), r.w()}) q.push_back(static_cast<float>(c));
      }
      channel(bin.Add(q, 5126, "VEC4", T), first + i, "rotation");
    }
    Json body = Json::Object();
    body.set("name", person.name);
    body.set("mesh", static_cast<int64_t>(k));
    body.set("skin", static_cast<int64_t>(k));
    jn.push_back(std::move(body));
    for (int i = 0; i < N; ++i) {
      Json n = Json::Object();
      n.set("name", nodes[i].name);
      const Vector3d tr = nodes[i].parent < 0 ? rig->rest_root : nodes[i].offset;
      n.set("translation", Vec({tr.x(), tr.y(), tr.z()}));
      if (!nodes[i].children.empty()) {
        Json kids = Json::Array();
        for (int c : nodes[i].children) kids.push_back(static_cast<int64_t>(first + c));
        n.set("children", std::move(kids));
      }
      jn.push_back(std::move(n));
    }
    scene_nodes.push_back(static_cast<int64_t>(mesh_node));
    scene_nodes.push_back(static_cast<int64_t>(first));
    Json skin = Json::Object(), skin_joints = Json::Array();
    for (int i = 0; i < N; ++i) skin_joints.push_back(static_cast<int64_t>(first + i));
    skin.set("joints", std::move(skin_joints));
    skin.set("inverseBindMatrices", a_ibm);
    skin.set("skeleton", first);
    skins.push_back(std::move(skin));
    Json attrs = Json::Object();
    attrs.set("POSITION", a_pos);
    attrs.set("JOINTS_0", a_joints);
    attrs.set("WEIGHTS_0", a_weights);
    Json prim = Json::Object();
    prim.set("attributes", std::move(attrs));
    prim.set("indices", a_index);
    Json prims = Json::Array();
    prims.push_back(std::move(prim));
    Json mesh = Json::Object();
    mesh.set("name", person.name + " stick figure");
    mesh.set("primitives", std::move(prims));
    meshes.push_back(std::move(mesh));
  }

  Json gltf = Json::Object();
  Json asset = Json::Object();
  asset.set("version", "2.0");
  asset.set("generator", "mixmatch (model/data/gltf_writer.h)");
  gltf.set("asset", std::move(asset));
  gltf.set("scene", 0);
  Json scene = Json::Object();
  scene.set("nodes", std::move(scene_nodes));
  Json scenes = Json::Array();
  scenes.push_back(std::move(scene));
  gltf.set("scenes", std::move(scenes));
  gltf.set("nodes", std::move(jn));
  gltf.set("skins", std::move(skins));
  gltf.set("meshes", std::move(meshes));
  Json anim = Json::Object();
  anim.set("name", "motion");
  anim.set("samplers", std::move(samplers));
  anim.set("channels", std::move(channels));
  Json anims = Json::Array();
  anims.push_back(std::move(anim));
  gltf.set("animations", std::move(anims));
  Json buffer = Json::Object();
  std::string binary = bin.bytes();
  while (binary.size() % 4 != 0) binary.push_back('\0');
  buffer.set("byteLength", static_cast<int64_t>(binary.size()));
  Json buffers = Json::Array();
  buffers.push_back(std::move(buffer));
  gltf.set("buffers", std::move(buffers));
  gltf.set("bufferViews", bin.Views());
  gltf.set("accessors", bin.Accessors());

  std::string json = gltf.Dump();
  while (json.size() % 4 != 0) json.push_back(' ');
  std::string out;
  PutU32(&out, 0x46546C67);  // "glTF"
  PutU32(&out, 2);
  PutU32(&out, static_cast<uint32_t>(12 + 8 + json.size() + 8 + binary.size()));
  PutU32(&out, static_cast<uint32_t>(json.size()));
  PutU32(&out, 0x4E4F534A);  // "JSON"
  out += json;
  PutU32(&out, static_cast<uint32_t>(binary.size()));
  PutU32(&out, 0x004E4942);  // "BIN"
  out += binary;
  return out;
}

absl::StatusOr<std::string> FormatGlb(const std::vector<std::string>& names,
                                      const std::vector<int>& parents, const Frames& positions,
                                      double fps, const std::vector<std::string>& pose_names) {
  return FormatGlbScene({{"body", names, parents, positions, pose_names}}, fps);
}

}  // namespace mixmatch
