#include "tools/train/evaluate_command.h"

#include <filesystem>
#include <sstream>

#include "gtest/gtest.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/recognizer_command.h"
#include "tools/train/train_command.h"

namespace mixmatch::tools {
namespace {

// Trains a tiny synthetic generator and recognizer in-process and evaluates them end to end.
TEST(EvaluateCommandTest, SyntheticEndToEndJson) {
  const std::string dir = ::testing::TempDir() + "/mm_eval_cmd";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string config = dir + "/tiny.json";
  ASSERT_TRUE(WriteFileAtomic(config, R"({"class_ids": [1, 2], "batch_size": 8, "epochs": 1,
    "generator": {"num_classes": 2, "stream_hidden": 4, "stream_dense_extra": 4,
                  "attention_units": 8},
    "discriminator": {"num_classes": 2, "hidden": 6, "max_frames": 24}})")
                  .ok());
  std::ostringstream out, err;
  ASSERT_EQ(RunTrainCommand({"--synthetic", "--out", dir, "--config", config, "--quiet"}, out, err),
            0)
      << err.str();
  const std::string rconfig = dir + "/rec.json";
  ASSERT_TRUE(WriteFileAtomic(rconfig, R"({"class_ids": [1, 2], "hidden": 8, "feature_dim": 4,
    "epochs": 20, "batch_size": 8, "learning_rate": 0.01})")
                  .ok());
  ASSERT_EQ(RunRecognizerCommand(
                {"--synthetic", "--out", dir + "/rec.safetensors", "--config", rconfig}, out, err),
            0)
      << err.str();
  std::ostringstream json;
  ASSERT_EQ(RunEvaluateCommand({"--checkpoint", dir + "/last.safetensors", "--synthetic",
                                "--recognizer", dir + "/rec.safetensors", "--json"},
                               json, err),
            0)
      << err.str();
  auto j = Json::Parse(json.str());
  ASSERT_TRUE(j.ok()) << json.str();
  EXPECT_EQ(j->find("split")->as_string(), "test");
  EXPECT_EQ(j->find("follower_bones")->as_string(), "rest");
  EXPECT_GT(j->find("sequences")->as_number(), 0);
  EXPECT_GT(j->find("afd")->find("mean")->as_number(), 0);
  EXPECT_GT(j->find("mpjpe_mm")->find("mean")->as_number(), 0);
  const Json* rec = j->find("recognition");
  ASSERT_NE(rec, nullptr);
  EXPECT_GE(rec->find("fid_all")->as_number(), 0);
  // Real followers against themselves are recognised by a recognizer trained on them.
  EXPECT_GE(rec->find("accuracy_real")->find("mean")->as_number(), 0.75);
  const Json* phys = j->find("physical");
  ASSERT_NE(phys, nullptr);
  EXPECT_LT(phys->find("real")->find("bone_length_error_mm")->as_number(), 5.0);  // 1 mm noise

  std::ostringstream text;
  ASSERT_EQ(RunEvaluateCommand(
                {"--checkpoint", dir + "/last.safetensors", "--synthetic", "--split", "validation"},
                text, err),
            0);
  EXPECT_NE(text.str().find("validation split"), std::string::npos) << text.str();
  EXPECT_EQ(RunEvaluateCommand(
                {"--checkpoint", dir + "/last.safetensors", "--synthetic", "--split", "train"},
                text, err),
            2);
  // --follower-bones: rest or recorded (TrainerTest covers what it changes), nothing else.
  std::ostringstream recorded;
  ASSERT_EQ(RunEvaluateCommand({"--checkpoint", dir + "/last.safetensors", "--synthetic",
                                "--follower-bones", "recorded", "--json"},
                               recorded, err),
            0)
      << err.str();
  auto jr = Json::Parse(recorded.str());
  ASSERT_TRUE(jr.ok()) << recorded.str();
  EXPECT_EQ(jr->find("follower_bones")->as_string(), "recorded");
  EXPECT_EQ(RunEvaluateCommand({"--checkpoint", dir + "/last.safetensors", "--synthetic",
                                "--follower-bones", "client"},
                               text, err),
            2);
  EXPECT_NE(err.str().find("--follower-bones must be rest or recorded"), std::string::npos)
      << err.str();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace mixmatch::tools
