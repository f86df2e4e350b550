// model/data/scene_reader.h (assimp): leaders from glTF binary and FBX scenes. A spinning person
// written as .glb by gltf_writer.h reads back joint for joint; the same motion as FBX, exported
// by Blender from its BVH import (tests/blender/bvh_to_fbx.py), too, in metres from the file's
// unit; scenes without animation and broken files are refused with the file's name.
#include "model/data/scene_reader.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "model/data/bvh_writer.h"
#include "model/data/gltf_writer.h"
#include "model/data/skeleton.h"
#include "model/util/file.h"
#include "tests/data/test_poses.h"

namespace mixmatch {
namespace {

// The largest distance between the SBU joints of `m` and `truth`.
double Error(const SceneMotion& m, const Frames& truth) {
  const Skeleton& s = Skeleton::Sbu15();
  double e = 0;
  for (int j = 0; j < 15; ++j) {
    int k = -1;
    for (size_t i = 0; i < m.joint_names.size(); ++i) {
      if (m.joint_names[i] == s.joint_names()[j]) k = static_cast<int>(i);
    }
    if (k < 0) return 1e9;
    for (int t = 0; t < truth.rows(); ++t) {
      e = std::max<double>(
          e, (m.positions.row(t).segment(3 * k, 3) - truth.row(t).segment(3 * j, 3)).norm());
    }
  }
  return e;
}

TEST(SceneReader, GlbLeadersReadBackJointForJoint) {
  const std::string dir = ::testing::TempDir() + "/scenes";
  std::filesystem::create_directories(dir);
  const Skeleton& s = Skeleton::Sbu15();
  const Frames truth = testing::StandingSbu15(40, 1);
  auto glb = FormatGlb(s.joint_names(), s.parents(), truth, 20);
  ASSERT_TRUE(glb.ok());
  ASSERT_TRUE(WriteFileAtomic(dir + "/spin.glb", *glb).ok());
  EXPECT_TRUE(IsScenePath(dir + "/spin.GLB"));
  auto m = ReadSceneMotion(dir + "/spin.glb");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->positions.rows(), 40);
  // Tolerance: glTF stores keyframe times as float32: the rate read back is 20 to ~1e-6; 1e-3 fps
  // is far below any other rate
  EXPECT_NEAR(m->fps, 20, 1e-3);
  EXPECT_LT(Error(*m, truth), 1e-4);
  // The hierarchy: TORSO is the root, NECK under it (through the connector).
  EXPECT_EQ(m->joint_names[0], "TORSO");
  EXPECT_EQ(m->parents[0], -1);
}

TEST(SceneReader, FbxFromBlenderInMetres) {
  const char* blender = "/usr/bin/blender";
  if (!std::filesystem::exists(blender)) GTEST_SKIP() << "no blender";
  const std::string dir = ::testing::TempDir() + "/scenes_fbx";
  std::filesystem::create_directories(dir);
  const Skeleton& s = Skeleton::Sbu15();
  const Frames truth = testing::StandingSbu15(30, 1);
  BvhWriteOptions o;
  o.fps = 30;
  auto bvh = FormatBvh(s.joint_names(), s.parents(), truth, o);
  ASSERT_TRUE(bvh.ok());
  ASSERT_TRUE(WriteFileAtomic(dir + "/spin.bvh", *bvh).ok());
  const std::string cmd = absl::StrCat("timeout 120 ", blender, " -b --factory-startup --python ",
                                       MIXMATCH_SOURCE_DIR, "/tests/blender/bvh_to_fbx.py -- ", dir,
                                       "/spin.bvh ", dir, "/spin.fbx > ", dir, "/blender.log 2>&1");
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto m = ReadSceneMotion(dir + "/spin.fbx");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->positions.rows(), 30);
  // Tolerance: keyframe times in float32 (as above): 1e-3 fps
  EXPECT_NEAR(m->fps, 30, 1e-3);
  EXPECT_LT(Error(*m, truth), 1e-3);  // 1 mm, from the file's centimetres
}

TEST(SceneReader, RefusesWhatIsNotAnAnimatedSkeleton) {
  EXPECT_EQ(ReadSceneMotion("/nonexistent/x.glb").status().code(), absl::StatusCode::kNotFound);
  const std::string dir = ::testing::TempDir() + "/scenes_bad";
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(WriteFileAtomic(dir + "/junk.glb", "glTF but not really").ok());
  auto junk = ReadSceneMotion(dir + "/junk.glb");
  ASSERT_FALSE(junk.ok());
  EXPECT_NE(junk.status().message().find("junk.glb: "), std::string::npos) << junk.status();
  const std::string box = "/usr/share/assimp/models/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb";
  if (std::filesystem::exists(box)) {
    auto still = ReadSceneMotion(box);
    ASSERT_FALSE(still.ok());
    EXPECT_NE(still.status().message().find("the scene has no animation"), std::string::npos)
        << still.status();
  }
}

}  // namespace
}  // namespace mixmatch
