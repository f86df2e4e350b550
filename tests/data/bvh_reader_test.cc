#include "model/data/bvh_reader.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "gtest/gtest.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

constexpr char kAssimpBvhDir[] = "/usr/share/assimp/models/BVH/";

Eigen::Vector3d Position(const Frames& positions, int t, int j) {
  return positions.row(t).segment<3>(3 * j).cast<double>();
}

// ---------------------------------------------------------------------------------------------
// Hand-written BVH text.

// Line numbers matter: the malformed cases below edit single lines of this text.
constexpr char kTwoJoint[] =
    "HIERARCHY\n"                                                                 // 1
    "ROOT hips\n"                                                                 // 2
    "{\n"                                                                         // 3
    "  OFFSET 0 0 0\n"                                                            // 4
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"  // 5
    "  JOINT knee\n"                                                              // 6
    "  {\n"                                                                       // 7
    "    OFFSET 1 0 0\n"                                                          // 8
    "    CHANNELS 3 Zrotation Yrotation Xrotation\n"                              // 9
    "    End Site\n"                                                              // 10
    "    {\n"                                                                     // 11
    "      OFFSET 1 0 0\n"                                                        // 12
    "    }\n"                                                                     // 13
    "  }\n"                                                                       // 14
    "}\n"                                                                         // 15
    "MOTION\n"                                                                    // 16
    "Frames: 2\n"                                                                 // 17
    "Frame Time: 0.01\n"                                                          // 18
    "0 0 0 0 0 0 0 0 0\n"                                                         // 19
    "1 2 3 90 0 0 0 0 0\n";                                                       // 20

// kTwoJoint with 1-based line `line` replaced by `replacement`.
std::string WithLine(int line, absl::string_view replacement) {
  std::vector<std::string> lines = absl::StrSplit(kTwoJoint, '\n');
  lines.at(line - 1) = std::string(replacement);
  return absl::StrJoin(lines, "\n");
}

BvhOptions Options(double scale, bool include_end_sites) {
  BvhOptions options;
  options.scale = scale;
  options.include_end_sites = include_end_sites;
  return options;
}

TwoPersonOptions Trim() {
  TwoPersonOptions options;
  options.trim_to_shorter = true;
  return options;
}

absl::StatusOr<BvhMotion> Parse(absl::string_view text, BvhOptions options = {}) {
  return ParseBvh(text, "test.bvh", options);
}

TEST(BvhReaderTest, ParsesTwoJointRig) {
  absl::StatusOr<BvhMotion> m = Parse(kTwoJoint);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_joints(), 2);
  EXPECT_EQ(m->num_frames, 2);
  EXPECT_EQ(m->num_channels, 9);
  EXPECT_DOUBLE_EQ(m->frame_time, 0.01);
  EXPECT_DOUBLE_EQ(m->fps(), 100.0);
  EXPECT_EQ(m->skeleton->joint_names(), (std::vector<std::string>{"hips", "knee"}));
  EXPECT_EQ(m->skeleton->parents(), (std::vector<int>{-1, 0}));
  EXPECT_TRUE(m->skeleton->parts().empty());
  EXPECT_EQ(m->joints[1].first_channel, 6);
  EXPECT_EQ(m->joints[1].channels,
            (std::vector<BvhChannel>{BvhChannel::kZrotation, BvhChannel::kYrotation,
                                     BvhChannel::kXrotation}));
  EXPECT_EQ(m->joints[1].line, 6);
  EXPECT_EQ(m->channel_values.rows(), 2);
  EXPECT_EQ(m->channel_values.cols(), 9);
  EXPECT_EQ(m->channel_values(1, 3), 90.0f);
  EXPECT_EQ(m->positions.rows(), 2);
  EXPECT_EQ(m->positions.cols(), 6);
}

// Tolerance for hand-computed FK: cos(90 deg) is 6e-17 in double, and positions are floats of
// magnitude <= 10, so errors are below 1e-6; 1e-5 leaves room without hiding a wrong axis (those
// are off by >= 1).
constexpr double kFkTol = 1e-5;

TEST(BvhReaderTest, NinetyDegreeZRotationMovesChild) {
  BvhOptions options;
  options.include_end_sites = true;
  absl::StatusOr<BvhMotion> m = Parse(kTwoJoint, options);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->num_joints(), 3);
  EXPECT_EQ(m->skeleton->joint_names()[2], "knee_end");
  EXPECT_TRUE(m->joints[2].end_site);
  // Frame 0: rest pose, the offsets chain.
  EXPECT_TRUE(Position(m->positions, 0, 0).isApprox(Eigen::Vector3d(0, 0, 0), kFkTol));
  EXPECT_LT((Position(m->positions, 0, 1) - Eigen::Vector3d(1, 0, 0)).norm(), kFkTol);
  EXPECT_LT((Position(m->positions, 0, 2) - Eigen::Vector3d(2, 0, 0)).norm(), kFkTol);
  // Frame 1: root at (1, 2, 3) rotated 90 degrees about Z: (1, 0, 0) -> (0, 1, 0).
  EXPECT_LT((Position(m->positions, 1, 0) - Eigen::Vector3d(1, 2, 3)).norm(), kFkTol);
  EXPECT_LT((Position(m->positions, 1, 1) - Eigen::Vector3d(1, 3, 3)).norm(), kFkTol);
  EXPECT_LT((Position(m->positions, 1, 2) - Eigen::Vector3d(1, 4, 3)).norm(), kFkTol);
}

// One root with three rotation channels in `order` and a child at (1, 0, 0) (or `child`).
std::string OneRotation(absl::string_view order, absl::string_view values,
                        absl::string_view child = "1 0 0") {
  std::vector<std::string> ch;
  for (char c : order) ch.push_back(absl::StrCat(std::string(1, c), "rotation"));
  return absl::StrCat("HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS ", ch.size(), " ",
                      absl::StrJoin(ch, " "), "\n End Site\n {\n  OFFSET ", child,
                      "\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n", values, "\n");
}

Eigen::Vector3d EndSite(const std::string& text) {
  BvhOptions options;
  options.include_end_sites = true;
  absl::StatusOr<BvhMotion> m = Parse(text, options);
  EXPECT_TRUE(m.ok()) << m.status();
  if (!m.ok()) return Eigen::Vector3d::Constant(NAN);
  return Position(m->positions, 0, 1);
}

TEST(BvhReaderTest, ElementalRotationsAreRightHanded) {
  EXPECT_LT((EndSite(OneRotation("X", "90", "0 1 0")) - Eigen::Vector3d(0, 0, 1)).norm(), kFkTol);
  EXPECT_LT((EndSite(OneRotation("Y", "90", "0 0 1")) - Eigen::Vector3d(1, 0, 0)).norm(), kFkTol);
  EXPECT_LT((EndSite(OneRotation("Z", "90", "1 0 0")) - Eigen::Vector3d(0, 1, 0)).norm(), kFkTol);
  EXPECT_LT((EndSite(OneRotation("Z", "-90", "1 0 0")) - Eigen::Vector3d(0, -1, 0)).norm(), kFkTol);
}

TEST(BvhReaderTest, ChannelOrderMatters) {
  // X = 90, Y = 90, Z = 0, child at (1, 0, 0).
  // XYZ: R = Rx(90) Ry(90): Ry takes (1,0,0) to (0,0,-1), then Rx takes that to (0,1,0).
  const Eigen::Vector3d xyz = EndSite(OneRotation("XYZ", "90 90 0"));
  // ZYX: R = Rz(0) Ry(90) Rx(90): Rx leaves (1,0,0), Ry takes it to (0,0,-1).
  const Eigen::Vector3d zyx = EndSite(OneRotation("ZYX", "0 90 90"));
  EXPECT_LT((xyz - Eigen::Vector3d(0, 1, 0)).norm(), kFkTol);
  EXPECT_LT((zyx - Eigen::Vector3d(0, 0, -1)).norm(), kFkTol);
  // Same angles, two orders, listed order applied intrinsically: Z first then X for "ZX".
  // R = Rz(90) Rx(90): Rx takes (0,1,0) to (0,0,1); Rz leaves it.
  EXPECT_LT((EndSite(OneRotation("ZX", "90 90", "0 1 0")) - Eigen::Vector3d(0, 0, 1)).norm(),
            kFkTol);
  // R = Rx(90) Rz(90): Rz takes (0,1,0) to (-1,0,0); Rx leaves it.
  EXPECT_LT((EndSite(OneRotation("XZ", "90 90", "0 1 0")) - Eigen::Vector3d(-1, 0, 0)).norm(),
            kFkTol);
}

TEST(BvhReaderTest, ParentRotationCarriesGrandchildren) {
  // Root turned 90 about Z, child turned 90 about Z again: the end site points along -X.
  const std::string text =
      "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 1 Zrotation\n JOINT a\n {\n  OFFSET 1 0 0\n"
      "  CHANNELS 1 Zrotation\n  End Site\n  {\n   OFFSET 1 0 0\n  }\n }\n}\n"
      "MOTION\nFrames: 1\nFrame Time: 0.1\n90 90\n";
  BvhOptions options;
  options.include_end_sites = true;
  absl::StatusOr<BvhMotion> m = Parse(text, options);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_LT((Position(m->positions, 0, 1) - Eigen::Vector3d(0, 1, 0)).norm(), kFkTol);
  EXPECT_LT((Position(m->positions, 0, 2) - Eigen::Vector3d(-1, 1, 0)).norm(), kFkTol);
}

// Convention: position channels replace the OFFSET (per axis), on the root and on other joints.
TEST(BvhReaderTest, PositionChannelsReplaceTheOffset) {
  const std::string text =
      "HIERARCHY\nROOT r\n{\n OFFSET 5 5 5\n CHANNELS 3 Xposition Yposition Zposition\n"
      " JOINT a\n {\n  OFFSET 1 2 3\n  CHANNELS 2 Zrotation Xposition\n"
      "  End Site\n  {\n   OFFSET 0 0 1\n  }\n }\n}\n"
      "MOTION\nFrames: 1\nFrame Time: 0.1\n10 20 30 0 7\n";
  BvhOptions options;
  options.include_end_sites = true;
  absl::StatusOr<BvhMotion> m = Parse(text, options);
  ASSERT_TRUE(m.ok()) << m.status();
  // Root: (10, 20, 30), not (15, 25, 35).
  EXPECT_LT((Position(m->positions, 0, 0) - Eigen::Vector3d(10, 20, 30)).norm(), kFkTol);
  // Joint a: local translation (7, 2, 3): X from the channel, Y and Z from the OFFSET.
  EXPECT_LT((Position(m->positions, 0, 1) - Eigen::Vector3d(17, 22, 33)).norm(), kFkTol);
  EXPECT_LT((Position(m->positions, 0, 2) - Eigen::Vector3d(17, 22, 34)).norm(), kFkTol);
}

TEST(BvhReaderTest, ScaleMultipliesPositionsOnly) {
  BvhOptions options;
  options.scale = 0.01;
  absl::StatusOr<BvhMotion> m = Parse(kTwoJoint, options);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_LT((Position(m->positions, 1, 0) - Eigen::Vector3d(0.01, 0.02, 0.03)).norm(), 1e-7);
  EXPECT_LT((Position(m->positions, 1, 1) - Eigen::Vector3d(0.01, 0.03, 0.03)).norm(), 1e-7);
  EXPECT_EQ(m->joints[1].offset, Eigen::Vector3d(1, 0, 0));  // as in the file
  EXPECT_EQ(m->channel_values(1, 0), 1.0f);
}

TEST(BvhReaderTest, AcceptsLayoutVariants) {
  // Braces on keyword lines, CRLF, tabs, blank frame lines, attached "Frames:N", '+' and '.5'.
  const std::string text =
      "HIERARCHY\r\nROOT r {\r\n\tOFFSET +0 .5 0\r\n\tCHANNELS 2 Yrotation Xposition\r\n"
      "\tEnd Site {\r\n\t\tOFFSET 1e0 0 0\r\n\t}\r\n}\r\nMOTION\r\nFrames:3\r\n"
      "Frame Time:\t0.5\r\n\r\n90 1\r\n\r\n  -90\t2  \r\n0 3";
  absl::StatusOr<BvhMotion> m = Parse(text);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 3);
  EXPECT_EQ(m->num_joints(), 1);
  EXPECT_DOUBLE_EQ(m->frame_time, 0.5);
  EXPECT_EQ(m->channel_values(1, 0), -90.0f);
  EXPECT_LT((Position(m->positions, 2, 0) - Eigen::Vector3d(3, 0.5, 0)).norm(), kFkTol);
}

TEST(BvhReaderTest, ZeroFramesAndNoChannels) {
  absl::StatusOr<BvhMotion> m =
      Parse("HIERARCHY\nROOT r\n{\nOFFSET 1 2 3\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 0);
  EXPECT_EQ(m->num_channels, 0);
  EXPECT_EQ(m->positions.rows(), 0);
  EXPECT_EQ(m->positions.cols(), 3);
}

struct BadCase {
  const char* what;
  std::string text;
  int line;
  const char* message;  // a substring of the expected message
};

std::vector<BadCase> BadCases() {
  return {
      {"unknown keyword", WithLine(9, "CHANNEL 3 Zrotation Yrotation Xrotation"), 9,
       "unknown keyword 'CHANNEL'"},
      {"unknown keyword at top", WithLine(1, "HIERARCHIE"), 1, "expected HIERARCHY"},
      {"missing closing brace", WithLine(14, ""), 16, "missing '}'"},
      {"missing closing brace at end", "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n", 4, "missing '}'"},
      {"missing opening brace", WithLine(7, "  ("), 7, "expected '{'"},
      {"extra closing brace", WithLine(16, "}"), 16, "unexpected '}'"},
      {"stray opening brace", WithLine(9, "{"), 9, "unexpected '{'"},
      {"OFFSET too short", WithLine(8, "OFFSET 1 0"), 8, "bad OFFSET"},
      {"OFFSET not numeric", WithLine(8, "OFFSET 1 x 0"), 8, "bad OFFSET"},
      {"OFFSET too long", WithLine(8, "OFFSET 1 0 0 0"), 8, "bad OFFSET"},
      {"OFFSET non-finite", WithLine(8, "OFFSET 1 nan 0"), 8, "non-finite"},
      {"OFFSET twice", WithLine(9, "OFFSET 1 0 0"), 9, "second OFFSET"},
      {"OFFSET missing", WithLine(8, ""), 6, "knee has no OFFSET"},
      {"unknown channel", WithLine(9, "CHANNELS 3 Zrotation Yrotation Wrotation"), 9,
       "unknown channel name 'Wrotation'"},
      {"repeated channel", WithLine(9, "CHANNELS 3 Zrotation Yrotation Zrotation"), 9,
       "listed twice"},
      {"too few channel names", WithLine(9, "CHANNELS 4 Zrotation Yrotation Xrotation"), 9,
       "lists only 3"},
      {"too many channel names", WithLine(9, "CHANNELS 2 Zrotation Yrotation Xrotation"), 9,
       "lists more than 2"},
      {"channel count too large", WithLine(9, "CHANNELS 7000000000 Zrotation"), 9,
       "bad CHANNELS count"},
      {"channel count not a number", WithLine(9, "CHANNELS three"), 9, "bad CHANNELS count"},
      {"CHANNELS twice", WithLine(8, "CHANNELS 1 Xrotation"), 9, "second CHANNELS"},
      {"CHANNELS in End Site", WithLine(12, "CHANNELS 1 Xrotation"), 12, "End Site"},
      {"JOINT in End Site", WithLine(12, "JOINT x"), 12, "no children"},
      {"End without Site", WithLine(10, "    End Point"), 10, "End Site"},
      {"JOINT without name", WithLine(6, "  JOINT"), 6, "needs a name"},
      {"duplicate joint name", WithLine(6, "  JOINT hips"), 6, "duplicate joint name hips"},
      {"frame line too short", WithLine(20, "1 2 3 90 0 0 0 0"), 20, "has 8 values, expected 9"},
      {"frame line too long", WithLine(20, "1 2 3 90 0 0 0 0 0 5 6"), 20,
       "has 11 values, expected 9"},
      {"fewer frame lines than Frames:", WithLine(17, "Frames: 3"), 17, "only 2 frame lines"},
      {"junk after the last frame", WithLine(17, "Frames: 1") + "\nthe end\n", 22,
       "channel value 1"},
      {"short line after the last frame", WithLine(17, "Frames: 1") + "\n1 2\n", 22,
       "has 2 values"},
      {"non-numeric value", WithLine(19, "0 0 0 a 0 0 0 0 0"), 19, "channel value 4"},
      {"malformed number", WithLine(19, "0 0 0 1.5.2 0 0 0 0 0"), 19, "'1.5.2'"},
      {"double sign", WithLine(19, "0 0 0 +-1 0 0 0 0 0"), 19, "'+-1'"},
      {"nan value", WithLine(19, "0 0 0 nan 0 0 0 0 0"), 19, "non-finite"},
      {"inf value", WithLine(20, "1 2 3 -inf 0 0 0 0 0"), 20, "non-finite"},
      {"double overflow", WithLine(19, "0 0 0 1e999 0 0 0 0 0"), 19, "out of range"},
      {"float overflow", WithLine(19, "0 0 0 1e39 0 0 0 0 0"), 19, "out of range"},
      {"missing MOTION", std::string(kTwoJoint).substr(0, std::string(kTwoJoint).find("MOTION")),
       15, "missing MOTION"},
      {"misspelt MOTION", WithLine(16, "MOTIONS"), 16, "expected MOTION"},
      {"second ROOT", WithLine(16, "ROOT other"), 16, "second ROOT"},
      {"ROOT inside a block", WithLine(10, "ROOT other"), 10, "missing '}'"},
      {"empty hierarchy", "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n", 2, "empty hierarchy"},
      {"only HIERARCHY", "\n\nHIERARCHY\n", 3, "empty hierarchy"},
      {"JOINT as root", WithLine(2, "JOINT hips"), 2, "expected ROOT"},
      {"empty file", "", 1, "empty file"},
      {"blank file", "\n  \n\t\n", 1, "empty file"},
      {"no Frames:", WithLine(17, "Frame: 2"), 17, "Frames:"},
      {"negative Frames:", WithLine(17, "Frames: -1"), 17, "bad Frames:"},
      {"non-numeric Frames:", WithLine(17, "Frames: two"), 17, "bad Frames:"},
      {"huge Frames:", WithLine(17, "Frames: 99999999999999999999999"), 17, "bad Frames:"},
      {"absurd Frames:", WithLine(17, "Frames: 1000000000"), 17, "cannot hold"},
      {"no Frame Time", WithLine(18, "Frame Tim: 0.1"), 18, "Frame Time:"},
      {"zero Frame Time", WithLine(18, "Frame Time: 0"), 18, "positive"},
      {"bad Frame Time", WithLine(18, "Frame Time: fast"), 18, "Frame Time"},
      {"junk after Frame Time", WithLine(18, "Frame Time: 0.1 0.2"), 18, "after Frame Time"},
      {"frames without channels",
       "HIERARCHY\nROOT r\n{\nOFFSET 1 2 3\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n", 7,
       "no channels"},
  };
}

TEST(BvhReaderTest, MalformedInputGivesFileAndLine) {
  for (const BadCase& c : BadCases()) {
    SCOPED_TRACE(c.what);
    absl::StatusOr<BvhMotion> m = Parse(c.text);
    ASSERT_FALSE(m.ok()) << "parsed:\n" << c.text;
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << m.status();
    const std::string where = absl::StrCat("test.bvh:", c.line, ": ");
    EXPECT_TRUE(absl::StartsWith(m.status().message(), where))
        << m.status() << "\nwanted " << where;
    EXPECT_TRUE(absl::StrContains(m.status().message(), c.message))
        << m.status() << "\nwanted " << c.message;
  }
}

TEST(BvhReaderTest, ExtraFrameLinesAreDroppedUnlessStrict) {
  const std::string text = WithLine(17, "Frames: 1");
  absl::StatusOr<BvhMotion> m = Parse(text);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 1);
  EXPECT_EQ(m->extra_frame_lines, 1);
  EXPECT_EQ(m->positions.rows(), 1);
  BvhOptions strict;
  strict.strict_frame_count = true;
  m = Parse(text, strict);
  ASSERT_FALSE(m.ok());
  EXPECT_TRUE(absl::StartsWith(m.status().message(), "test.bvh:20: more frame lines"))
      << m.status();
}

TEST(BvhReaderTest, DeepNestingNeitherCrashesNorHangs) {
  // A 5000-deep chain parses (no recursion in the parser) and FK keeps every link.
  auto chain = [](int depth) {
    std::string text = "HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 1 Zrotation\n";
    for (int i = 1; i < depth; ++i) absl::StrAppend(&text, "JOINT j", i, "\n{\nOFFSET 1 0 0\n");
    for (int i = 0; i < depth; ++i) text += "}\n";
    return text + "MOTION\nFrames: 1\nFrame Time: 1\n0\n";
  };
  absl::StatusOr<BvhMotion> m = Parse(chain(5000));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_joints(), 5000);
  // Tolerance: a float32 sum of 5000 unit offsets: exact integers up to 2^24, 1e-3 allows any
  // summation order
  EXPECT_NEAR(m->positions(0, 3 * 4999), 4999.0f, 1e-3);
  absl::StatusOr<BvhMotion> too_deep = Parse(chain(kBvhMaxJoints + 1));
  ASSERT_FALSE(too_deep.ok());
  EXPECT_TRUE(absl::StrContains(too_deep.status().message(), "more than")) << too_deep.status();
}

// Every prefix and many random corruptions of a valid file give OK or InvalidArgument; the
// sanitizer build turns any out-of-bounds access into a failure.
TEST(BvhReaderTest, CorruptedInputNeverCrashes) {
  const std::string good = kTwoJoint;
  for (size_t n = 0; n < good.size(); ++n) {
    absl::StatusOr<BvhMotion> m = Parse(good.substr(0, n));
    if (!m.ok()) {
      EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << n;
    }
  }
  std::mt19937 rng(1234);
  const std::string alphabet = "{}\n \t0123456789.-+eE#xXYZrotationpsiOFFSETCHANNELSJOINT:";
  for (int trial = 0; trial < 3000; ++trial) {
    std::string text = good;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % text.size();
      switch (rng() % 3) {
        case 0:
          text[at] = alphabet[rng() % alphabet.size()];
          break;
        case 1:
          text.erase(at, 1 + rng() % 8);
          break;
        default:
          text.insert(at, 1, alphabet[rng() % alphabet.size()]);
          break;
      }
      if (text.empty()) text = "x";
    }
    absl::StatusOr<BvhMotion> m = Parse(text);
    if (!m.ok()) {
      EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << text;
      EXPECT_TRUE(absl::StartsWith(m.status().message(), "test.bvh:")) << m.status();
    } else {
      EXPECT_TRUE(m->positions.allFinite());
    }
  }
}

TEST(BvhReaderTest, ForwardKinematicsMatchesParser) {
  absl::StatusOr<BvhMotion> m = Parse(kTwoJoint);
  ASSERT_TRUE(m.ok()) << m.status();
  absl::StatusOr<Frames> p = BvhForwardKinematics(m->joints, m->channel_values, 1.0);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(*p, m->positions);  // same code, same inputs (the values are exact in float)
  Frames wrong(1, 4);
  EXPECT_FALSE(BvhForwardKinematics(m->joints, wrong, 1.0).ok());
  EXPECT_FALSE(BvhForwardKinematics(m->joints, m->channel_values, NAN).ok());
  std::vector<BvhJoint> bad = m->joints;
  bad[0].parent = 1;  // child before parent
  EXPECT_FALSE(BvhForwardKinematics(bad, m->channel_values, 1.0).ok());
}

TEST(BvhReaderTest, OptionSkeletonMustMatch) {
  absl::StatusOr<BvhMotion> first = Parse(kTwoJoint);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(SetBvhBodyParts({{"leg", {1, 0}}}, &*first).ok());
  ASSERT_EQ(first->skeleton->parts().size(), 1u);
  EXPECT_FALSE(SetBvhBodyParts({{"leg", {7}}}, &*first).ok());
  EXPECT_EQ(first->skeleton->parts().size(), 1u);  // unchanged on error

  BvhOptions options;
  options.skeleton = first->skeleton;
  absl::StatusOr<BvhMotion> second = Parse(kTwoJoint, options);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->skeleton.get(), first->skeleton.get());  // shared, with its parts

  absl::StatusOr<BvhMotion> renamed = Parse(WithLine(6, "  JOINT shin"), options);
  ASSERT_FALSE(renamed.ok());
  EXPECT_TRUE(absl::StartsWith(renamed.status().message(), "test.bvh:6: ")) << renamed.status();
  options.include_end_sites = true;
  EXPECT_FALSE(Parse(kTwoJoint, options).ok());  // 3 joints now
}

TEST(BvhReaderTest, SkeletonTextRoundTrips) {
  absl::StatusOr<BvhMotion> m = Parse(kTwoJoint, Options(1.0, true));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(SetBvhBodyParts({{"leg", {2, 1, 0}}}, &*m).ok());
  absl::StatusOr<std::string> text = BvhSkeletonText(*m);
  ASSERT_TRUE(text.ok()) << text.status();
  absl::StatusOr<Skeleton> s = ParseSkeletonText(*text, "bvh.txt");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->name(), "bvh");
  EXPECT_EQ(s->joint_names(), m->skeleton->joint_names());
  EXPECT_EQ(s->parents(), m->skeleton->parents());
  ASSERT_EQ(s->parts().size(), 1u);
  EXPECT_EQ(s->parts()[0].joints, (std::vector<int>{2, 1, 0}));

  // '#' is legal in a BVH name but starts a comment in the skeleton format.
  absl::StatusOr<BvhMotion> hashed = Parse(WithLine(6, "  JOINT kn#ee"));
  ASSERT_TRUE(hashed.ok()) << hashed.status();
  EXPECT_EQ(BvhSkeletonText(*hashed).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(BvhReaderTest, TwoPersonSequence) {
  absl::StatusOr<BvhMotion> a = Parse(kTwoJoint, Options(0.01, false));
  absl::StatusOr<BvhMotion> b = Parse(WithLine(20, "0 0 0 0 0 0 0 0 0"), Options(0.01, false));
  ASSERT_TRUE(a.ok() && b.ok());
  absl::StatusOr<MotionSequence> seq = MakeTwoPersonSequence(*a, *b, "take1");
  ASSERT_TRUE(seq.ok()) << seq.status();
  EXPECT_EQ(seq->id, "take1");
  EXPECT_EQ(seq->num_frames(), 2);
  EXPECT_EQ(seq->num_joints(), 2);
  EXPECT_DOUBLE_EQ(seq->fps, 100.0);
  EXPECT_EQ(seq->leader, 0);
  EXPECT_EQ(seq->units, Units::kMetres);
  EXPECT_EQ(seq->frame_indices, (std::vector<int>{0, 1}));
  EXPECT_EQ(seq->leader_frames(), a->positions);
  EXPECT_EQ(seq->follower_frames(), b->positions);
  EXPECT_EQ(seq->skeleton.get(), a->skeleton.get());

  // Frame counts differ: an error unless trimming.
  std::string one_frame = WithLine(17, "Frames: 1");
  one_frame.resize(one_frame.rfind("1 2 3"));  // drop the last frame line
  absl::StatusOr<BvhMotion> shorter = Parse(one_frame);
  ASSERT_TRUE(shorter.ok()) << shorter.status();
  EXPECT_FALSE(MakeTwoPersonSequence(*a, *shorter, "x").ok());
  absl::StatusOr<MotionSequence> trimmed = MakeTwoPersonSequence(*a, *shorter, "x", Trim());
  ASSERT_TRUE(trimmed.ok()) << trimmed.status();
  EXPECT_EQ(trimmed->num_frames(), 1);
  // Different skeletons or frame times: errors.
  absl::StatusOr<BvhMotion> other = Parse(WithLine(6, "  JOINT shin"));
  ASSERT_TRUE(other.ok());
  EXPECT_FALSE(MakeTwoPersonSequence(*a, *other, "x").ok());
  absl::StatusOr<BvhMotion> slow = Parse(WithLine(18, "Frame Time: 0.02"));
  ASSERT_TRUE(slow.ok());
  EXPECT_FALSE(MakeTwoPersonSequence(*a, *slow, "x").ok());
}

TEST(BvhReaderTest, ReadMissingFileIsNotFound) {
  absl::StatusOr<BvhMotion> m = ReadBvhFile("/nonexistent/file.bvh", {});
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
}

// ---------------------------------------------------------------------------------------------
// Real files from the Debian package assimp-testmodels.

struct HeaderCounts {
  int joints = 0;  // ROOT and JOINT lines
  int end_sites = 0;
  int frames = -1;  // the Frames: value
};

// Counted from the text independently of the reader: by the first word of each line.
HeaderCounts CountHeader(const std::string& text) {
  HeaderCounts c;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    line = absl::StripAsciiWhitespace(line);
    if (absl::StartsWith(line, "ROOT ") || absl::StartsWith(line, "JOINT ")) ++c.joints;
    if (absl::StartsWith(line, "End Site")) ++c.end_sites;
    if (absl::ConsumePrefix(&line, "Frames:")) {
      EXPECT_TRUE(absl::SimpleAtoi(absl::StripAsciiWhitespace(line), &c.frames));
    }
  }
  return c;
}

class BvhRealFileTest : public ::testing::TestWithParam<const char*> {
 protected:
  void SetUp() override {
    path_ = absl::StrCat(kAssimpBvhDir, GetParam());
    absl::StatusOr<std::string> text = ReadFileToString(path_);
    if (!text.ok()) {
      GTEST_SKIP() << path_ << " is missing; install the Debian package assimp-testmodels";
    }
    text_ = *std::move(text);
  }

  // Largest |coordinate| of all positions: the scale of float rounding errors.
  static double MaxAbs(const Frames& p) { return p.cwiseAbs().maxCoeff(); }

  std::string path_;
  std::string text_;
};

TEST_P(BvhRealFileTest, CountsMatchTheHeader) {
  const HeaderCounts counts = CountHeader(text_);
  ASSERT_GT(counts.joints, 0);
  ASSERT_GT(counts.frames, 0);
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<BvhMotion> m = ParseBvh(text_, path_, {});
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(m.ok()) << m.status();
  std::printf("[ timing ] %s: %d frames x %d joints (%zu bytes) parsed in %.1f ms\n", GetParam(),
              m->num_frames, m->num_joints(), text_.size(), ms);
  EXPECT_EQ(m->num_joints(), counts.joints);
  EXPECT_EQ(m->skeleton->num_joints(), counts.joints);
  EXPECT_EQ(m->num_frames, counts.frames);
  EXPECT_EQ(m->positions.rows(), counts.frames);
  EXPECT_EQ(m->positions.cols(), 3 * counts.joints);
  EXPECT_EQ(m->channel_values.rows(), counts.frames);
  EXPECT_GT(m->frame_time, 0.0);
  EXPECT_TRUE(m->positions.allFinite());

  absl::StatusOr<BvhMotion> with_ends = ParseBvh(text_, path_, Options(1.0, true));
  ASSERT_TRUE(with_ends.ok()) << with_ends.status();
  EXPECT_EQ(with_ends->num_joints(), counts.joints + counts.end_sites);
  // The ROOT/JOINT positions are the same with or without end sites.
  int k = 0;
  for (int j = 0; j < with_ends->num_joints(); ++j) {
    if (with_ends->joints[j].end_site) {
      EXPECT_TRUE(absl::EndsWith(with_ends->joints[j].name, "_end"));
      continue;
    }
    EXPECT_EQ(with_ends->positions.middleCols(3 * j, 3), m->positions.middleCols(3 * k, 3));
    ++k;
  }
  EXPECT_EQ(k, counts.joints);
}

TEST_P(BvhRealFileTest, BoneLengthsStayConstant) {
  absl::StatusOr<BvhMotion> m = ParseBvh(text_, path_, Options(1.0, true));
  ASSERT_TRUE(m.ok()) << m.status();
  // These rigs have position channels on the root only, so every bone is rigid and its length
  // is |OFFSET|. FK runs in double; the only error is rounding each coordinate to float, at most
  // 2^-24 * max|coordinate| each, so a length differs by at most about 2 * sqrt(3) * 2^-24 * M
  // (2e-7 M). The tolerance 1e-6 * M is five times that; a wrong rotation order or a dropped
  // parent changes lengths by whole units.
  const double tol = 1e-6 * std::max(1.0, MaxAbs(m->positions));
  bool moves = false;
  for (const auto& [child, parent] : m->skeleton->bones()) {
    const double rest = m->joints[child].offset.norm();
    double worst = 0.0;
    for (int t = 0; t < m->num_frames; ++t) {
      const double len =
          (Position(m->positions, t, child) - Position(m->positions, t, parent)).norm();
      worst = std::max(worst, std::fabs(len - rest));
    }
    EXPECT_LE(worst, tol) << m->joints[child].name << " rest " << rest;
    if (m->num_frames > 1 &&
        (Position(m->positions, 0, child) - Position(m->positions, m->num_frames - 1, child))
                .norm() > 1.0) {
      moves = true;
    }
  }
  EXPECT_TRUE(moves) << "the motion should not be static";
}

TEST_P(BvhRealFileTest, ZeroFrameGivesTheOffsetChain) {
  absl::StatusOr<BvhMotion> m = ParseBvh(text_, path_, Options(1.0, true));
  ASSERT_TRUE(m.ok()) << m.status();
  absl::StatusOr<Frames> p = BvhForwardKinematics(m->joints, Frames::Zero(1, m->num_channels), 1.0);
  ASSERT_TRUE(p.ok()) << p.status();
  // Expected: each joint at its parent plus its OFFSET; position channels (root only here) are
  // zero, and they replace the OFFSET's components.
  std::vector<Eigen::Vector3d> expected(m->num_joints());
  for (int j = 0; j < m->num_joints(); ++j) {
    Eigen::Vector3d t = m->joints[j].offset;
    for (BvhChannel c : m->joints[j].channels) {
      if (c == BvhChannel::kXposition) t.x() = 0;
      if (c == BvhChannel::kYposition) t.y() = 0;
      if (c == BvhChannel::kZposition) t.z() = 0;
    }
    expected[j] = m->joints[j].parent < 0 ? t : expected[m->joints[j].parent] + t;
  }
  // Float rounding of coordinates below ~100: 1e-5 is about 20 ulps.
  for (int j = 0; j < m->num_joints(); ++j) {
    EXPECT_LT((Position(*p, 0, j) - expected[j]).norm(), 1e-5) << m->joints[j].name;
  }
}

// An independent composition of the same conventions: quaternions from Eigen::AngleAxis in the
// listed channel order, world transforms accumulated as Eigen::Isometry3d.
TEST_P(BvhRealFileTest, MatchesQuaternionForwardKinematics) {
  absl::StatusOr<BvhMotion> m = ParseBvh(text_, path_, Options(1.0, true));
  ASSERT_TRUE(m.ok()) << m.status();
  // Both run in double from the same float channel values (the parser from the file's decimals,
  // which differ from those floats by 2^-24 relative: about 1e-5 degrees, moving a joint 100
  // units away by 2e-5). Tolerance 1e-3 units; a wrong order or axis moves joints by whole units.
  absl::StatusOr<Frames> from_floats = BvhForwardKinematics(m->joints, m->channel_values, 1.0);
  ASSERT_TRUE(from_floats.ok()) << from_floats.status();
  EXPECT_LE((*from_floats - m->positions).cwiseAbs().maxCoeff(), 1e-3);
  const Eigen::Vector3d axes[3] = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                   Eigen::Vector3d::UnitZ()};
  double worst = 0.0;
  std::vector<Eigen::Isometry3d> world(m->num_joints());
  for (int t = 0; t < m->num_frames; t += 7) {
    for (int j = 0; j < m->num_joints(); ++j) {
      const BvhJoint& joint = m->joints[j];
      Eigen::Vector3d translation = joint.offset;
      Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
      for (size_t k = 0; k < joint.channels.size(); ++k) {
        const double v = m->channel_values(t, joint.first_channel + static_cast<int>(k));
        const int c = static_cast<int>(joint.channels[k]);
        if (c < 3) {
          translation[c] = v;
        } else {
          q = q * Eigen::Quaterniond(Eigen::AngleAxisd(v * M_PI / 180.0, axes[c - 3]));
        }
      }
      Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
      local.translate(translation).rotate(q);
      world[j] = joint.parent < 0 ? local : world[joint.parent] * local;
      worst = std::max(worst, (world[j].translation() - Position(*from_floats, t, j)).norm());
    }
  }
  // Same float inputs; only double rounding and the final float conversion differ.
  EXPECT_LE(worst, 1e-6 * std::max(1.0, MaxAbs(m->positions)));
}

// A plausibility check of the whole chain on real captures (Y up): the head is above both feet.
TEST_P(BvhRealFileTest, HeadIsAboveTheFeet) {
  absl::StatusOr<BvhMotion> m = ParseBvh(text_, path_, {});
  ASSERT_TRUE(m.ok()) << m.status();
  const Skeleton& s = *m->skeleton;
  const int head = s.JointIndex("Head");
  int left = s.JointIndex("LeftFoot"), right = s.JointIndex("RightFoot");
  if (left < 0) left = s.JointIndex("LeftAnkle"), right = s.JointIndex("RightAnkle");
  ASSERT_GE(head, 0);
  ASSERT_GE(left, 0);
  ASSERT_GE(right, 0);
  for (int t = 0; t < m->num_frames; ++t) {
    const float y = m->positions(t, 3 * head + 1);
    ASSERT_GT(y, m->positions(t, 3 * left + 1)) << "frame " << t;
    ASSERT_GT(y, m->positions(t, 3 * right + 1)) << "frame " << t;
  }
}

TEST_P(BvhRealFileTest, ScaleScalesPositions) {
  absl::StatusOr<BvhMotion> unit = ParseBvh(text_, path_, {});
  absl::StatusOr<BvhMotion> cm = ParseBvh(text_, path_, Options(0.01, false));
  ASSERT_TRUE(unit.ok() && cm.ok());
  // Both are float roundings of the same double values (times 0.01): relative error 2^-24 each.
  const double tol = 1e-6 * MaxAbs(unit->positions);
  const Frames diff = cm->positions * 100.0f - unit->positions;
  EXPECT_LE(diff.cwiseAbs().maxCoeff(), tol * 2);
  EXPECT_EQ(cm->channel_values, unit->channel_values);
}

TEST_P(BvhRealFileTest, SkeletonFileAndTwoPersonSequence) {
  absl::StatusOr<BvhMotion> m = ReadBvhFile(path_, Options(0.01, false));
  ASSERT_TRUE(m.ok()) << m.status();
  char dir[] = "/tmp/bvh_reader_test_XXXXXX";
  ASSERT_NE(mkdtemp(dir), nullptr);
  const std::string file = absl::StrCat(dir, "/rig.txt");
  ASSERT_TRUE(WriteBvhSkeletonFile(*m, file).ok());
  absl::StatusOr<Skeleton> s = ReadSkeletonFile(file);
  std::remove(file.c_str());
  rmdir(dir);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->joint_names(), m->skeleton->joint_names());
  EXPECT_EQ(s->parents(), m->skeleton->parents());

  // The file as leader and follower: a consistent two-person sequence.
  absl::StatusOr<MotionSequence> seq = MakeTwoPersonSequence(*m, *m, GetParam());
  ASSERT_TRUE(seq.ok()) << seq.status();
  EXPECT_EQ(seq->num_frames(), m->num_frames);
  EXPECT_EQ(seq->num_joints(), m->num_joints());
  // Tolerance: the same double division both ways: equal to rounding
  EXPECT_NEAR(seq->fps, 1.0 / m->frame_time, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(BvhAssimp, BvhRealFileTest,
                         ::testing::Values("01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"),
                         [](const ::testing::TestParamInfo<const char*>& info) {
                           std::string name = info.param;
                           std::replace_if(
                               name.begin(), name.end(), [](char c) { return !std::isalnum(c); },
                               '_');
                           return name;
                         });

TEST(BvhRealFilesTest, CmuTakesShareASkeletonButNotALength) {
  absl::StatusOr<BvhMotion> a = ReadBvhFile(absl::StrCat(kAssimpBvhDir, "01_01.bvh"), {});
  absl::StatusOr<BvhMotion> b = ReadBvhFile(absl::StrCat(kAssimpBvhDir, "01_03.bvh"), {});
  absl::StatusOr<BvhMotion> boxing =
      ReadBvhFile(absl::StrCat(kAssimpBvhDir, "Boxing_Toes.bvh"), {});
  if (!a.ok() || !b.ok() || !boxing.ok()) {
    GTEST_SKIP() << "assimp BVH files missing; install the Debian package assimp-testmodels";
  }
  absl::StatusOr<MotionSequence> seq = MakeTwoPersonSequence(*a, *b, "ab");
  ASSERT_FALSE(seq.ok());  // 2752 vs 4511 frames
  EXPECT_TRUE(absl::StrContains(seq.status().message(), "frames")) << seq.status();
  seq = MakeTwoPersonSequence(*a, *b, "ab", Trim());
  ASSERT_TRUE(seq.ok()) << seq.status();
  EXPECT_EQ(seq->num_frames(), 2752);
  EXPECT_FALSE(MakeTwoPersonSequence(*a, *boxing, "x", Trim()).ok());
}

}  // namespace
}  // namespace mixmatch
