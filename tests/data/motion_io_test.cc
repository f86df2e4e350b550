// Motion file formats (model/data/motion_io.h): round trips of every writable format, one and
// two persons, BVH input, and errors that name the file and line.
#include "model/data/motion_io.h"

#include <string>

#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "model/data/sbu_reader.h"
#include "model/data/synthetic.h"
#include "model/util/file.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

MotionClip SyntheticClip(bool two) {
  SyntheticOptions so;
  so.sequences_per_class = 1;
  so.num_classes = 1;
  so.min_frames = so.max_frames = 7;
  const MotionSequence seq = GenerateSyntheticInteractions(so)[0];
  MotionClip c;
  c.joint_names = seq.skeleton->joint_names();
  c.parents = seq.skeleton->parents();
  c.fps = 15;
  c.leader = seq.leader_frames();
  if (two) c.follower = seq.follower_frames();
  return c;
}

// Text formats print 9 significant digits; SBU text goes through the raw-unit map and back, so
// compare to 1e-5 m (float rounding of values around 1-3 m, twice).
void ExpectNear(const Frames& a, const Frames& b) {
  ASSERT_EQ(a.rows(), b.rows());
  ASSERT_EQ(a.cols(), b.cols());
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(MotionIo, RoundTripsEveryWritableFormat) {
  for (const MotionFormat f : {MotionFormat::kSbuText, MotionFormat::kCsv, MotionFormat::kJson}) {
    for (const bool two : {false, true}) {
      SCOPED_TRACE(std::string(MotionFormatName(f)) + (two ? " two persons" : " one person"));
      const MotionClip c = SyntheticClip(two);
      auto text = FormatMotion(c, f);
      ASSERT_TRUE(text.ok()) << text.status();
      MotionReadOptions ro;
      ro.sbu_leader = 0;  // written as person A
      auto back = ParseMotion(*text, "clip", f, ro);
      ASSERT_TRUE(back.ok()) << back.status();
      ExpectNear(back->leader, c.leader);
      EXPECT_EQ(back->has_follower(), two);
      if (two) ExpectNear(back->follower, c.follower);
      EXPECT_EQ(back->joint_names, c.joint_names);
      EXPECT_EQ(back->fps, 15);
      if (f != MotionFormat::kCsv) {
        EXPECT_EQ(back->parents, c.parents);
      }
    }
  }
}

// A clip of unknown rate (fps 0) is written without one and reads back as unknown (a JSON file
// without "fps" once came back written as "fps": 0, which the reader refuses; motion_fuzz).
TEST(MotionIo, UnknownRateRoundTrips) {
  MotionClip c = SyntheticClip(false);
  c.fps = 0;
  for (const MotionFormat f : {MotionFormat::kSbuText, MotionFormat::kJson}) {
    SCOPED_TRACE(MotionFormatName(f));
    auto text = FormatMotion(c, f);
    ASSERT_TRUE(text.ok()) << text.status();
    MotionReadOptions ro;
    ro.sbu_leader = 0;
    auto back = ParseMotion(*text, "clip", f, ro);
    ASSERT_TRUE(back.ok()) << back.status() << "\n" << *text;
    ExpectNear(back->leader, c.leader);
  }
}

TEST(MotionIo, FilesByExtension) {
  const std::string dir = testing::TempDir("motion_io");
  const MotionClip c = SyntheticClip(true);
  for (const char* name : {"a.txt", "a.CSV", "a.json"}) {
    const std::string path = dir + "/" + name;
    ASSERT_TRUE(WriteMotionFile(path, c).ok()) << name;
    MotionReadOptions ro;
    ro.sbu_leader = 0;
    auto back = ReadMotionFile(path, ro);
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectNear(back->follower, c.follower);
  }
  EXPECT_EQ(WriteMotionFile(dir + "/a.bvh", c).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadMotionFile(dir + "/a.xyz").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadMotionFile(dir + "/missing.json").status().code(), absl::StatusCode::kNotFound);
}

TEST(MotionIo, CsvAcceptsAnyJointOrderAndTheIssueHeader) {
  const std::string csv =
      "# fps 90\n"
      "frame,joint,x,y,z\n"
      "0,a,1,2,3\n0,b,4,5,6\n"
      "1,b,40,50,60\n1,a,10,20,30\n";
  auto c = ParseMotion(csv, "m.csv", MotionFormat::kCsv);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->fps, 90);
  EXPECT_EQ(c->joint_names, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(c->leader(1, 0), 10);
  EXPECT_EQ(c->leader(1, 3), 40);
  EXPECT_FALSE(c->has_follower());
}

TEST(MotionIo, ErrorsNameFileAndLine) {
  struct Case {
    MotionFormat format;
    std::string text;
    std::string want;  // substring of the message
  };
  const std::vector<Case> cases = {
      {MotionFormat::kCsv, "frame,joint,x,y,z\n0,a,1,2,3\n0,b,1,x,3\n", "m:3: y \"x\""},
      {MotionFormat::kCsv, "frame,joint,x,y,z\n0,a,1,2,3\n0,b,1,2,3\n1,a,1,2,3\n2,a,1,2,3\n",
       "m:5: frame 1 has 1 of 2 joints"},
      {MotionFormat::kCsv, "frame,joint,x,y,z\n0,a,1,2,3\n2,a,1,2,3\n",
       "m:3: frame 2 does not follow"},
      {MotionFormat::kCsv, "frame,joint,x,y,z\n0,a,1,2,3\n1,c,1,2,3\n",
       "m:3: joint \"c\" is not in frame 0"},
      {MotionFormat::kCsv, "frame,x,y\n", "m:1: expected the header"},
      {MotionFormat::kCsv, "frame,person,joint,x,y,z\n0,other,a,1,2,3\n", "m:2: person \"other\""},
      {MotionFormat::kSbuText, "1,2,3\n", "m:1: expected 46 (one person) or 91"},
      {MotionFormat::kJson, "{\"leader\": [[1, 2, 3],\n [1, 2, oops]]}", "m:2: json:"},
      {MotionFormat::kJson, "{\"leader\": [[1, 2, 3], [1, \"2\", 3]]}", "m: leader[1][1]"},
      {MotionFormat::kJson, "{\"leader\": [[1, 2, 3]], \"follower\": [[1, 2]]}", "m: follower[0]"},
      {MotionFormat::kJson, "{\"leader\": [[1, 2, 3]], \"units\": \"feet\"}", "m: units"},
      {MotionFormat::kBvh, "HIERARCHY\nROOT a\n{\n OFFSET 0 0\n}\n", "m:4"},
  };
  for (const Case& c : cases) {
    auto r = ParseMotion(c.text, "m", c.format);
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_TRUE(absl::StrContains(r.status().message(), c.want))
        << "want \"" << c.want << "\" in: " << r.status().message();
  }
  // An SBU line with a bad field: the field number and the line.
  std::string good = "1";
  for (int i = 0; i < 45; ++i) good += ",0.5";
  std::string bad = "2";
  for (int i = 0; i < 45; ++i) bad += i == 7 ? ",nan" : ",0.5";
  auto r = ParseMotion(good + "\n" + bad + "\n", "s.txt", MotionFormat::kSbuText);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(absl::StrContains(r.status().message(), "s.txt:2: field 9")) << r.status();
}

TEST(MotionIo, ReadsBvhAsLeader) {
  const std::string bvh =
      "HIERARCHY\nROOT hip\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
      " JOINT head\n {\n  OFFSET 0 50 0\n  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\n"
      "MOTION\nFrames: 2\nFrame Time: 0.01\n0 100 0\n10 100 0\n";
  MotionReadOptions ro;
  ro.bvh_scale = 0.01;  // centimetres
  auto c = ParseMotion(bvh, "b.bvh", MotionFormat::kBvh, ro);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->joint_names, (std::vector<std::string>{"hip", "head"}));
  // Tolerance: Frame Time 0.01 parsed as double: 100 to rounding
  EXPECT_NEAR(c->fps, 100, 1e-9);
  EXPECT_NEAR(c->leader(1, 0), 0.1f, 1e-6);  // hip x at frame 1
  EXPECT_NEAR(c->leader(0, 4), 1.5f, 1e-6);  // head y
}

TEST(MotionIo, RealSbuFileOneAndTwoPersons) {
  MIXMATCH_REQUIRE_SBU();
  const std::string path = testing::SbuDir() + "/s01s02/04/001/skeleton_pos.txt";
  auto text = ReadFileToString(path);
  ASSERT_TRUE(text.ok());
  auto seq = ParseSbuSequence(*text, path, "s01s02/04/001", Units::kMetres);
  ASSERT_TRUE(seq.ok()) << seq.status();
  auto clip = ReadMotionFile(path);  // the leader rule, as the data set reader applies it
  ASSERT_TRUE(clip.ok()) << clip.status();
  ExpectNear(clip->leader, seq->leader_frames());
  ExpectNear(clip->follower, seq->follower_frames());
}

}  // namespace
}  // namespace mixmatch

namespace mixmatch {
namespace {

// Frame rates and frame numbers from files are range-checked (a leader at 1e-6 fps used to
// make `mixmatch generate` allocate billions of resampled frames; a frame index at INT_MAX was
// followed by INT_MIN under signed overflow).
TEST(MotionIo, FrameRatesAndIndicesAreRangeChecked) {
  const std::string joints = "0,HEAD,0,1,0\n0,NECK,0,1,0\n";
  for (const char* fps : {"0.000001", "1e-300", "20000", "0"}) {
    auto r = ParseMotion(std::string("# fps ") + fps + "\nframe,joint,x,y,z\n" + joints, "f.csv",
                         MotionFormat::kCsv);
    ASSERT_FALSE(r.ok()) << fps;
    EXPECT_NE(r.status().message().find("f.csv:1: \"# fps\" needs a number in [0.1, 10000]"),
              std::string::npos)
        << r.status();
  }
  auto j = ParseMotion("{\"fps\": 1e-300, \"joints\": [\"A\"], \"leader\": [[1, 2, 3]]}", "m.json",
                       MotionFormat::kJson);
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("fps: must be a number in [0.1, 10000]"), std::string::npos)
      << j.status();
  auto b = ParseMotion(
      "HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
      "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 1\nFrame Time: 1e30\n0 0 0\n",
      "slow.bvh", MotionFormat::kBvh);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("slow.bvh: Frame Time"), std::string::npos) << b.status();
  // SBU text: frame 2147483647 then -2147483648 do not follow each other.
  std::string row;
  for (int i = 0; i < 45; ++i) row += ",0.5";
  auto s = ParseMotion("2147483647" + row + "\n-2147483648" + row + "\n", "big.txt",
                       MotionFormat::kSbuText);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(
      s.status().message().find("big.txt:2: frame index -2147483648 does not follow 2147483647"),
      std::string::npos)
      << s.status();
  auto c = ParseMotion("frame,joint,x,y,z\n2147483647,HEAD,0,1,0\n-2147483648,HEAD,0,1,0\n",
                       "big.csv", MotionFormat::kCsv);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(
      c.status().message().find("big.csv:3: frame -2147483648 does not follow frame 2147483647"),
      std::string::npos)
      << c.status();
  std::string two;
  for (int i = 0; i < 90; ++i) two += ",0.5";
  auto q = ParseSbuSequence("2147483647" + two + "\n-2147483648" + two + "\n",
                            "big/skeleton_pos.txt", "s01s02/03/001", Units::kSbuRaw);
  ASSERT_FALSE(q.ok());
  EXPECT_NE(q.status().message().find("does not follow 2147483647"), std::string::npos)
      << q.status();
}

}  // namespace
}  // namespace mixmatch
