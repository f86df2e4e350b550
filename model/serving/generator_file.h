// Loading a generator for inference: the one place where a checkpoint (a training checkpoint
// or a shipped model's model.safetensors) becomes a config and weights. The server's registry,
// the offline tools and the tests all load through it.
//
// What is checked: the checkpoint carries a valid TrainConfig (metadata "config"); the config
// describes no more parameters than the file holds (a hostile config cannot make it allocate
// a huge layer); every tensor the config implies is present with its shape. config.units is
// the checkpoint's "units" metadata (what the weights were fit in), "sbu_raw" when absent (model
// version 1 and checkpoints written without the train command).
#ifndef MIXMATCH_MODEL_SERVING_GENERATOR_FILE_H_
#define MIXMATCH_MODEL_SERVING_GENERATOR_FILE_H_

#include <string>

#include "absl/status/statusor.h"
#include "model/gan/generator.h"
#include "model/gan/train_config.h"
#include "model/nn/checkpoint.h"

namespace mixmatch::serving {

struct LoadedGenerator {
  gan::TrainConfig config;
  gan::GeneratorParams<float> params;
};

// The generator of a decoded checkpoint. InvalidArgument (or the decoder's error) naming what
// does not fit.
absl::StatusOr<LoadedGenerator> LoadGenerator(const nn::Checkpoint& ckpt);
// Reads `path` (nn::ReadCheckpoint) and loads its generator. NotFound for a missing file.
absl::StatusOr<LoadedGenerator> ReadGenerator(const std::string& path);

}  // namespace mixmatch::serving

#endif  // MIXMATCH_MODEL_SERVING_GENERATOR_FILE_H_
