#include "server/model_registry.h"

#include <cmath>
#include <filesystem>
#include <limits>

#include "gtest/gtest.h"
#include "model/nn/checkpoint.h"
#include "model/util/file.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::server {
namespace {

using ::mixmatch::testing::TempDir;
using ::mixmatch::testing::WriteTinyModel;

TEST(VersionLess, NumericBeforeTextNumbersAsNumbers) {
  VersionLess less;
  EXPECT_TRUE(less("2", "10"));
  EXPECT_FALSE(less("10", "2"));
  EXPECT_TRUE(less("10", "beta"));
  EXPECT_TRUE(less("alpha", "beta"));
}

TEST(ModelRegistry, LoadsVersionsAndFindsTheDefault) {
  const std::string root = TempDir("registry_versions");
  WriteTinyModel(root, "tiny", "1", 1);
  WriteTinyModel(root, "tiny", "10", 2);
  WriteTinyModel(root, "offline", "1", 3, /*online=*/false);
  ModelRegistry reg(root);
  EXPECT_FALSE(reg.loaded());
  auto results = reg.Reload();
  ASSERT_TRUE(results.ok()) << results.status();
  EXPECT_EQ(results->size(), 3u);
  for (const LoadResult& r : *results) EXPECT_TRUE(r.status.ok()) << r.status;
  EXPECT_TRUE(reg.loaded());
  EXPECT_EQ(reg.num_loaded(), 3);
  auto def = reg.Find("tiny", "");
  ASSERT_TRUE(def.ok());
  EXPECT_EQ((*def)->version, "10");
  EXPECT_TRUE((*def)->streamable());
  EXPECT_EQ((*def)->class_names[0], "kicking");
  EXPECT_NE((*def)->card.find("tiny 10"), std::string::npos);
  auto off = reg.Find("offline", "1");
  ASSERT_TRUE(off.ok());
  EXPECT_FALSE((*off)->streamable());
  auto missing = reg.Find("nope", "");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("model.name"), std::string::npos);
  auto missing_v = reg.Find("tiny", "3");
  EXPECT_EQ(missing_v.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing_v.status().message().find("model.version"), std::string::npos);
  std::filesystem::remove_all(root);
}

TEST(ModelRegistry, FailedReloadKeepsThePreviousCopy) {
  const std::string root = TempDir("registry_keep");
  const std::string path = WriteTinyModel(root, "tiny", "1", 1);
  ModelRegistry reg(root);
  ASSERT_TRUE(reg.Reload().ok());
  auto before = reg.Find("tiny", "1");
  ASSERT_TRUE(before.ok());
  ASSERT_TRUE(WriteFileAtomic(path, "garbage").ok());
  WriteTinyModel(root, "tiny", "2", 2);
  ASSERT_TRUE(WriteFileAtomic(root + "/tiny/2/model.safetensors", "bad").ok());
  auto results = reg.Reload();
  ASSERT_TRUE(results.ok());
  ASSERT_EQ(results->size(), 2u);
  EXPECT_FALSE((*results)[0].status.ok());
  EXPECT_TRUE((*results)[0].kept_previous);
  EXPECT_FALSE((*results)[1].status.ok());
  EXPECT_FALSE((*results)[1].kept_previous);  // new and broken: not served
  auto after = reg.Find("tiny", "");
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->get(), before->get());  // the very same object
  EXPECT_EQ(reg.num_loaded(), 1);
  std::filesystem::remove_all(root);
}

// A checkpoint whose config asks for a huge layer (it used to abort the server at start and on
// SIGHUP): the reload reports it and keeps the previous copy in service.
TEST(ModelRegistry, HugeConfigIsRefusedAndThePreviousCopyStays) {
  const std::string root = TempDir("registry_huge");
  const std::string path = WriteTinyModel(root, "tiny", "1", 1);
  ModelRegistry reg(root);
  ASSERT_TRUE(reg.Reload().ok());
  auto before = reg.Find("tiny", "1");
  ASSERT_TRUE(before.ok());
  auto ckpt = nn::ReadCheckpoint(path);
  ASSERT_TRUE(ckpt.ok());
  std::string& c = ckpt->metadata["config"];
  const size_t at = c.find("\"stream_hidden\":");
  ASSERT_NE(at, std::string::npos) << c;
  const size_t end = c.find_first_of(",}", at);
  c.replace(at, end - at, "\"stream_hidden\":1000000000");
  auto bytes = nn::EncodeSafetensors(*ckpt, nn::DType::kF32);
  ASSERT_TRUE(bytes.ok());
  ASSERT_TRUE(WriteFileAtomic(path, *bytes).ok());
  auto results = reg.Reload();
  ASSERT_TRUE(results.ok());
  ASSERT_EQ(results->size(), 1u);
  EXPECT_EQ((*results)[0].status.code(), absl::StatusCode::kInvalidArgument)
      << (*results)[0].status;
  EXPECT_NE((*results)[0].status.message().find("config describes a generator"), std::string::npos)
      << (*results)[0].status;
  EXPECT_TRUE((*results)[0].kept_previous);
  EXPECT_EQ(reg.Find("tiny", "1")->get(), before->get());
  std::filesystem::remove_all(root);
}

// A model of heading axis loads and says that it needs the follower's start position.
TEST(ModelRegistry, AxisHeadingModelsNeedTheFollowersStart) {
  const std::string root = TempDir("registry_axis");
  testing::WriteTinyMetricModel(root, "axis", "1", 1, "axis");
  testing::WriteTinyMetricModel(root, "robust", "1", 1);
  ModelRegistry reg(root);
  auto results = reg.Reload();
  ASSERT_TRUE(results.ok());
  ASSERT_EQ(results->size(), 2u);
  for (const auto& r : *results) EXPECT_TRUE(r.status.ok()) << r.status;
  auto axis = reg.Find("axis", "");
  ASSERT_TRUE(axis.ok()) << axis.status();
  EXPECT_TRUE((*axis)->needs_follower_start());
  auto robust = reg.Find("robust", "");
  ASSERT_TRUE(robust.ok()) << robust.status();
  EXPECT_FALSE((*robust)->needs_follower_start());
  std::filesystem::remove_all(root);
}

// The shipped default model copied into a fresh root (its card records the checkpoint's hash).
std::string CopyShippedModel(const std::string& name) {
  const std::string root = TempDir(name);
  std::filesystem::create_directories(root + "/sbu-online");
  std::filesystem::copy(std::string(MIXMATCH_SOURCE_DIR) + "/models/sbu-online/2",
                        root + "/sbu-online/2", std::filesystem::copy_options::recursive);
  return root;
}

TEST(ModelRegistry, ShippedModelIsVerifiedAndEveryFlippedBitIsRefused) {
  const std::string root = CopyShippedModel("registry_flips");
  const std::string path = root + "/sbu-online/2/model.safetensors";
  ModelRegistry reg(root);
  auto first = reg.Reload();
  ASSERT_TRUE(first.ok());
  ASSERT_TRUE((*first)[0].status.ok()) << (*first)[0].status;
  auto good = reg.Find("sbu-online", "2");
  ASSERT_TRUE(good.ok());
  EXPECT_TRUE((*good)->verified);
  EXPECT_EQ((*good)->checkpoint_sha256.size(), 64u);
  EXPECT_TRUE(reg.LoadStatus("sbu-online", "2").ok);
  auto bytes = ReadFileToString(path);
  ASSERT_TRUE(bytes.ok());
  // 54 single-bit flips spread over the header and the weights (every one used to load).
  for (int k = 0; k < 54; ++k) {
    std::string flipped = *bytes;
    const size_t at = k < 27 ? static_cast<size_t>(k) * 37 % 2000               // header
                             : 2000 + (flipped.size() - 2000) / 27 * (k - 27);  // weights
    flipped[at] ^= static_cast<char>(1 << (k % 8));
    ASSERT_TRUE(WriteFileAtomic(path, flipped).ok());
    auto results = reg.Reload();
    ASSERT_TRUE(results.ok());
    EXPECT_FALSE((*results)[0].status.ok()) << "flip at byte " << at;
    EXPECT_TRUE((*results)[0].kept_previous);
    EXPECT_EQ(reg.Find("sbu-online", "2")->get(), good->get());  // the good copy serves on
    const VersionLoadStatus st = reg.LoadStatus("sbu-online", "2");
    EXPECT_FALSE(st.ok);
    EXPECT_NE(st.error.find("SHA-256"), std::string::npos) << st.error;
  }
  std::filesystem::remove_all(root);
}

// Weights that are NaN, or finite but so large that the answer overflows, never serve.
TEST(ModelRegistry, NonFiniteWeightsOrAnswersAreRefused) {
  const std::string root = TempDir("registry_nan");
  const std::string path = WriteTinyModel(root, "tiny", "1", 1);
  auto ckpt = nn::ReadCheckpoint(path);
  ASSERT_TRUE(ckpt.ok());
  for (const float poison : {std::numeric_limits<float>::quiet_NaN(), 3e38f}) {
    nn::Checkpoint bad = *ckpt;
    for (auto& [name, value] : bad.tensors) {
      if (std::isnan(poison)) {
        value(0, 0) = poison;  // one weight of every tensor
      } else {
        value.setConstant(poison);
      }
    }
    auto bytes = nn::EncodeSafetensors(bad, nn::DType::kF32);
    ASSERT_TRUE(bytes.ok());
    ASSERT_TRUE(WriteFileAtomic(path, *bytes).ok());
    ModelRegistry reg(root);
    auto results = reg.Reload();
    ASSERT_TRUE(results.ok());
    const absl::Status& s = (*results)[0].status;
    EXPECT_FALSE(s.ok());
    EXPECT_NE(s.message().find(std::isnan(poison) ? "NaN or infinite" : "probe"), std::string::npos)
        << s;
    EXPECT_EQ(reg.num_loaded(), 0);
  }
  std::filesystem::remove_all(root);
}

// card.json's skeleton names a file inside the version folder: no absolute path, no "..", no
// symbolic link out; nothing of the file outside is read into the error.
TEST(ModelRegistry, CardPathsStayInsideTheVersionFolder) {
  const std::string root = TempDir("registry_card_paths");
  WriteTinyModel(root, "tiny", "1", 1);
  const std::string dir = root + "/tiny/1";
  const std::string outside = root + "/secret.txt";
  ASSERT_TRUE(WriteFileAtomic(outside, "joint SECRET-LINE -\n").ok());
  std::filesystem::create_symlink(outside, dir + "/link.txt");
  for (const std::string& sk : {std::string("../../secret.txt"), outside, std::string("link.txt"),
                                std::string("../../../../../../etc/passwd")}) {
    ASSERT_TRUE(WriteFileAtomic(dir + "/card.json", "{\"skeleton\": \"" + sk + "\"}").ok());
    ModelRegistry reg(root);
    auto results = reg.Reload();
    ASSERT_TRUE(results.ok());
    const absl::Status& s = (*results)[0].status;
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << sk << ": " << s;
    EXPECT_EQ(s.message().find("SECRET-LINE"), std::string::npos) << s;
    EXPECT_EQ(s.message().find("root:"), std::string::npos) << s;
  }
  std::filesystem::remove_all(root);
}

TEST(ModelRegistry, MissingRootIsNotFoundAndNotLoaded) {
  ModelRegistry reg("/nonexistent/mixmatch/models");
  EXPECT_EQ(reg.Reload().status().code(), absl::StatusCode::kNotFound);
  EXPECT_FALSE(reg.loaded());
}

TEST(ModelRegistry, VersionWithoutCheckpointIsReported) {
  const std::string root = TempDir("registry_empty");
  std::filesystem::create_directories(root + "/tiny/1");
  ModelRegistry reg(root);
  auto results = reg.Reload();
  ASSERT_TRUE(results.ok());
  ASSERT_EQ(results->size(), 1u);
  EXPECT_EQ((*results)[0].status.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(reg.num_loaded(), 0);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace mixmatch::server
