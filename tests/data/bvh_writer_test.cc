// model/data/bvh_writer.h: positions -> BVH -> positions (through bvh_reader.h) for SBU
// skeletons in any heading (facing away and sideways too) and for the CMU files of Debian's
// assimp-testmodels; the hierarchy and errors.
#include "model/data/bvh_writer.h"

#include <cmath>
#include <filesystem>
#include <iostream>

#include "Eigen/Geometry"
#include "gtest/gtest.h"
#include "model/data/bvh_reader.h"
#include "model/data/skeleton.h"

namespace mixmatch {
namespace {

// SBU15 joints of a person with constant bones, turned by `yaw` about +Y and bent over time.
Frames Person(int T, double yaw) {
  const Skeleton& s = Skeleton::Sbu15();
  // A rest T-pose offset per joint from its parent (metres).
  std::vector<Eigen::Vector3d> off(15, Eigen::Vector3d::Zero());
  auto at = [&](const char* n) { return s.JointIndex(n); };
  off[at("NECK")] = {0, 0.3, 0};
  off[at("HEAD")] = {0, 0.2, 0};
  off[at("L_SHOULDER")] = {0.18, 0, 0};
  off[at("L_ELBOW")] = {0.28, 0, 0};
  off[at("L_HAND")] = {0.25, 0, 0};
  off[at("R_SHOULDER")] = {-0.18, 0, 0};
  off[at("R_ELBOW")] = {-0.28, 0, 0};
  off[at("R_HAND")] = {-0.25, 0, 0};
  off[at("L_HIP")] = {0.1, -0.25, 0};
  off[at("R_HIP")] = {-0.1, -0.25, 0};
  off[at("L_KNEE")] = {0, -0.42, 0};
  off[at("L_FOOT")] = {0, -0.4, 0};
  off[at("R_KNEE")] = {0, -0.42, 0};
  off[at("R_FOOT")] = {0, -0.4, 0};
  Frames f(T, 45);
  for (int t = 0; t < T; ++t) {
    const double a = 0.1 * t;
    std::vector<Eigen::Matrix3d> W(15);
    std::vector<Eigen::Vector3d> p(15);
    // Parents come after children in SBU order: resolve recursively.
    std::function<void(int)> solve = [&](int j) {
      const int par = s.parents()[j];
      const Eigen::Matrix3d local =
          (Eigen::AngleAxisd(0.6 * std::sin(a + j), Eigen::Vector3d::UnitZ()) *
           Eigen::AngleAxisd(0.4 * std::cos(2 * a + j), Eigen::Vector3d::UnitX()))
              .toRotationMatrix();
      if (par < 0) {
        W[j] = Eigen::AngleAxisd(yaw + 0.05 * t, Eigen::Vector3d::UnitY()).toRotationMatrix();
        p[j] = Eigen::Vector3d(0.5 + 0.01 * t, 1.0, 2.5);
        return;
      }
      if (W[par].isZero()) solve(par);
      p[j] = p[par] + W[par] * off[j];
      W[j] = W[par] * local;
    };
    for (auto& w : W) w.setZero();
    for (int j = 0; j < 15; ++j) {
      if (W[j].isZero()) solve(j);
    }
    for (int j = 0; j < 15; ++j) {
      for (int i = 0; i < 3; ++i) f(t, 3 * j + i) = static_cast<float>(p[j][i]);
    }
  }
  return f;
}

float MaxError(const Frames& a, const Frames& b) {
  float e = 0;
  for (int t = 0; t < a.rows(); ++t) {
    for (int j = 0; j < a.cols() / 3; ++j) {
      e = std::max(e, (a.row(t).segment(3 * j, 3) - b.row(t).segment(3 * j, 3)).norm());
    }
  }
  return e;
}

TEST(BvhWriter, SbuPositionsComeBackInEveryHeading) {
  const Skeleton& s = Skeleton::Sbu15();
  for (double yaw : {0.0, 0.5 * M_PI, M_PI, 1.3 * M_PI, 2.9}) {
    SCOPED_TRACE(yaw);
    const Frames f = Person(40, yaw);
    BvhWriteOptions o;
    o.fps = 30;
    auto text = FormatBvh(s.joint_names(), s.parents(), f, o);
    ASSERT_TRUE(text.ok()) << text.status();
    BvhOptions ro;
    auto back = ParseBvh(*text, "written.bvh", ro);
    ASSERT_TRUE(back.ok()) << back.status();
    // Tolerance: Frame Time is written with 10 decimals, so 30 fps reads back to ~1e-8; 1e-4 only
    // guards against a rounded frame time
    EXPECT_NEAR(back->fps(), 30, 1e-4);
    // The connectors and the SBU joints: pick the SBU joints by name.
    Frames joints(40, 45);
    for (int j = 0; j < 15; ++j) {
      const int k = back->skeleton->JointIndex(s.joint_names()[j]);
      ASSERT_GE(k, 0) << s.joint_names()[j];
      joints.middleCols(3 * j, 3) = back->positions.middleCols(3 * k, 3);
    }
    EXPECT_LT(MaxError(joints, f), 1e-4f);  // 0.1 mm
  }
}

TEST(BvhWriter, HierarchyRestPoseAndUnits) {
  const Skeleton& s = Skeleton::Sbu15();
  BvhWriteOptions o;
  o.units_per_metre = 100;
  auto text = FormatBvh(s.joint_names(), s.parents(), Person(3, 0), o);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(text->rfind("HIERARCHY\nROOT TORSO\n", 0), 0u) << text->substr(0, 200);
  // TORSO has three children: each through a connector at its position.
  for (const char* c : {"JOINT TORSO.NECK", "JOINT TORSO.L_HIP", "JOINT TORSO.R_HIP",
                        "JOINT NECK.HEAD", "JOINT L_ELBOW", "End Site"}) {
    EXPECT_NE(text->find(c), std::string::npos) << c;
  }
  auto back = ParseBvh(*text, "cm.bvh", {});
  ASSERT_TRUE(back.ok()) << back.status();
  // The rest pose is a T-pose: the left elbow's offset points along +X, 28 cm in centimetres.
  const BvhJoint& elbow = back->joints[back->skeleton->JointIndex("L_ELBOW")];
  EXPECT_NEAR(elbow.offset.x(), 28, 1e-3);
  EXPECT_NEAR(elbow.offset.y(), 0, 1e-6);
}

TEST(BvhWriter, CmuFilesRoundTripWithinAMillimetre) {
  const std::string dir = "/usr/share/assimp/models/BVH";
  if (!std::filesystem::exists(dir + "/01_01.bvh")) {
    GTEST_SKIP() << "assimp-testmodels not installed (scripts/install-deps.sh)";
  }
  for (const char* name : {"01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"}) {
    SCOPED_TRACE(name);
    BvhOptions ro;
    ro.scale = 0.0254 / 0.45;
    auto in = ReadBvhFile(dir + "/" + name, ro);
    ASSERT_TRUE(in.ok()) << in.status();
    BvhWriteOptions o;
    o.fps = in->fps();
    auto text = FormatBvh(in->skeleton->joint_names(), in->skeleton->parents(), in->positions, o);
    ASSERT_TRUE(text.ok()) << text.status();
    auto back = ParseBvh(*text, "round.bvh", {});
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->num_frames, in->num_frames);
    Frames joints(in->num_frames, in->positions.cols());
    for (int j = 0; j < in->num_joints(); ++j) {
      const int k = back->skeleton->JointIndex(in->skeleton->joint_names()[j]);
      ASSERT_GE(k, 0);
      joints.middleCols(3 * j, 3) = back->positions.middleCols(3 * k, 3);
    }
    const float e = MaxError(joints, in->positions);
    std::cout << name << ": " << in->num_joints() << " joints, " << in->num_frames
              << " frames, largest round-trip error " << 1000 * e << " mm\n";
    EXPECT_LT(e, 1e-3f);  // 1 mm
  }
}

TEST(BvhWriter, RejectsWhatItCannotWrite) {
  const Skeleton& s = Skeleton::Sbu15();
  Frames f = Person(2, 0);
  EXPECT_FALSE(FormatBvh(s.joint_names(), {}, f).ok());
  std::vector<int> cyclic = s.parents();
  cyclic[s.JointIndex("TORSO")] = s.JointIndex("NECK");
  EXPECT_FALSE(FormatBvh(s.joint_names(), cyclic, f).ok());
  f(1, 4) = NAN;
  auto bad = FormatBvh(s.joint_names(), s.parents(), f);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("non-finite"), std::string::npos);
  BvhWriteOptions o;
  o.fps = 0;
  EXPECT_FALSE(FormatBvh(s.joint_names(), s.parents(), Person(2, 0), o).ok());
}

}  // namespace
}  // namespace mixmatch
