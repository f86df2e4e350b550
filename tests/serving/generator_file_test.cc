#include "model/serving/generator_file.h"

#include <string>
#include <utility>
#include <vector>

#include "gtest/gtest.h"
#include "model/data/synthetic.h"
#include "model/gan/trainer.h"
#include "model/util/file.h"
#include "tests/gan/tiny_config.h"

namespace mixmatch::serving {
namespace {

std::string ShippedModel() {
  return std::string(MIXMATCH_SOURCE_DIR) + "/models/sbu-online/2/model.safetensors";
}

// A training checkpoint gives the generator the trainer holds, bit for bit, and its config;
// the units come from the "units" metadata (sbu_raw when absent, as model version 1).
TEST(GeneratorFile, LoadsTheTrainersGeneratorWithTheCheckpointsUnits) {
  const gan::TrainConfig c = testing::TinyTrainConfig();
  auto trainer = gan::Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  nn::Checkpoint ckpt = (*trainer)->ToCheckpoint();

  auto loaded = LoadGenerator(ckpt);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_TRUE(loaded->params.out.w == (*trainer)->generator().out.w);
  EXPECT_EQ(loaded->config.generator.ToJson().Dump(), c.generator.ToJson().Dump());
  EXPECT_EQ(loaded->config.units, "sbu_raw");

  ckpt.metadata["units"] = "metres";
  const std::string path = ::testing::TempDir() + "/generator_file_test.safetensors";
  ASSERT_TRUE(nn::WriteCheckpoint(path, ckpt, nn::DType::kF32).ok());
  auto read = ReadGenerator(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->config.units, "metres");
  EXPECT_TRUE(read->params.out.w == (*trainer)->generator().out.w);

  EXPECT_EQ(ReadGenerator(path + ".missing").status().code(), absl::StatusCode::kNotFound);
  nn::Checkpoint no_config = ckpt;
  no_config.metadata.erase("config");
  EXPECT_EQ(LoadGenerator(no_config).status().code(), absl::StatusCode::kInvalidArgument);
}

// A checkpoint whose embedded config asks for a huge layer is refused with a clear error before
// anything is allocated (it used to abort the process: terminate / bad_alloc).
TEST(GeneratorFile, RefusesAConfigThatDescribesMoreThanTheFileHolds) {
  auto ckpt = nn::ReadCheckpoint(ShippedModel());
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  ASSERT_TRUE(LoadGenerator(*ckpt).ok());  // the shipped model itself loads
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"\"stream_hidden\":80", "\"stream_hidden\":2000000000"},
           {"\"decoder_units\":0", "\"decoder_units\":100000"},
           {"\"stream_dense_extra\":50", "\"stream_dense_extra\":1500000000"}}) {
    SCOPED_TRACE(to);
    nn::Checkpoint bad = *ckpt;
    std::string& c = bad.metadata["config"];
    const size_t at = c.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    c.replace(at, from.size(), to);
    const absl::Status s = LoadGenerator(bad).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find("but the file holds 2599707 values"), std::string::npos) << s;
  }
}

}  // namespace
}  // namespace mixmatch::serving
