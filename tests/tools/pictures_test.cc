// The picture commands of mixmatch-train on the shipped default model and the real SBU data:
// `gallery` (docs/gallery/) and `evaluate --pictures` (best, median, worst strips per class).
#include <filesystem>
#include <sstream>

#include "gtest/gtest.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tools/train/evaluate_command.h"
#include "tools/train/gallery_command.h"

namespace mixmatch {
namespace {

using testing::SbuDir;
using testing::TempDir;

const std::string kModel =
    std::string(MIXMATCH_SOURCE_DIR) + "/models/sbu-online/2/model.safetensors";

TEST(GalleryCommand, WritesAPicturePerClassAndTheStudiesWithAnIndex) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("gallery");
  std::ostringstream o, e;
  ASSERT_EQ(tools::RunGalleryCommand(
                {"--checkpoint", kModel, "--sbu", SbuDir(), "--out", out, "--size", "96x96"}, o, e),
            0)
      << e.str() << o.str();
  auto md = ReadFileToString(out + "/README.md");
  ASSERT_TRUE(md.ok());
  for (const char* stem :
       {"kicking", "pushing", "shaking_hands", "hugging", "exchanging", "punching",
        "mix-shaking_hands-hugging", "negative-pushing", "classes-on-punching"}) {
    for (const char* ext : {".gif", ".png"}) {
      const std::string f = out + "/" + stem + ext;
      ASSERT_TRUE(std::filesystem::exists(f)) << f;
      EXPECT_GT(std::filesystem::file_size(f), 1000u) << f;
    }
    EXPECT_NE(md->find(std::string("](") + stem + ".gif)"), std::string::npos) << stem;
  }
  // Validation leaders only (subject 1): every picture names an s01 sequence.
  EXPECT_NE(md->find("(`s01s02/05/001`)"), std::string::npos);
  EXPECT_EQ(md->find("(`s02s03"), std::string::npos);
}

TEST(GalleryCommand, UsageErrors) {
  std::ostringstream o, e;
  EXPECT_EQ(tools::RunGalleryCommand({"--checkpoint", kModel}, o, e), 2);
  EXPECT_EQ(tools::RunGalleryCommand(
                {"--checkpoint", kModel, "--sbu", "x", "--out", "y", "--size", "big"}, o, e),
            2);
  std::ostringstream o2, e2;
  EXPECT_EQ(tools::RunGalleryCommand({"--checkpoint", "/nonexistent.safetensors", "--sbu", "x",
                                      "--out", TempDir("gallery-bad")},
                                     o2, e2),
            1);
  EXPECT_NE(e2.str().find("nonexistent.safetensors"), std::string::npos) << e2.str();
}

TEST(EvaluateCommand, PicturesShowTheBestMedianAndWorstSequenceOfEachClass) {
  MIXMATCH_REQUIRE_SBU();
  const std::string dir = TempDir("evaluate-pictures");
  std::ostringstream o, e;
  ASSERT_EQ(tools::RunEvaluateCommand({"--checkpoint", kModel, "--sbu", SbuDir(), "--fold", "1",
                                       "--pictures", dir, "--json"},
                                      o, e),
            0)
      << e.str();
  auto report = Json::Parse(o.str());
  ASSERT_TRUE(report.ok()) << report.status();
  const Json* pictures = report->find("pictures");
  ASSERT_NE(pictures, nullptr);
  ASSERT_EQ(pictures->items().size(), 18u);  // 6 classes x best, median, worst
  std::map<std::string, std::vector<double>> afd;
  for (const Json& p : pictures->items()) {
    EXPECT_TRUE(std::filesystem::exists(dir + "/" + p.find("file")->as_string()));
    afd[p.find("class")->as_string()].push_back(p.find("afd")->as_number());
  }
  for (const auto& [c, v] : afd) {  // in order best <= median <= worst
    ASSERT_EQ(v.size(), 3u) << c;
    EXPECT_LE(v[0], v[1]) << c;
    EXPECT_LE(v[1], v[2]) << c;
  }
}

}  // namespace
}  // namespace mixmatch
