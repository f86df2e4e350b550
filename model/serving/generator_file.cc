#include "model/serving/generator_file.h"

#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "model/nn/params.h"

namespace mixmatch::serving {
namespace {

// An upper bound of the generator's parameter count for config c (in double: a hostile config
// must not overflow it): what GeneratorParams::Zeros would allocate, give or take the biases.
double GeneratorParamsBound(const gan::GeneratorConfig& c) {
  const double H = c.stream_hidden, dirs = c.causal ? 1 : 2, E = dirs * H * c.num_streams();
  const double D = c.decoder_units > 0 ? c.decoder_units : E;
  const double A = c.attention_units > 0 ? c.attention_units : D, O = 3.0 * c.num_joints;
  double n = 0;
  for (int k = 0; k < c.num_streams(); ++k) {
    const double C = c.stream_input_dim(k), P = c.stream_dense ? C + c.stream_dense_extra : C;
    n += C * P + P + dirs * ((P + H) * 4 * H + 4 * H);
  }
  return n + E * A + 2 * A + D * A + D * 4 * D + E * 4 * D + 4 * D + 2 * (E * D + D) + D * O + O;
}

}  // namespace

absl::StatusOr<LoadedGenerator> LoadGenerator(const nn::Checkpoint& ckpt) {
  auto cfg = gan::ConfigFromCheckpoint(ckpt);
  if (!cfg.ok()) return cfg.status();
  // The config must describe the tensors the file holds before anything is allocated: a
  // checkpoint whose config asks for a huge layer is refused instead of aborting the process.
  double held = 0;
  for (const auto& [name, t] : ckpt.tensors) held += static_cast<double>(t.size());
  const double asked = GeneratorParamsBound(cfg->generator);
  if (!(asked <= 2 * held + 1e5)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "checkpoint: its config describes a generator of about %.3g parameters, but the file "
        "holds %.0f values",
        asked, held));
  }
  LoadedGenerator out;
  out.config = *std::move(cfg);
  out.params = gan::GeneratorParams<float>::Zeros(out.config.generator);
  gan::GeneratorParams<float> grads = gan::GeneratorParams<float>::Zeros(out.config.generator);
  std::vector<nn::NamedTensor<float>> values = out.params.Tensors(out.config.generator);
  std::vector<nn::NamedTensor<float>> grad_tensors = grads.Tensors(out.config.generator);
  nn::ParamRegistry reg;
  for (size_t i = 0; i < values.size(); ++i) {
    if (auto s = reg.Add(values[i].name, values[i].tensor, grad_tensors[i].tensor); !s.ok()) {
      return s;
    }
  }
  if (auto s = reg.LoadFrom(ckpt); !s.ok()) return s;
  const auto units = ckpt.metadata.find("units");
  out.config.units = units == ckpt.metadata.end() ? "sbu_raw" : units->second;
  return out;
}

absl::StatusOr<LoadedGenerator> ReadGenerator(const std::string& path) {
  auto ckpt = nn::ReadCheckpoint(path);
  if (!ckpt.ok()) return ckpt.status();
  return LoadGenerator(*ckpt);
}

}  // namespace mixmatch::serving
