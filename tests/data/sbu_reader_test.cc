#include "model/data/sbu_reader.h"

#include <filesystem>
#include <fstream>

#include "gtest/gtest.h"
#include "model/data/leader.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

using ::mixmatch::testing::SbuDir;
using ::mixmatch::testing::TempDir;

// A valid line with frame index `frame`: person A at x = 0.3, person B at x = 0.7.
std::string Line(int frame, float a = 0.3f, float b = 0.7f) {
  std::string s = std::to_string(frame);
  for (int p = 0; p < 2; ++p) {
    for (int j = 0; j < 15; ++j) {
      s += "," + std::to_string(p == 0 ? a : b) + ",0.5,1.5";
    }
  }
  return s + "\n";
}

std::string StatusText(const absl::Status& s) { return std::string(s.message()); }

TEST(SbuReader, ParsesValidText) {
  absl::StatusOr<MotionSequence> seq =
      ParseSbuSequence(Line(350) + Line(351) + Line(352), "f.txt", "s01s02/03/001", Units::kSbuRaw);
  ASSERT_TRUE(seq.ok()) << seq.status();
  EXPECT_EQ(seq->num_frames(), 3);
  EXPECT_EQ(seq->num_joints(), 15);
  EXPECT_EQ(seq->class_id, 3);
  EXPECT_EQ(seq->subject_a, 1);
  EXPECT_EQ(seq->subject_b, 2);
  EXPECT_EQ(seq->take, 1);
  EXPECT_EQ(seq->frame_indices, (std::vector<int>{350, 351, 352}));
  EXPECT_FLOAT_EQ(seq->persons[0](0, 0), 0.3f);
  EXPECT_FLOAT_EQ(seq->persons[1](2, 44), 1.5f);
}

struct BadCase {
  const char* name;
  std::string text;
  int line;
  const char* needle;
};

TEST(SbuReader, EveryParseErrorNamesFileAndLine) {
  std::string truncated = Line(2);
  truncated = truncated.substr(0, truncated.size() / 2) + "\n";  // cut mid-line
  std::string trailing_comma = Line(2);
  trailing_comma.insert(trailing_comma.size() - 1, ",");
  std::string nan_line = Line(2);
  nan_line.replace(nan_line.find(",0.5"), 4, ",nan");
  std::string inf_line = Line(2);
  inf_line.replace(inf_line.find(",0.5"), 4, ",inf");
  std::string word = Line(2);
  word.replace(word.find(",0.5"), 4, ",abc");
  std::string empty_field = Line(2);
  empty_field.replace(empty_field.find(",0.5"), 4, ",");
  const std::vector<BadCase> cases = {
      {"truncated", Line(1) + truncated, 2, "columns"},
      {"extra column", Line(1) + trailing_comma, 2, "found 92"},
      {"empty field", Line(1) + empty_field, 2, "not a number"},
      {"nan", Line(1) + nan_line, 2, "non-finite"},
      {"inf", Line(1) + Line(2) + inf_line.replace(0, 1, "3"), 3, "non-finite"},
      {"word", Line(1) + word, 2, "not a number"},
      {"gap in frames", Line(1) + Line(3), 2, "does not follow"},
      {"bad frame index", Line(1) + "x" + Line(2).substr(1), 2, "not an integer"},
      {"too few columns", "1,2,3\n", 1, "columns"},
      {"empty", "\n\n", 2, "no frames"},
  };
  for (const BadCase& c : cases) {
    absl::StatusOr<MotionSequence> seq =
        ParseSbuSequence(c.text, "dir/file.txt", "s01s02/03/001", Units::kMetres);
    ASSERT_FALSE(seq.ok()) << c.name;
    EXPECT_EQ(seq.status().code(), absl::StatusCode::kInvalidArgument) << c.name;
    const std::string msg = StatusText(seq.status());
    EXPECT_NE(msg.find("dir/file.txt:" + std::to_string(c.line) + ":"), std::string::npos)
        << c.name << ": " << msg;
    EXPECT_NE(msg.find(c.needle), std::string::npos) << c.name << ": " << msg;
  }
}

TEST(SbuReader, RejectsUnknownFolders) {
  for (const char* id : {"s01s02/09/001", "s01s01/03/001", "s08s02/03/001", "x01s02/03/001",
                         "s01s02/3/001", "s01s02/03"}) {
    absl::StatusOr<MotionSequence> seq = ParseSbuSequence(Line(1), "f.txt", id, Units::kMetres);
    ASSERT_FALSE(seq.ok()) << id;
    EXPECT_NE(StatusText(seq.status()).find("f.txt"), std::string::npos) << seq.status();
  }
}

TEST(SbuReader, DataSetErrors) {
  EXPECT_EQ(ReadSbuDataset("/nonexistent/sbu", {}).status().code(), absl::StatusCode::kNotFound);
  // A take folder without its file.
  const std::string root = TempDir("sbu_missing");
  std::filesystem::create_directories(root + "/s01s02/03/001");
  absl::StatusOr<SbuDataset> data = ReadSbuDataset(root, {});
  ASSERT_FALSE(data.ok());
  EXPECT_EQ(data.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(StatusText(data.status()).find("s01s02/03/001/skeleton_pos.txt"), std::string::npos);
  // A malformed file inside a tree: the error names that file and line.
  std::ofstream(root + "/s01s02/03/001/skeleton_pos.txt") << Line(1) << "1,2\n";
  data = ReadSbuDataset(root, {});
  ASSERT_FALSE(data.ok());
  EXPECT_NE(StatusText(data.status()).find("s01s02/03/001/skeleton_pos.txt:2:"), std::string::npos)
      << data.status();
  // An unknown class folder.
  std::filesystem::create_directories(root + "/s01s02/11/001");
  std::filesystem::remove_all(root + "/s01s02/03");
  data = ReadSbuDataset(root, {});
  ASSERT_FALSE(data.ok());
  EXPECT_NE(StatusText(data.status()).find("class"), std::string::npos) << data.status();
  std::filesystem::remove_all(root);
}

TEST(SbuReader, UnitsMapAndRoundTrip) {
  Frames raw(1, 3);
  raw << 0.5f, 0.5f, 1.0f;  // image centre, z = 1 unit
  Frames m = raw;
  SbuRawToMetres(&m);
  // X = 1280 - 2560 x mm, Y = 960 - 1920 y mm, Z = z * 10000 / 7.8125 mm.
  EXPECT_NEAR(m(0, 0), 0.0f, 1e-6);
  EXPECT_NEAR(m(0, 1), 0.0f, 1e-6);
  EXPECT_NEAR(m(0, 2), 1.28f, 1e-6);
  Frames r = Frames::Random(20, 45).array().abs();
  Frames back = r;
  SbuRawToMetres(&back);
  SbuMetresToRaw(&back);
  // float32 rounding through one affine map and back: a few ulps of values <= 2.56.
  EXPECT_LT((back - r).cwiseAbs().maxCoeff(), 2e-6f);
}

TEST(SbuReader, RealDataCounts) {
  MIXMATCH_REQUIRE_SBU();
  absl::StatusOr<SbuDataset> data = ReadSbuDataset(SbuDir(), {});
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_EQ(data->sequences.size(), 282u);
  int frames = 0;
  std::map<int, int> per_class;
  for (const MotionSequence& s : data->sequences) {
    frames += s.num_frames();
    ++per_class[s.class_id];
    EXPECT_GE(s.num_frames(), 10);
    EXPECT_LE(s.num_frames(), 46);
  }
  EXPECT_EQ(frames, 6822);
  const std::map<int, int> expected = {{1, 42}, {2, 43}, {3, 40}, {4, 41},
                                       {5, 18}, {6, 21}, {7, 39}, {8, 38}};
  EXPECT_EQ(per_class, expected);

  SbuOptions paper;
  paper.classes = SbuPaperClasses();
  absl::StatusOr<SbuDataset> six = ReadSbuDataset(SbuDir(), paper);
  ASSERT_TRUE(six.ok()) << six.status();
  EXPECT_EQ(six->sequences.size(), 197u);
  // Every sequence's leader is reported once per class.
  int reported = 0;
  for (const auto& [cls, c] : six->leader_report.per_class) reported += c.person_a + c.person_b;
  EXPECT_EQ(reported, 197);
}

TEST(SbuReader, RawAndMetresAgree) {
  MIXMATCH_REQUIRE_SBU();
  SbuOptions raw_opt;
  raw_opt.units = Units::kSbuRaw;
  raw_opt.classes = {3};
  absl::StatusOr<SbuDataset> raw = ReadSbuDataset(SbuDir(), raw_opt);
  raw_opt.units = Units::kMetres;
  absl::StatusOr<SbuDataset> metres = ReadSbuDataset(SbuDir(), raw_opt);
  ASSERT_TRUE(raw.ok() && metres.ok());
  for (size_t i = 0; i < raw->sequences.size(); ++i) {
    MotionSequence m = metres->sequences[i];
    ConvertSbuUnits(&m, Units::kSbuRaw);
    EXPECT_EQ(m.leader, raw->sequences[i].leader);
    for (int p = 0; p < 2; ++p) {
      EXPECT_LT((m.persons[p] - raw->sequences[i].persons[p]).cwiseAbs().maxCoeff(), 4e-6f);
    }
  }
}

TEST(SbuReader, LeaderOverridesAndRoleSwap) {
  MIXMATCH_REQUIRE_SBU();
  SbuOptions opt;
  opt.classes = {3, 5, 6};
  absl::StatusOr<SbuDataset> base = ReadSbuDataset(SbuDir(), opt);
  ASSERT_TRUE(base.ok());
  const MotionSequence& first = base->sequences[0];
  const std::string dir = TempDir("overrides");
  const std::string file = dir + "/leaders.txt";
  std::ofstream(file) << "# flip the first one\n"
                      << first.id << (first.leader == 0 ? " B\n" : " A\n");
  opt.leader_overrides = file;
  absl::StatusOr<SbuDataset> over = ReadSbuDataset(SbuDir(), opt);
  ASSERT_TRUE(over.ok()) << over.status();
  EXPECT_EQ(over->sequences[0].leader, 1 - first.leader);
  EXPECT_EQ(over->leader_report.per_class.at(first.class_id).overridden, 1);

  std::ofstream(file) << "s01s02/03/999 A\n";
  absl::StatusOr<SbuDataset> unknown = ReadSbuDataset(SbuDir(), opt);
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(StatusText(unknown.status()).find("s01s02/03/999"), std::string::npos);
  std::ofstream(file) << "s01s02/03/001 A\ns01s02/03/001 C\n";
  unknown = ReadSbuDataset(SbuDir(), opt);
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(StatusText(unknown.status()).find("leaders.txt:2:"), std::string::npos);

  opt.leader_overrides.clear();
  opt.add_role_swapped = true;
  absl::StatusOr<SbuDataset> swapped = ReadSbuDataset(SbuDir(), opt);
  ASSERT_TRUE(swapped.ok());
  // 18 shaking hands + 21 hugging copies; kicking is not symmetric.
  ASSERT_EQ(swapped->sequences.size(), base->sequences.size() + 18 + 21);
  for (size_t i = base->sequences.size(); i < swapped->sequences.size(); ++i) {
    const MotionSequence& s = swapped->sequences[i];
    EXPECT_TRUE(s.role_swapped);
    EXPECT_NE(s.class_id, 3);
    const std::string original = s.id.substr(0, s.id.find('#'));
    for (const MotionSequence& o : base->sequences) {
      if (o.id != original) continue;
      EXPECT_EQ(s.leader, 1 - o.leader);
      EXPECT_EQ(s.follower_frames(), o.leader_frames());
    }
  }
  std::filesystem::remove_all(dir);
}

TEST(Leader, MovesMostInFirstHalf) {
  // Person B raises its coordinates early; person A moves only in the second half.
  MotionSequence seq;
  seq.persons[0] = Frames::Zero(10, 45);
  seq.persons[1] = Frames::Zero(10, 45);
  for (int t = 0; t < 10; ++t) {
    seq.persons[1].row(t).setConstant(0.01f * std::min(t, 4));
    seq.persons[0].row(t).setConstant(t >= 6 ? 0.02f * (t - 5) : 0.0f);
  }
  EXPECT_EQ(ChooseLeader(seq), 1);
  std::swap(seq.persons[0], seq.persons[1]);
  EXPECT_EQ(ChooseLeader(seq), 0);
  // Ties go to person A.
  seq.persons[1] = seq.persons[0];
  EXPECT_EQ(ChooseLeader(seq), 0);
}

}  // namespace
}  // namespace mixmatch
