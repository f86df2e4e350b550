#include "fuzz/fuzz_util.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>

#include "absl/strings/str_cat.h"
#include "google/protobuf/stubs/logging.h"
#include "model/data/skeleton.h"
#include "model/gan/trainer.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"

namespace mixmatch::fuzz {
namespace {

std::vector<std::string>* TempDirs() {
  static auto* dirs = new std::vector<std::string>;
  return dirs;
}

void RemoveTempDirs() {
  std::error_code ec;
  for (const std::string& d : *TempDirs()) std::filesystem::remove_all(d, ec);
}

}  // namespace

void Require(bool ok, absl::string_view what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz set-up failed: %.*s\n", static_cast<int>(what.size()), what.data());
  std::abort();
}

void QuietProtobufLogs() {
  google::protobuf::SetLogHandler(
      [](google::protobuf::LogLevel, const char*, int, const std::string&) {});
}

std::string TempDir(const std::string& name) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  absl::StrCat("mixmatch_fuzz_", name, "_", ::getpid());
  std::error_code ec;
  std::filesystem::remove_all(p, ec);
  std::filesystem::create_directories(p, ec);
  Require(!ec, absl::StrCat("create ", p.string(), ": ", ec.message()));
  if (TempDirs()->empty()) std::atexit(RemoveTempDirs);
  TempDirs()->push_back(p.string());
  return p.string();
}

nn::Checkpoint TinyCheckpoint(TinyKind kind) {
  gan::TrainConfig c;
  c.generator = kind == TinyKind::kOffline
                    ? gan::GeneratorConfig()
                    : gan::GeneratorConfig::Online(4, kind == TinyKind::kRaw ? 1 : 0);
  c.generator.stream_hidden = 6;
  c.generator.stream_dense_extra = 4;
  c.discriminator.hidden = 4;
  c.discriminator.layers = 1;
  c.seed = 7;
  c.epochs = 1;
  const bool metric = kind == TinyKind::kMetric || kind == TinyKind::kAxis;
  if (metric) {
    // Rest bones of a typical adult, metres, SBU joint order (as tests/server's metric model).
    c.units = "metres";
    c.heading = kind == TinyKind::kAxis ? "axis" : "robust";
    c.exact_bones = true;
    c.generator.bone_parents = Skeleton::Sbu15().parents();
    c.generator.rest_bones = {0.21f, 0.22f, 0.0f,  0.15f, 0.29f, 0.28f, 0.15f, 0.30f,
                              0.28f, 0.24f, 0.43f, 0.41f, 0.24f, 0.43f, 0.41f};
  }
  auto trainer = gan::Trainer::Create(c);
  Require(trainer.ok(), trainer.status().ToString());
  nn::Checkpoint ckpt = (*trainer)->ToCheckpoint();
  ckpt.metadata["units"] = metric ? "metres" : "sbu_raw";
  return ckpt;
}

std::string WriteTinyModel(const std::string& root, const std::string& name,
                           const std::string& version, TinyKind kind) {
  const std::string dir = absl::StrCat(root, "/", name, "/", version);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  Require(!ec, dir);
  const absl::Status s =
      nn::WriteCheckpoint(dir + "/model.safetensors", TinyCheckpoint(kind), nn::DType::kF32);
  Require(s.ok(), s.ToString());
  Require(WriteFileAtomic(dir + "/card.md", absl::StrCat("# ", name, " ", version, "\n")).ok(),
          dir + "/card.md");
  return dir;
}

std::shared_ptr<const server::LoadedModel> TinyModel(TinyKind kind) {
  static auto* models = new std::map<TinyKind, std::shared_ptr<const server::LoadedModel>>;
  auto& m = (*models)[kind];
  if (m == nullptr) {
    const std::string name = kind == TinyKind::kMetric ? "metric"
                             : kind == TinyKind::kRaw  ? "raw"
                             : kind == TinyKind::kAxis ? "axis"
                                                       : "offline";
    const std::string dir = WriteTinyModel(TempDir("model_" + name), name, "1", kind);
    auto loaded = server::LoadModelVersion(dir, name, "1");
    Require(loaded.ok(), loaded.status().ToString());
    m = *std::move(loaded);
  }
  return m;
}

void ExerciseGenerator(const nn::Checkpoint& ckpt) {
  auto loaded = serving::LoadGenerator(ckpt);
  if (!loaded.ok()) return;
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  const gan::GeneratorConfig& gc = config.generator;
  constexpr int kFrames = 3;
  const int J = gc.num_joints;
  nn::Mat x(kFrames, 3 * J);
  for (int i = 0; i < x.size(); ++i) x.data()[i] = 0.01f * static_cast<float>(i % 17);
  nn::Mat label = nn::Mat::Zero(1, gc.num_classes);
  if (gc.num_classes > 0) label(0, 0) = 1;
  nn::Mat y;
  gan::GeneratorCache<float> cache;
  const std::vector<int> lengths = {kFrames};
  (void)gan::GeneratorForward(gc, g, x, label, lengths, &y, &cache);
  if (!gc.causal || gc.window <= 0 || gc.init_decoder_from_encoder) return;
  auto stepper = gan::GeneratorStepper::Create(gc, g);
  if (!stepper.ok()) return;
  gan::GeneratorState state = stepper->InitialState(label);
  gan::GeneratorScratch scratch;
  nn::Mat follower;
  for (int t = 0; t < kFrames; ++t) {
    if (!stepper->Push(absl::MakeConstSpan(x.row(t).data(), x.cols()), &state, &scratch, &follower)
             .ok()) {
      return;
    }
  }
  // Flush ends after at most lookahead + pre-roll frames; the bound only keeps a broken
  // stepper from spinning forever (libFuzzer's -timeout reports it either way).
  for (int k = 0; k < kFrames + 64; ++k) {
    auto more = stepper->Flush(&state, &scratch, &follower);
    if (!more.ok() || !*more) break;
  }
}

std::string ShippedModelDir() { return MIXMATCH_SOURCE_DIR "/models/sbu-online/6"; }

std::vector<absl::string_view> SplitMessages(const uint8_t* data, size_t size,
                                             size_t max_messages) {
  std::vector<absl::string_view> out;
  const char* p = reinterpret_cast<const char*>(data);
  size_t left = size;
  while (left >= 2 && out.size() < max_messages) {
    const size_t n =
        std::min<size_t>(left - 2, static_cast<uint8_t>(p[0]) |
                                       (static_cast<size_t>(static_cast<uint8_t>(p[1])) << 8));
    out.emplace_back(p + 2, n);
    p += 2 + n;
    left -= 2 + n;
  }
  return out;
}

std::string JoinMessages(const std::vector<std::string>& messages) {
  std::string out;
  for (const std::string& m : messages) {
    const size_t n = std::min<size_t>(m.size(), 0xffff);
    out.push_back(static_cast<char>(n & 0xff));
    out.push_back(static_cast<char>(n >> 8));
    out.append(m, 0, n);
  }
  return out;
}

bool WriteSeed(const std::string& dir, const std::string& name, absl::string_view bytes) {
  const absl::Status s = WriteFileAtomic(dir + "/" + name, bytes);
  if (!s.ok()) std::fprintf(stderr, "%s\n", s.ToString().c_str());
  return s.ok();
}

void MaybeWriteSeeds(const std::function<bool(const std::string& dir)>& write) {
  const char* dir = std::getenv("MIXMATCH_FUZZ_WRITE_SEEDS");
  if (dir == nullptr || *dir == '\0') return;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  std::exit(!ec && write(dir) ? 0 : 1);
}

}  // namespace mixmatch::fuzz
