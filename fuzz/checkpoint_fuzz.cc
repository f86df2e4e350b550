// Safetensors checkpoints (model/nn/checkpoint.h: DecodeSafetensors, documented to never crash
// on hostile input), and the generator a decoded checkpoint describes (the config in its
// metadata against its tensors: serving::LoadGenerator, then inference, see ExerciseGenerator).
#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "fuzz/fuzz_util.h"
#include "model/nn/checkpoint.h"

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::MaybeWriteSeeds([](const std::string& dir) {
    using mixmatch::fuzz::TinyKind;
    bool ok = true;
    for (auto [name, kind] :
         {std::pair{"metric", TinyKind::kMetric}, std::pair{"raw", TinyKind::kRaw},
          std::pair{"offline", TinyKind::kOffline}}) {
      const mixmatch::nn::Checkpoint ckpt = mixmatch::fuzz::TinyCheckpoint(kind);
      for (auto dtype : {mixmatch::nn::DType::kF32, mixmatch::nn::DType::kF16}) {
        auto bytes = mixmatch::nn::EncodeSafetensors(ckpt, dtype);
        ok = ok && bytes.ok() &&
             mixmatch::fuzz::WriteSeed(dir,
                                       std::string("tiny-") + name +
                                           (dtype == mixmatch::nn::DType::kF32 ? "-f32" : "-f16") +
                                           ".safetensors",
                                       *bytes);
      }
    }
    return ok;
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view bytes(reinterpret_cast<const char*>(data), size);
  auto ckpt = mixmatch::nn::DecodeSafetensors(bytes);
  if (!ckpt.ok()) return 0;
  // What decoded encodes again.
  if (!mixmatch::nn::EncodeSafetensors(*ckpt, mixmatch::nn::DType::kF32).ok()) return 0;
  mixmatch::fuzz::ExerciseGenerator(*ckpt);
  return 0;
}
