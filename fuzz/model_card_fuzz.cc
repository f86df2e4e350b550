// Model cards (server/model_registry.cc): LoadModelVersion of a folder holding a real tiny
// checkpoint and the input's files. The input is up to three length-prefixed messages
// (fuzz_util.h SplitMessages): card.json, then rig.txt (a skeleton text file that the card may
// name as "skeleton"), then card.md; an absent message leaves its file out.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "model/util/file.h"
#include "server/model_registry.h"

namespace {

std::string* model_dir;

const char* const kFiles[] = {"card.json", "rig.txt", "card.md"};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::MaybeWriteSeeds([](const std::string& dir) {
    using mixmatch::fuzz::JoinMessages;
    auto card = mixmatch::ReadFileToString(mixmatch::fuzz::ShippedModelDir() + "/card.json");
    auto md = mixmatch::ReadFileToString(mixmatch::fuzz::ShippedModelDir() + "/README.md");
    auto rig = mixmatch::ReadFileToString(MIXMATCH_SOURCE_DIR "/model/data/skeletons/sbu15.txt");
    if (!card.ok() || !md.ok() || !rig.ok()) return false;
    return mixmatch::fuzz::WriteSeed(dir, "shipped", JoinMessages({*card, "", *md})) &&
           mixmatch::fuzz::WriteSeed(
               dir, "rig",
               JoinMessages({R"({"class_names": ["a", "b", "c", "d", "e", "f"], "fps": 30,)"
                             R"( "skeleton": "rig.txt"})",
                             *rig})) &&
           mixmatch::fuzz::WriteSeed(dir, "empty", JoinMessages({"{}"}));
  });
  model_dir = new std::string(mixmatch::fuzz::WriteTinyModel(
      mixmatch::fuzz::TempDir("model_card"), "tiny", "1", mixmatch::fuzz::TinyKind::kMetric));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::vector<absl::string_view> files = mixmatch::fuzz::SplitMessages(data, size, 3);
  for (size_t k = 0; k < 3; ++k) {
    const std::string path = *model_dir + "/" + kFiles[k];
    if (k < files.size()) {
      mixmatch::fuzz::Require(mixmatch::WriteFileAtomic(path, files[k]).ok(), path);
    } else {
      std::error_code ec;
      std::filesystem::remove(path, ec);
    }
  }
  (void)mixmatch::server::LoadModelVersion(*model_dir, "tiny", "1");
  return 0;
}
