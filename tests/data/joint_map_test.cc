// model/data/joint_map.h: the built-in rigs (CMU and Biovision BVH files of Debian's
// assimp-testmodels, Mixamo, Unity, SMPL and SMPL-X names and orders), derived joints, map
// files and the errors that name what is missing.
#include "model/data/joint_map.h"

#include <filesystem>

#include "gtest/gtest.h"
#include "model/data/bvh_reader.h"
#include "model/data/skeleton.h"

namespace mixmatch {
namespace {

const std::vector<std::string>& Sbu() { return Skeleton::Sbu15().joint_names(); }

// Frames where joint k of `names` sits at (k, 2k, 3k) in every frame.
Frames Indexed(size_t n, int T = 2) {
  Frames f(T, 3 * static_cast<int>(n));
  for (int t = 0; t < T; ++t) {
    for (size_t k = 0; k < n; ++k) {
      f(t, 3 * k) = k, f(t, 3 * k + 1) = 2.f * k, f(t, 3 * k + 2) = 3.f * k;
    }
  }
  return f;
}

Eigen::Vector3f At(const Frames& f, const std::string& joint) {
  const int j = Skeleton::Sbu15().JointIndex(joint);
  return f.row(0).segment(3 * j, 3).transpose();
}

TEST(JointMap, FindsTheCmuAndBiovisionRigsOfRealBvhFiles) {
  const std::string dir = "/usr/share/assimp/models/BVH";
  if (!std::filesystem::exists(dir + "/01_01.bvh")) GTEST_SKIP() << "assimp-testmodels missing";
  for (auto [file, rig] :
       {std::pair{"01_01.bvh", "cmu"}, std::pair{"Boxing_Toes.bvh", "biovision"}}) {
    auto bvh = ReadBvhFile(dir + "/" + file, {});
    ASSERT_TRUE(bvh.ok()) << bvh.status();
    const std::vector<std::string>& names = bvh->skeleton->joint_names();
    auto m = MapJoints(bvh->positions, names, Sbu(), nullptr, file);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->rig, rig);
    EXPECT_EQ(m->frames.cols(), 45);
    EXPECT_EQ(m->frames.rows(), bvh->num_frames);
    ASSERT_NE(DetectJointMap(names), nullptr);
    EXPECT_EQ(DetectJointMap(names)->name, rig);
    // A sane body in the rig's units: head above the torso, above the feet.
    const Frames& f = m->frames;
    EXPECT_GT(At(f, "HEAD").y(), At(f, "TORSO").y());
    EXPECT_GT(At(f, "TORSO").y(), At(f, "L_FOOT").y());
  }
  // Tolerance: a ratio of two bone lengths in double, exact in the test's numbers
  EXPECT_NEAR(DetectJointMap({"Hips", "Spine", "Spine1", "Neck1", "Head", "LeftArm", "LeftForeArm",
                              "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightArm",
                              "RightForeArm", "RightHand", "RightUpLeg", "RightLeg", "RightFoot"})
                  ->metres_per_unit,
              0.0564444, 1e-6);
}

TEST(JointMap, DerivedJointsAreMeansAndNamesIgnoreCaseAndNamespaces) {
  std::vector<std::string> names = {"mixamorig:Hips",   "mixamorig:Spine", "mixamorig:Spine1",
                                    "mixamorig:Spine2", "mixamorig:Neck",  "mixamorig:Head"};
  for (const char* side : {"Left", "Right"}) {
    for (const char* j : {"Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot"}) {
      names.push_back(std::string("mixamorig:") + side + j);
    }
  }
  auto m = MapJoints(Indexed(names.size()), names, Sbu(), nullptr, "mixamo.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->rig, "mixamo");
  EXPECT_EQ(At(m->frames, "TORSO"), Eigen::Vector3f(2, 4, 6));  // Spine1, index 2
  // Unity: TORSO is the mean of Spine (1) and Chest (2).
  std::vector<std::string> unity = {"Hips", "Spine", "Chest", "Neck", "HEAD"};
  for (const char* side : {"Left", "Right"}) {
    for (const char* j : {"UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot"}) {
      unity.push_back(std::string(side) + j);
    }
  }
  m = MapJoints(Indexed(unity.size()), unity, Sbu(), nullptr, "unity.json");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->rig, "unity");
  EXPECT_EQ(At(m->frames, "TORSO"), Eigen::Vector3f(1.5f, 3, 4.5f));
  EXPECT_EQ(At(m->frames, "HEAD"), Eigen::Vector3f(4, 8, 12));
}

TEST(JointMap, SmplByNameAndSmplFamilyByStandardOrder) {
  const JointMap* smpl = nullptr;
  for (const JointMap& m : KnownJointMaps()) {
    if (m.name == "smpl") smpl = &m;
  }
  ASSERT_NE(smpl, nullptr);
  ASSERT_EQ(smpl->standard_order.size(), 24u);
  auto m = MapJoints(Indexed(24), smpl->standard_order, Sbu(), nullptr, "smpl.json");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->rig, "smpl");
  EXPECT_EQ(At(m->frames, "HEAD"), Eigen::Vector3f(15, 30, 45));    // head = joint 15
  EXPECT_EQ(At(m->frames, "L_HAND"), Eigen::Vector3f(20, 40, 60));  // left_wrist = 20
  EXPECT_EQ(At(m->frames, "TORSO"), Eigen::Vector3f(6, 12, 18));    // spine2 = 6
  for (int n : {24, 22, 55, 127}) {
    auto u = MapJoints(Indexed(n), {}, Sbu(), nullptr, "unnamed.csv");
    ASSERT_TRUE(u.ok()) << n << ": " << u.status();
    EXPECT_EQ(u->rig, n == 24 ? "smpl" : "smplx") << n;
    EXPECT_EQ(At(u->frames, "R_FOOT"), Eigen::Vector3f(8, 16, 24)) << n;  // right_ankle = 8
  }
  auto same = MapJoints(Indexed(15), {}, Sbu(), nullptr, "fifteen.csv");
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->rig, "same order");
  auto odd = MapJoints(Indexed(17), {}, Sbu(), nullptr, "odd.csv");
  ASSERT_FALSE(odd.ok());
  EXPECT_NE(odd.status().message().find("odd.csv: 17 unnamed joints"), std::string::npos);
}

TEST(JointMap, ErrorsNameTheJointsTheKnownRigsAndTheNearestOne) {
  // A CMU rig without its hands.
  std::vector<std::string> names = {"Hips", "Spine", "Spine1", "Neck1", "Head"};
  for (const char* side : {"Left", "Right"}) {
    for (const char* j : {"Arm", "ForeArm", "UpLeg", "Leg", "Foot"})
      names.push_back(std::string(side) + j);
  }
  auto m = MapJoints(Indexed(names.size()), names, Sbu(), nullptr, "nohands.bvh");
  ASSERT_FALSE(m.ok());
  const std::string msg(m.status().message());
  EXPECT_NE(msg.find("nohands.bvh: joints do not match the model's skeleton; missing NECK, TORSO"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("nearest known rig cmu cannot place L_HAND (LeftHand), R_HAND (RightHand)"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("known rigs: cmu, biovision, mixamo, unity, smpl, smplx"), std::string::npos)
      << msg;
}

TEST(JointMap, MapFilesParseAndOverride) {
  auto map = ParseJointMap(
      "# my rig\nname studio\nunits 0.01\nTORSO = waist chest\nHEAD = head  # the skull\n"
      "NECK = neck\nL_SHOULDER = l_arm\nL_ELBOW = l_fore\nL_HAND = l_hand\nR_SHOULDER = r_arm\n"
      "R_ELBOW = r_fore\nR_HAND = r_hand\nL_HIP = l_thigh\nL_KNEE = l_shin\nL_FOOT = l_foot\n"
      "R_HIP = r_thigh\nR_KNEE = r_shin\nR_FOOT = r_foot\n",
      "studio.map");
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->name, "studio");
  EXPECT_EQ(map->metres_per_unit, 0.01);
  const std::vector<std::string> names = {
      "waist",  "chest",  "head",    "neck",   "l_arm",  "l_fore",  "l_hand", "r_arm",
      "r_fore", "r_hand", "l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin", "r_foot"};
  auto m = MapJoints(Indexed(names.size()), names, Sbu(), &*map, "take.csv");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->rig, "studio");
  EXPECT_EQ(At(m->frames, "TORSO"), Eigen::Vector3f(0.5f, 1, 1.5f));
  // Errors with the line.
  auto bad = ParseJointMap("TORSO = a\nHEAD b\n", "bad.map");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("bad.map:2:"), std::string::npos) << bad.status();
  bad = ParseJointMap("TORSO = a\ntorso = b\n", "twice.map");
  EXPECT_NE(bad.status().message().find("twice.map:2: target torso mapped twice"),
            std::string::npos)
      << bad.status();
  bad = ParseJointMap("units -1\n", "u.map");
  EXPECT_NE(bad.status().message().find("u.map:1:"), std::string::npos);
  EXPECT_EQ(LoadJointMap("CMU")->name, "cmu");
  EXPECT_EQ(LoadJointMap("/nonexistent.map").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace mixmatch
