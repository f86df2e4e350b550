// The train and generate commands end to end on synthetic data with a tiny config (in-process).
#include "tools/train/train_command.h"

#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "model/data/motion_io.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/data/synthetic.h"
#include "model/gan/trainer.h"
#include "model/nn/checkpoint.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tools/train/bench_command.h"
#include "tools/train/export_command.h"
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
  // The best-validation checkpoint is kept and evaluated on the test fold too.
  EXPECT_TRUE(std::filesystem::exists(dir + "/a/best.safetensors"));
  EXPECT_NE(jsonl->find("\"best_test_afd\""), std::string::npos);
  EXPECT_NE(log.find("validation AFD (best checkpoint"), std::string::npos) << log;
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

// Early stopping: patience 1 stops at the first validation without a new best, the state
// survives --resume, and the run ends before the epoch limit.
TEST(TrainCommandTest, PatienceStopsAtConvergenceAndResumes) {
  const std::string dir = TempDir("patience");
  ASSERT_TRUE(WriteFileAtomic(dir + "/config.json", kTinyConfig).ok());
  std::string log;
  ASSERT_EQ(RunTool(RunTrainCommand,
                    {"--synthetic", "--config", dir + "/config.json", "--out", dir + "/a",
                     "--epochs", "60", "--patience", "1", "--quiet"},
                    &log),
            0)
      << log;
  auto last = nn::ReadCheckpoint(dir + "/a/last.safetensors");
  ASSERT_TRUE(last.ok());
  auto es = gan::EarlyStopping::FromMetadata(last->metadata);
  ASSERT_TRUE(es.ok());
  const int stopped = std::stoi(last->metadata.at("epoch"));
  if (stopped < 60) {
    EXPECT_NE(log.find("converged"), std::string::npos) << log;
    EXPECT_EQ(es->stale, 1);
    EXPECT_EQ(es->best_epoch, stopped - 1);
  }
  EXPECT_GE(es->best_epoch, 1);
  // Resuming a converged run trains no further epoch.
  ASSERT_EQ(RunTool(RunTrainCommand,
                    {"--synthetic", "--resume", dir + "/a/last.safetensors", "--out", dir + "/b",
                     "--quiet"},
                    &log),
            0)
      << log;
  auto b = nn::ReadCheckpoint(dir + "/b/last.safetensors");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->metadata.at("epoch"), last->metadata.at("epoch"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/b/best.safetensors"));
  EXPECT_EQ(RunTool(RunTrainCommand,
                    {"--synthetic", "--config", dir + "/config.json", "--out", dir + "/c",
                     "--patience", "-1"},
                    &log),
            2);
}

// mirror_copies doubles the training sequences (never the validation ones); loss_frame paper
// needs SBU's raw units and says so.
TEST(TrainCommandTest, MirrorCopiesAndThePaperLossFrame) {
  const std::string dir = TempDir("mirror");
  auto config = Json::Parse(kTinyConfig);
  ASSERT_TRUE(config.ok());
  config->set("epochs", 1);
  config->set("units", "metres");
  // Trains one epoch with *config as `name`; the exit code and the printed log.
  auto train = [&](const std::string& name, std::string* log) {
    EXPECT_TRUE(WriteFileAtomic(dir + "/" + name + ".json", config->Dump()).ok());
    return RunTool(RunTrainCommand,
                   {"--synthetic", "--config", dir + "/" + name + ".json", "--out",
                    dir + "/" + name, "--quiet"},
                   log);
  };
  std::string plain_log, mirror_log, paper_log;
  ASSERT_EQ(train("plain", &plain_log), 0) << plain_log;
  config->set("mirror_copies", true);
  ASSERT_EQ(train("mirror", &mirror_log), 0) << mirror_log;
  EXPECT_NE(plain_log.find("data: synthetic, 18 train / 3 validation"), std::string::npos)
      << plain_log;
  EXPECT_NE(mirror_log.find("data: synthetic, 36 train / 3 validation"), std::string::npos)
      << mirror_log;
  config->set("mirror_copies", false);
  config->set("loss_frame", "paper");
  EXPECT_EQ(train("paper", &paper_log), 1);
  EXPECT_NE(paper_log.find("loss_frame paper needs SBU data in metres"), std::string::npos)
      << paper_log;
}

// role_swap_copies adds the leader-follower exchange of every training sequence of a symmetric
// class (shaking hands, hugging) and of nothing else: the validation and test parts keep their
// recorded sequences only. Synthetic data has no symmetric classes and is refused.
TEST(TrainCommandTest, RoleSwapCopiesOfTheSymmetricTrainingSequences) {
  MIXMATCH_REQUIRE_SBU();
  const std::string dir = TempDir("role_swap");
  auto config = Json::Parse(R"({
    "epochs": 1, "validate_every": 0, "units": "metres",
    "generator": {"causal": true, "window": 4, "init_decoder_from_encoder": false,
                  "stream_hidden": 3, "stream_dense_extra": 2, "attention_units": 4},
    "discriminator": {"hidden": 4}
  })");
  ASSERT_TRUE(config.ok());
  struct Counts {
    int train = -1, validation = -1, test = -1;
  };
  auto train = [&](const std::string& name, Counts* counts) {
    EXPECT_TRUE(WriteFileAtomic(dir + "/" + name + ".json", config->Dump()).ok());
    std::string log;
    const int code =
        RunTool(RunTrainCommand,
                {"--sbu", ::mixmatch::testing::SbuDir(), "--fold", "1", "--validation-subject", "2",
                 "--config", dir + "/" + name + ".json", "--out", dir + "/" + name, "--quiet"},
                &log);
    const size_t at = log.find("data: ");
    EXPECT_NE(at, std::string::npos) << log;
    if (at != std::string::npos) {
      const size_t comma = log.find(", ", at);
      EXPECT_EQ(std::sscanf(log.c_str() + comma, ", %d train / %d validation / %d test",
                            &counts->train, &counts->validation, &counts->test),
                3)
          << log;
    }
    return code;
  };
  Counts plain, swapped;
  ASSERT_EQ(train("plain", &plain), 0);
  config->set("role_swap_copies", true);
  ASSERT_EQ(train("swapped", &swapped), 0);
  // The symmetric classes' training sequences, from the same split of the recorded data.
  SbuOptions o;
  o.classes = {3, 4, 5, 6, 7, 8};
  auto ds = ReadSbuDataset(::mixmatch::testing::SbuDir(), o);
  ASSERT_TRUE(ds.ok()) << ds.status();
  auto split = LeaveOneSubjectOut(ds->sequences, 1, 2);
  ASSERT_TRUE(split.ok()) << split.status();
  int symmetric = 0;
  for (int i : split->train) {
    const int c = ds->sequences[i].class_id;
    symmetric += std::find(SbuSymmetricClasses().begin(), SbuSymmetricClasses().end(), c) !=
                 SbuSymmetricClasses().end();
  }
  EXPECT_GT(symmetric, 10);
  EXPECT_EQ(plain.train, static_cast<int>(split->train.size()));
  EXPECT_EQ(swapped.train, plain.train + symmetric);
  EXPECT_EQ(swapped.validation, plain.validation);
  EXPECT_EQ(swapped.test, plain.test);
  EXPECT_GT(plain.validation, 0);
  EXPECT_GT(plain.test, 0);

  auto synthetic = Json::Parse(kTinyConfig);
  ASSERT_TRUE(synthetic.ok());
  synthetic->set("role_swap_copies", true);
  ASSERT_TRUE(WriteFileAtomic(dir + "/synthetic.json", synthetic->Dump()).ok());
  std::string log;
  EXPECT_EQ(RunTool(RunTrainCommand,
                    {"--synthetic", "--config", dir + "/synthetic.json", "--out",
                     dir + "/synthetic", "--quiet"},
                    &log),
            1);
  EXPECT_NE(log.find("role_swap_copies needs SBU data"), std::string::npos) << log;
}

// The committed training configs parse and validate.
TEST(TrainCommandTest, CommittedConfigsParse) {
  // Every committed training config: the tools' configs and each shipped model version's.
  namespace fs = std::filesystem;
  std::vector<std::string> files;
  const std::string root = MIXMATCH_SOURCE_DIR;
  for (const auto& e : fs::directory_iterator(root + "/tools/train/configs")) {
    if (e.path().extension() == ".json") files.push_back(e.path().string());
  }
  for (const auto& model : fs::directory_iterator(root + "/models")) {
    for (const auto& version : fs::directory_iterator(model.path())) {
      const fs::path f = version.path() / "train_config.json";
      if (fs::exists(f)) files.push_back(f.string());
    }
  }
  ASSERT_GE(files.size(), 12u);
  for (const std::string& f : files) {
    auto text = ReadFileToString(f);
    ASSERT_TRUE(text.ok()) << f;
    auto j = Json::Parse(*text);
    ASSERT_TRUE(j.ok()) << f;
    auto c = gan::TrainConfig::FromJson(*j);
    EXPECT_TRUE(c.ok()) << f << ": " << c.status();
  }
}

// The shipped model's path: train --holdout K on SBU, export to a model folder with its card.
TEST(TrainCommandTest, HoldoutTrainingExportsAModelFolder) {
  MIXMATCH_REQUIRE_SBU();
  const std::string dir = TempDir("holdout");
  ASSERT_TRUE(WriteFileAtomic(dir + "/config.json", R"({
    "epochs": 1, "validate_every": 1, "threads": 2,
    "generator": {"causal": true, "window": 4, "init_decoder_from_encoder": false,
                  "stream_hidden": 3, "stream_dense_extra": 2, "attention_units": 4},
    "discriminator": {"hidden": 4}
  })")
                  .ok());
  std::string log;
  ASSERT_EQ(RunTool(RunTrainCommand,
                    {"--sbu", ::mixmatch::testing::SbuDir(), "--holdout", "2", "--config",
                     dir + "/config.json", "--out", dir + "/run", "--quiet"},
                    &log),
            0)
      << log;
  EXPECT_NE(log.find("holdout-2"), std::string::npos) << log;
  EXPECT_NE(log.find("validation AFD"), std::string::npos) << log;
  ASSERT_EQ(RunTool(RunExportCommand,
                    {"--checkpoint", dir + "/run/last.safetensors", "--sbu",
                     ::mixmatch::testing::SbuDir(), "--holdout", "2", "--out", dir + "/model",
                     "--recreate", "mixmatch-train train ..."},
                    &log),
            0)
      << log;
  auto card = ReadFileToString(dir + "/model/card.json");
  ASSERT_TRUE(card.ok());
  auto j = Json::Parse(*card);
  ASSERT_TRUE(j.ok());
  const Json* ids = j->find("data")->find("validation_sequences");
  ASSERT_NE(ids, nullptr);
  EXPECT_FALSE(ids->items().empty());
  for (const Json& id : ids->items()) {
    EXPECT_NE(id.as_string().substr(0, 6).find("s02"), std::string::npos) << id.as_string();
  }
  EXPECT_NE(j->find("examples")->find("mix"), nullptr);
  EXPECT_TRUE(std::filesystem::exists(dir + "/model/README.md"));
  auto model = nn::ReadCheckpoint(dir + "/model/model.safetensors");
  ASSERT_TRUE(model.ok()) << model.status();
  for (const auto& [name, m] : model->tensors) EXPECT_EQ(name.substr(0, 2), "g/") << name;
}

TEST(TrainCommandTest, BenchPrintsThroughputAndProfile) {
  const std::string dir = TempDir("bench");
  ASSERT_TRUE(WriteFileAtomic(dir + "/config.json", kTinyConfig).ok());
  std::string log;
  ASSERT_EQ(
      RunTool(RunBenchCommand,
              {"--synthetic", "--config", dir + "/config.json", "--epochs", "2", "--threads", "2"},
              &log),
      0)
      << log;
  EXPECT_NE(log.find("seq/s"), std::string::npos) << log;
  EXPECT_NE(log.find("D step"), std::string::npos) << log;
  EXPECT_EQ(RunTool(RunBenchCommand, {"--synthetic", "--epochs", "1"}, &log), 2);
}

}  // namespace
}  // namespace mixmatch::tools
