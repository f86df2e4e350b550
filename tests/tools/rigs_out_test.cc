// Rigs out, checked in the tools people import into: BVH and glTF binary files written by
// model/data/bvh_writer.h and gltf_writer.h, imported by Blender (Debian's blender, headless,
// through tests/blender/check_import.py), give back every joint's world position within 1 cm in
// every frame: a follower of the shipped model turned through a whole turn (so it faces away and
// sideways), a synthetic person spinning on the spot, and the CMU mocap file 01_01.bvh of
// Debian's assimp-testmodels written back with all of its joints. Skipped without blender.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "model/data/bvh_reader.h"
#include "model/data/bvh_writer.h"
#include "model/data/gltf_writer.h"
#include "model/data/skeleton.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tests/data/test_poses.h"
#include "tools/train/generate_command.h"

namespace mixmatch {
namespace {

using testing::SbuDir;
using testing::TempDir;

std::string Blender() {
  const char* env = std::getenv("MIXMATCH_BLENDER");
  const std::string b = env != nullptr && *env ? env : "/usr/bin/blender";
  return std::filesystem::exists(b) ? b : "";
}

// Turns frame t about the vertical axis through the first joint's mean position by
// 2 pi t / (T - 1): every heading once.
Frames Spin(const Frames& f) {
  Frames out = f;
  const int T = static_cast<int>(f.rows()), J = static_cast<int>(f.cols() / 3);
  for (int t = 0; t < T; ++t) {
    const Eigen::Vector3f c(f(t, 0), 0, f(t, 2));
    const Eigen::Matrix3f R =
        Eigen::AngleAxisf(static_cast<float>(2 * M_PI * t / std::max(1, T - 1)),
                          Eigen::Vector3f::UnitY())
            .toRotationMatrix();
    for (int j = 0; j < J; ++j) {
      const Eigen::Vector3f p(f(t, 3 * j), f(t, 3 * j + 1), f(t, 3 * j + 2));
      out.row(t).segment(3 * j, 3) = (R * (p - c) + c).transpose();
    }
  }
  return out;
}

// Writes positions as BVH or .glb (`ext`), imports the file in Blender, returns the largest
// joint error (metres).
double BlenderError(const std::string& dir, const std::string& name, const std::string& ext,
                    const std::vector<std::string>& joints, const std::vector<int>& parents,
                    const Frames& positions, double fps) {
  absl::StatusOr<std::string> text;
  if (ext == "bvh") {
    BvhWriteOptions o;
    o.fps = fps;
    text = FormatBvh(joints, parents, positions, o);
  } else {
    text = FormatGlb(joints, parents, positions, fps);
  }
  EXPECT_TRUE(text.ok()) << text.status();
  if (!text.ok()) return 1e9;
  const std::string base = dir + "/" + name + "." + ext;
  const std::string bvh = base, exp = base + ".expected.json", res = base + ".result.json";
  EXPECT_TRUE(WriteFileAtomic(bvh, *text).ok());
  Json e = Json::Object(), names = Json::Array(), frames = Json::Array();
  for (const std::string& j : joints) names.push_back(j);
  for (int t = 0; t < positions.rows(); ++t) {
    Json row = Json::Array();
    for (int i = 0; i < positions.cols(); ++i) row.push_back(static_cast<double>(positions(t, i)));
    frames.push_back(std::move(row));
  }
  e.set("joints", std::move(names));
  e.set("fps", fps);
  e.set("frames", std::move(frames));
  EXPECT_TRUE(WriteFileAtomic(exp, e.Dump()).ok());
  const std::string cmd = absl::StrCat("timeout 120 ", Blender(), " -b --factory-startup --python ",
                                       MIXMATCH_SOURCE_DIR, "/tests/blender/check_import.py -- ",
                                       bvh, " ", exp, " ", res, " > ", base, ".blender.log 2>&1");
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto r = ReadFileToString(res);
  EXPECT_TRUE(r.ok()) << "no result from Blender: " << cmd;
  if (!r.ok()) return 1e9;
  auto j = Json::Parse(*r);
  EXPECT_TRUE(j.ok()) << *r;
  EXPECT_EQ(j->find("armatures")->as_number(), 1) << *r;
  EXPECT_EQ(j->find("frames")->as_number(), positions.rows()) << *r;
  std::cout << name << "." << ext << ": Blender " << *r << "\n";
  return j->find("max_error_m")->as_number();
}

TEST(RigsOut, BlenderImportsWrittenBvhAndGlbWithinACentimetre) {
  if (Blender().empty()) GTEST_SKIP() << "no blender (scripts/install-deps.sh installs it)";
  const std::string dir = TempDir("rigs_out");
  const Skeleton& sbu = Skeleton::Sbu15();
  // A spinning synthetic person: every heading, constant bones.
  for (const char* ext : {"bvh", "glb"}) {
    EXPECT_LT(BlenderError(dir, "spinning", ext, sbu.joint_names(), sbu.parents(),
                           testing::StandingSbu15(60, 1), 30),
              0.01);
  }
  // The shipped model's follower of a validation leader, turned through every heading.
  if (testing::HaveSbu()) {
    std::ostringstream o, e;
    const std::string model =
        std::string(MIXMATCH_SOURCE_DIR) + "/models/sbu-online/2/model.safetensors";
    ASSERT_EQ(tools::RunGenerateCommand({"--checkpoint", model, "--sbu", SbuDir(), "--id",
                                         "s01s02/05/001", "--out", dir + "/gen.json"},
                                        o, e),
              0)
        << e.str();
    auto text = ReadFileToString(dir + "/gen.json");
    ASSERT_TRUE(text.ok());
    auto j = Json::Parse(*text);
    ASSERT_TRUE(j.ok());
    const auto& rows = j->find("follower")->items();
    Frames f(static_cast<int>(rows.size()), 45);
    for (size_t t = 0; t < rows.size(); ++t) {
      for (int i = 0; i < 45; ++i) f(t, i) = static_cast<float>(rows[t].items()[i].as_number());
    }
    for (const char* ext : {"bvh", "glb"}) {
      EXPECT_LT(BlenderError(dir, "follower", ext, sbu.joint_names(), sbu.parents(), Spin(f), 15),
                0.01);
    }
  }
  // A real mocap rig: CMU 01_01.bvh (31 joints) through our writer.
  const std::string cmu = "/usr/share/assimp/models/BVH/01_01.bvh";
  if (std::filesystem::exists(cmu)) {
    BvhOptions ro;
    ro.scale = 0.0254 / 0.45;
    auto in = ReadBvhFile(cmu, ro);
    ASSERT_TRUE(in.ok()) << in.status();
    const Frames first = in->positions.topRows(240);  // 2 s at 120 fps
    for (const char* ext : {"bvh", "glb"}) {
      EXPECT_LT(BlenderError(dir, "cmu", ext, in->skeleton->joint_names(), in->skeleton->parents(),
                             first, in->fps()),
                0.01);
    }
  }
}

}  // namespace
}  // namespace mixmatch
