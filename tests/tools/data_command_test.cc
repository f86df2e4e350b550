// End-to-end checks of `mixmatch-train data` through the real binary.
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "gtest/gtest.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

// Runs a shell command; returns stdout and sets *code to the exit status.
std::string RunCommand(const std::string& cmd, int* code) {
  std::string out;
  FILE* p = popen((cmd + " 2>/dev/null").c_str(), "r");
  if (p == nullptr) return out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int status = pclose(p);
  *code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

const std::string kBin = MIXMATCH_TRAIN_BIN;

TEST(DataCommand, StatsJsonReportsRealCounts) {
  MIXMATCH_REQUIRE_SBU();
  int code = -1;
  const std::string out = RunCommand(kBin + " data stats --json --sbu " + testing::SbuDir(), &code);
  ASSERT_EQ(code, 0);
  absl::StatusOr<Json> j = Json::Parse(out);
  ASSERT_TRUE(j.ok()) << j.status() << "\n" << out;
  EXPECT_EQ(j->find("sequences")->as_number(), 282);
  EXPECT_EQ(j->find("frames")->as_number(), 6822);
  const Json* paper = j->find("paper_classes");
  ASSERT_NE(paper, nullptr);
  EXPECT_EQ(paper->find("sequences")->as_number(), 197);
  const std::vector<int> expected = {40, 41, 18, 21, 39, 38};
  const Json* per = paper->find("per_class_sequences");
  ASSERT_EQ(per->items().size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(per->items()[i].as_number(), expected[i]);
  EXPECT_NE(j->find("leader_choice")->find("kicking"), nullptr);
  // The sequences a heading cannot normalise: the reference's frame-0 hip line turns the two
  // swapped-label sequences around; the robust heading does not.
  const Json* bad = j->find("cannot_normalise");
  ASSERT_NE(bad, nullptr);
  auto has = [](const Json* list, const std::string& id) {
    for (const Json& e : list->items()) {
      if (e.as_string().rfind(id, 0) == 0) return true;
    }
    return false;
  };
  EXPECT_TRUE(has(bad->find("reference"), "s06s03/05/001"));
  EXPECT_TRUE(has(bad->find("reference"), "s02s03/04/001"));
  EXPECT_FALSE(has(bad->find("robust"), "s06s03/05/001"));
  EXPECT_FALSE(has(bad->find("robust"), "s02s03/04/001"));
  EXPECT_LT(bad->find("robust")->items().size(), bad->find("reference")->items().size());
}

TEST(DataCommand, ExportCsvAndJson) {
  MIXMATCH_REQUIRE_SBU();
  int code = -1;
  const std::string csv =
      RunCommand(kBin + " data export --sbu " + testing::SbuDir() + " --id s01s02/03/001", &code);
  ASSERT_EQ(code, 0);
  // Header + 17 frames x 2 persons x 15 joints.
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 17 * 2 * 15);
  EXPECT_EQ(csv.rfind("frame,person,joint,x,y,z\n", 0), 0u);
  const std::string json = RunCommand(kBin + " data export --format json --normalized --sbu " +
                                          testing::SbuDir() + " --id s01s02/03/001",
                                      &code);
  ASSERT_EQ(code, 0);
  absl::StatusOr<Json> j = Json::Parse(json);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->find("leader")->items().size(), 17u);
  EXPECT_EQ(j->find("leader")->items()[0].items().size(), 45u);
}

TEST(DataCommand, UsageAndErrorsHaveExitCodes) {
  int code = -1;
  RunCommand(kBin, &code);
  EXPECT_EQ(code, 2);
  RunCommand(kBin + " data stats", &code);  // --sbu missing
  EXPECT_EQ(code, 2);
  RunCommand(kBin + " data stats --sbu /x --bogus", &code);
  EXPECT_EQ(code, 2);
  RunCommand(kBin + " data stats --sbu /nonexistent", &code);
  EXPECT_EQ(code, 1);
  RunCommand(kBin + " frobnicate", &code);
  EXPECT_EQ(code, 2);
}

}  // namespace
}  // namespace mixmatch

namespace mixmatch {
namespace {

// A data set folder with an entry that cannot be read (a symbolic-link loop): `data stats`
// reports and skips it instead of dying of an uncaught filesystem_error.
TEST(DataCommand, StatsSkipsAndReportsEntriesItCannotRead) {
  const std::string root = testing::TempDir("sbu_loop");
  const std::string take = root + "/s01s02/03/001";
  std::filesystem::create_directories(take);
  std::string text;
  for (int t = 1; t <= 5; ++t) {
    text += std::to_string(t);
    for (int p = 0; p < 2; ++p) {
      for (int j = 0; j < 15; ++j) {
        // Person A on the left, B on the right, standing (x, y in [0, 1], z in metres / 1.28).
        const double x = p == 0 ? 0.3 : 0.7, y = 0.2 + 0.04 * j, z = 2.5;
        text +=
            "," + std::to_string(x + 0.001 * t) + "," + std::to_string(y) + "," + std::to_string(z);
      }
    }
    text += "\n";
  }
  std::ofstream(take + "/skeleton_pos.txt") << text;
  std::filesystem::create_directory_symlink(root + "/s01s02/03/loop2", root + "/s01s02/03/loop1");
  std::filesystem::create_directory_symlink(root + "/s01s02/03/loop1", root + "/s01s02/03/loop2");
  int code = -1;
  const std::string out = RunCommand(kBin + " data stats --sbu " + root, &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("folder entries that could not be read:"), std::string::npos) << out;
  EXPECT_NE(out.find("loop1: Too many levels of symbolic links"), std::string::npos) << out;
  const std::string json = RunCommand(kBin + " data stats --json --sbu " + root, &code);
  EXPECT_EQ(code, 0);
  auto j = Json::Parse(json);
  ASSERT_TRUE(j.ok()) << json;
  EXPECT_EQ(j->find("skipped")->items().size(), 2u);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace mixmatch
