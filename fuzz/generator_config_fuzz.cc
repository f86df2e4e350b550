// The generator config inside a checkpoint (metadata "config", gan::TrainConfig::FromJson and
// its validation in serving::LoadGenerator) against the tensors of a real tiny checkpoint: the last
// byte picks which (online metric, online raw with lookahead, offline); the rest is the config's
// JSON text. What loads runs three frames (ExerciseGenerator).
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz/fuzz_util.h"
#include "model/util/file.h"

namespace {

mixmatch::nn::Checkpoint* bases[3];

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  using mixmatch::fuzz::TinyKind;
  const TinyKind kinds[3] = {TinyKind::kMetric, TinyKind::kRaw, TinyKind::kOffline};
  for (int k = 0; k < 3; ++k) {
    bases[k] = new mixmatch::nn::Checkpoint(mixmatch::fuzz::TinyCheckpoint(kinds[k]));
  }
  mixmatch::fuzz::MaybeWriteSeeds([](const std::string& dir) {
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      // The tiny configs, each with the byte that picks its own tensors.
      ok = ok && mixmatch::fuzz::WriteSeed(
                     dir, "tiny-" + std::to_string(k),
                     bases[k]->metadata.at("config") + std::string(1, static_cast<char>(k)));
    }
    auto shipped =
        mixmatch::ReadFileToString(mixmatch::fuzz::ShippedModelDir() + "/train_config.json");
    return ok && shipped.ok() && mixmatch::fuzz::WriteSeed(dir, "shipped-train-config", *shipped);
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  mixmatch::nn::Checkpoint ckpt = *bases[data[size - 1] % 3];
  ckpt.metadata["config"] = std::string(reinterpret_cast<const char*>(data), size - 1);
  mixmatch::fuzz::ExerciseGenerator(ckpt);
  return 0;
}
