// The train and generate commands end to end on synthetic data with a tiny config (in-process).
#include "tools/train/train_command.h"

#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "model/data/motion_io.h"
#include "model/data/synthetic.h"
#include "model/nn/checkpoint.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/generate_command.h"

namespace mixmatch::tools {
namespace {

constexpr char kTinyConfig[] = R"({
  "class_ids": [1, 2], "epochs": 2, "batch_size": 8, "seed": 3, "checkpoint_every": 1,
  "validate_every": 1,
  "generator": {"num_classes": 2, "stream_hidden": 3, "stream_dense_extra": 2,
                "attention_units": 4},
  "discriminator": {"num_classes": 2, "hidden": 4, "max_frames": 24}
})";

std::string TempDir(const std::string& name) {
  const std::string d = ::testing::TempDir() + "/gan_cmd_" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

int RunTool(int (*cmd)(const std::vector<std::string>&, std::ostream&, std::ostream&),
            const std::vector<std::string>& argv, std::string* out) {
  std::ostringstream o, e;
  const int code = cmd(argv, o, e);
  *out = o.str() + e.str();
  return code;
}

TEST(TrainCommandTest, TrainsResumesBitIdenticallyAndGenerates) {
  const std::string dir = TempDir("train");
  ASSERT_TRUE(WriteFileAtomic(dir + "/config.json", kTinyConfig).ok());
  std::string log;
  ASSERT_EQ(
      RunTool(RunTrainCommand,
              {"--synthetic", "--config", dir + "/config.json", "--out", dir + "/a", "--quiet"},
              &log),
      0)
      << log;
  EXPECT_NE(log.find("validation AFD"), std::string::npos) << log;
  EXPECT_NE(log.find("test AFD"), std::string::npos) << log;
  auto jsonl = ReadFileToString(dir + "/a/log.jsonl");
  ASSERT_TRUE(jsonl.ok());
  EXPECT_NE(jsonl->find("\"validation_afd\""), std::string::npos);
  EXPECT_NE(jsonl->find("\"test_afd\""), std::string::npos);
  // Resume the epoch-1 checkpoint into another directory: the final weights are identical.
  ASSERT_EQ(RunTool(RunTrainCommand,
                    {"--synthetic", "--resume", dir + "/a/ckpt-000001.safetensors", "--out",
                     dir + "/b", "--quiet"},
                    &log),
            0)
      << log;
  auto a = nn::ReadCheckpoint(dir + "/a/last.safetensors");
  auto b = nn::ReadCheckpoint(dir + "/b/last.safetensors");
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->tensors.size(), b->tensors.size());
  for (size_t i = 0; i < a->tensors.size(); ++i) {
    EXPECT_TRUE(a->tensors[i].second == b->tensors[i].second) << a->tensors[i].first;
  }
  // Generate with one-hot, mixed and negative labels: three different reactions.
  SyntheticOptions so;
  so.sequences_per_class = 1;
  ASSERT_TRUE(WriteFileAtomic(dir + "/leader.json",
                              MotionToJson(GenerateSyntheticInteractions(so)[0]).Dump())
                  .ok());
  std::vector<Json> outs;
  for (const char* label : {"1,0", "1,1", "1,-1"}) {
    const std::string path = dir + "/follower_" + label + ".json";
    ASSERT_EQ(RunTool(RunGenerateCommand,
                      {"--checkpoint", dir + "/a/last.safetensors", "--in", dir + "/leader.json",
                       "--label", label, "--out", path},
                      &log),
              0)
        << log;
    auto text = ReadFileToString(path);
    ASSERT_TRUE(text.ok());
    auto j = Json::Parse(*text);
    ASSERT_TRUE(j.ok());
    outs.push_back(*j);
  }
  EXPECT_NE(outs[0].find("follower")->Dump(), outs[1].find("follower")->Dump());
  EXPECT_NE(outs[0].find("follower")->Dump(), outs[2].find("follower")->Dump());
  // Usage errors.
  EXPECT_EQ(RunTool(RunTrainCommand, {"--synthetic"}, &log), 2);
  EXPECT_EQ(RunTool(RunGenerateCommand,
                    {"--checkpoint", dir + "/a/last.safetensors", "--in", dir + "/leader.json",
                     "--label", "1"},
                    &log),
            2);
}

}  // namespace
}  // namespace mixmatch::tools
