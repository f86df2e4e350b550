#include "model/data/skeleton.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace mixmatch {
namespace {

// 1-based joint ids (as the reference and docs/reference.md write them) of a part.
std::vector<int> OneBased(const BodyPart& part) {
  std::vector<int> ids;
  for (int j : part.joints) ids.push_back(j + 1);
  return ids;
}

void ExpectSameSkeleton(const Skeleton& a, const Skeleton& b) {
  EXPECT_EQ(a.name(), b.name());
  EXPECT_EQ(a.joint_names(), b.joint_names());
  EXPECT_EQ(a.parents(), b.parents());
  EXPECT_EQ(a.bones(), b.bones());
  ASSERT_EQ(a.parts().size(), b.parts().size());
  for (size_t i = 0; i < a.parts().size(); ++i) {
    EXPECT_EQ(a.parts()[i].name, b.parts()[i].name);
    EXPECT_EQ(a.parts()[i].joints, b.parts()[i].joints);
  }
}

// Expects an InvalidArgument whose message starts with "source:line:".
void ExpectParseError(const absl::StatusOr<Skeleton>& s, absl::string_view source, int line,
                      absl::string_view what) {
  ASSERT_FALSE(s.ok()) << "expected an error mentioning " << what;
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << s.status();
  const std::string where = absl::StrCat(source, ":", line, ":");
  EXPECT_TRUE(absl::StartsWith(s.status().message(), where)) << s.status() << " wanted " << where;
  EXPECT_TRUE(absl::StrContains(s.status().message(), what)) << s.status() << " wanted " << what;
}

std::string SkeletonFile(absl::string_view name) {
  return absl::StrCat(MIXMATCH_SOURCE_DIR, "/model/data/skeletons/", name);
}

TEST(SkeletonTest, Sbu15HasFifteenJointsAndFourteenBones) {
  const Skeleton& s = Skeleton::Sbu15();
  EXPECT_EQ(s.name(), "sbu15");
  EXPECT_EQ(s.num_joints(), 15);
  EXPECT_EQ(s.bones().size(), 14u);
  int roots = 0;
  for (int p : s.parents()) roots += p < 0;
  EXPECT_EQ(roots, 1);
  EXPECT_EQ(s.JointIndex("TORSO"), 2);
  EXPECT_EQ(s.parents()[s.JointIndex("TORSO")], -1);
  EXPECT_EQ(s.JointIndex("NOPE"), -1);
  for (const auto& [child, parent] : s.bones()) EXPECT_EQ(s.parents()[child], parent);
}

TEST(SkeletonTest, Sbu15HasTheReferenceSlices) {
  const Skeleton& s = Skeleton::Sbu15();
  ASSERT_EQ(s.parts().size(), 5u);
  EXPECT_EQ(s.parts()[0].name, "left_arm");
  EXPECT_EQ(OneBased(s.parts()[0]), (std::vector<int>{6, 5, 4}));
  EXPECT_EQ(s.parts()[1].name, "right_arm");
  EXPECT_EQ(OneBased(s.parts()[1]), (std::vector<int>{7, 8, 9}));
  EXPECT_EQ(s.parts()[2].name, "left_leg");
  EXPECT_EQ(OneBased(s.parts()[2]), (std::vector<int>{12, 11, 10}));
  EXPECT_EQ(s.parts()[3].name, "right_leg");
  EXPECT_EQ(OneBased(s.parts()[3]), (std::vector<int>{13, 14, 15}));
  EXPECT_EQ(s.parts()[4].name, "trunk");
  EXPECT_EQ(OneBased(s.parts()[4]), (std::vector<int>{1, 2, 3}));
}

TEST(SkeletonTest, Sbu15TextRoundTrips) {
  const Skeleton& s = Skeleton::Sbu15();
  absl::StatusOr<Skeleton> back = ParseSkeletonText(s.ToText(), "sbu15.txt");
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameSkeleton(s, *back);
  EXPECT_EQ(back->ToText(), s.ToText());
}

TEST(SkeletonTest, Sbu15FileMatchesBuiltIn) {
  absl::StatusOr<Skeleton> s = ReadSkeletonFile(SkeletonFile("sbu15.txt"));
  ASSERT_TRUE(s.ok()) << s.status();
  ExpectSameSkeleton(Skeleton::Sbu15(), *s);
}

TEST(SkeletonTest, TwentyJointFileParses) {
  absl::StatusOr<Skeleton> s = ReadSkeletonFile(SkeletonFile("kinect20.txt"));
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->name(), "kinect20");
  EXPECT_EQ(s->num_joints(), 20);
  EXPECT_EQ(s->bones().size(), 19u);
  ASSERT_EQ(s->parts().size(), 5u);
  size_t covered = 0;
  for (const BodyPart& p : s->parts()) covered += p.joints.size();
  EXPECT_EQ(covered, 20u);  // the five streams cover every joint once
  EXPECT_EQ(s->parents()[s->JointIndex("HAND_LEFT")], s->JointIndex("WRIST_LEFT"));
  absl::StatusOr<Skeleton> back = ParseSkeletonText(s->ToText(), "kinect20");
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameSkeleton(*s, *back);
}

TEST(SkeletonTest, ParsesCommentsBlankLinesAndWhitespace) {
  absl::StatusOr<Skeleton> s = ParseSkeletonText(
      "# a comment\n\n  name   tiny  # trailing\r\n"
      "joint root -\n\tjoint a root\njoint b a\npart limb b a\n",
      "tiny.txt");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->name(), "tiny");
  EXPECT_EQ(s->joint_names(), (std::vector<std::string>{"root", "a", "b"}));
  EXPECT_EQ(s->parents(), (std::vector<int>{-1, 0, 1}));
  ASSERT_EQ(s->parts().size(), 1u);
  EXPECT_EQ(s->parts()[0].joints, (std::vector<int>{2, 1}));
}

TEST(SkeletonTest, ParseErrorsNameFileAndLine) {
  ExpectParseError(ParseSkeletonText("joint r -\nbone a r\n", "s.txt"), "s.txt", 2,
                   "unknown keyword");
  ExpectParseError(ParseSkeletonText("joint r -\njoint a r\njoint b x\n", "s.txt"), "s.txt", 3,
                   "x");
  ExpectParseError(ParseSkeletonText("joint r -\njoint a r\npart p a zz\n", "s.txt"), "s.txt", 3,
                   "unknown joint zz");
  ExpectParseError(ParseSkeletonText("joint r -\njoint a r\n\njoint a r\n", "s.txt"), "s.txt", 4,
                   "duplicate joint a");
  ExpectParseError(ParseSkeletonText("joint r -\njoint a r\njoint q -\n", "s.txt"), "s.txt", 3,
                   "root");
  ExpectParseError(ParseSkeletonText("joint r -\njoint a\n", "s.txt"), "s.txt", 2,
                   "expected: joint NAME PARENT");
  ExpectParseError(ParseSkeletonText("name\njoint r -\n", "s.txt"), "s.txt", 1, "name NAME");
  ExpectParseError(ParseSkeletonText("joint r -\npart p\n", "s.txt"), "s.txt", 2,
                   "part NAME JOINT");
  ExpectParseError(ParseSkeletonText("# nothing\n# more", "s.txt"), "s.txt", 2, "no joints");
}

// Parents may be declared after their children (Sbu15's own order does this), so a cycle can be
// written down; it is reported at a line of the cycle.
TEST(SkeletonTest, TextCycleIsAParseError) {
  ExpectParseError(ParseSkeletonText("joint r -\njoint a b\njoint b a\n", "s.txt"), "s.txt", 2,
                   "cycle");
}

// The parser and Create are linear in the joints: a 200,000-joint chain, children declared
// before their parents (the deepest walk for the cycle check), parses in well under a second.
// The quadratic versions (a scan per joint for duplicates, parents and cycles) took 6.8 s for
// 40,000 joints, so this test would run for minutes and hit ctest's timeout.
TEST(SkeletonTest, ParsingIsLinearInTheJoints) {
  constexpr int kJoints = 200000;
  std::string text;
  for (int j = kJoints - 1; j >= 0; --j) {
    absl::StrAppend(&text, "joint j", j, " ", j == 0 ? std::string("-") : absl::StrCat("j", j - 1),
                    "\n");
  }
  absl::StatusOr<Skeleton> s = ParseSkeletonText(text, "chain.txt");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->num_joints(), kJoints);
  EXPECT_EQ(s->parents()[0], 1);  // j199999's parent j199998 is listed second
  // A cycle closed at the far end of the chain is still found.
  absl::StrAppend(&text, "joint x j", kJoints - 1, "\n");
  text.replace(text.rfind("joint j0 -"), 10, "joint j0 x");
  ExpectParseError(ParseSkeletonText(text, "chain.txt"), "chain.txt", 1, "cycle");
}

TEST(SkeletonTest, CreateRejectsCyclesAndBadInput) {
  absl::StatusOr<Skeleton> s = Skeleton::Create("c", {"a", "b", "c"}, {-1, 2, 1}, {});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(s.status().message(), "cycle")) << s.status();

  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {1, 0}, {}).ok());             // no root
  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {-1, 1}, {}).ok());            // self parent
  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {-1, 5}, {}).ok());            // out of range
  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {-1}, {}).ok());               // count mismatch
  EXPECT_FALSE(Skeleton::Create("c", {"a", "a"}, {-1, 0}, {}).ok());            // duplicate
  EXPECT_FALSE(Skeleton::Create("c", {}, {}, {}).ok());                         // empty
  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {-1, 0}, {{"p", {}}}).ok());   // empty part
  EXPECT_FALSE(Skeleton::Create("c", {"a", "b"}, {-1, 0}, {{"p", {2}}}).ok());  // bad joint

  absl::StatusOr<Skeleton> ok = Skeleton::Create("c", {"a", "b"}, {-1, 0}, {{"p", {1, 0}}});
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->bones(), (std::vector<std::pair<int, int>>{{1, 0}}));
}

TEST(SkeletonTest, ReadMissingFileIsNotFound) {
  absl::StatusOr<Skeleton> s = ReadSkeletonFile("/nonexistent/skeleton.txt");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace mixmatch
