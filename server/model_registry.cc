#include "server/model_registry.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <optional>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "model/data/sbu_reader.h"
#include "model/data/synthetic.h"
#include "model/nn/bone_fk.h"
#include "model/nn/checkpoint.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "model/util/sha256.h"

namespace mixmatch::server {
namespace fs = std::filesystem;

bool VersionLess::operator()(const std::string& a, const std::string& b) const {
  uint64_t na = 0, nb = 0;
  const bool da = absl::SimpleAtoi(a, &na), db = absl::SimpleAtoi(b, &nb);
  if (da && db) return na != nb ? na < nb : a < b;
  if (da != db) return da;  // numeric versions first
  return a < b;
}

namespace {

absl::StatusOr<std::string> FindCheckpoint(const std::string& dir) {
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file() && e.path().extension() == ".safetensors") {
      found.push_back(e.path().filename().string());
    }
  }
  if (ec) return absl::NotFoundError(absl::StrCat(dir, ": ", ec.message()));
  if (found.empty()) return absl::NotFoundError(absl::StrCat(dir, ": no .safetensors checkpoint"));
  if (found.size() == 1) return dir + "/" + found[0];
  for (const std::string& f : found) {
    if (f == "model.safetensors") return dir + "/" + f;
  }
  return absl::InvalidArgumentError(
      absl::StrCat(dir, ": ", found.size(), " checkpoints and none named model.safetensors"));
}

std::vector<std::string> DefaultClassNames(const gan::TrainConfig& config, Units units) {
  std::vector<std::string> names;
  for (int id : config.class_ids) {
    // Synthetic models are metric with class ids 1..2; SBU models use 3..8 in either unit
    // (the paper drops SBU's approaching and departing).
    if (units == Units::kMetres && id >= 1 &&
        id <= static_cast<int>(SyntheticClassNames().size())) {
      names.push_back(SyntheticClassNames()[id - 1]);
    } else if (id >= 1 && id <= 8) {
      names.push_back(SbuClassNames()[id - 1]);
    } else {
      names.push_back(absl::StrCat("class", id));
    }
  }
  return names;
}

// `name` (from a card) as a regular file inside `dir`: relative, no "..", and inside after
// symlinks are resolved.
absl::StatusOr<std::string> FileInside(const std::string& dir, const std::string& name) {
  const fs::path rel(name);
  if (name.empty() || rel.is_absolute()) {
    return absl::InvalidArgumentError(
        absl::StrCat("\"", name, "\" must be a file name relative to the version folder"));
  }
  for (const fs::path& part : rel) {
    if (part == "..") {
      return absl::InvalidArgumentError(
          absl::StrCat("\"", name, "\" must stay inside the version folder (no \"..\")"));
    }
  }
  std::error_code ec;
  const fs::path root = fs::canonical(dir, ec);
  const fs::path full = ec ? fs::path() : fs::canonical(root / rel, ec);
  if (ec) return absl::NotFoundError(absl::StrCat("\"", name, "\": ", ec.message()));
  const std::string prefix = root.string() + "/";
  if (full.string().compare(0, prefix.size(), prefix) != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("\"", name, "\" leads outside the version folder (a symbolic link)"));
  }
  if (!fs::is_regular_file(full, ec)) {
    return absl::InvalidArgumentError(absl::StrCat("\"", name, "\" is not a regular file"));
  }
  return full.string();
}

// A version serves only when its answer to a probe is finite: a still leader (the zero pose,
// which normalises to the origin) for a few frames under the first class's label.
absl::Status Probe(const LoadedModel& m) {
  constexpr int kFrames = 4;
  const gan::GeneratorConfig& g = m.config.generator;
  nn::Mat leader = nn::Mat::Zero(kFrames, 3 * g.num_joints);
  nn::Mat label = nn::Mat::Zero(1, g.num_classes);
  label(0, 0) = 1;
  const std::vector<int> lengths = {kFrames};
  nn::Mat out;
  gan::GeneratorCache<float> cache;
  if (auto s = gan::GeneratorForward(g, m.params, leader, label, lengths, &out, &cache); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat(m.checkpoint, ": the probe input fails: ", s.message()));
  }
  if (!out.allFinite()) {
    return absl::FailedPreconditionError(
        absl::StrCat(m.checkpoint, ": the answer to a probe input is not finite"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::shared_ptr<const LoadedModel>> LoadModelVersion(const std::string& dir,
                                                                    const std::string& name,
                                                                    const std::string& version) {
  auto m = std::make_shared<LoadedModel>();
  m->name = name;
  m->version = version;
  m->dir = dir;
  auto path = FindCheckpoint(dir);
  if (!path.ok()) return path.status();
  m->checkpoint = *path;
  // The card is read first: it records the checkpoint's hash, checked before the bytes are
  // trusted for anything.
  std::optional<Json> card_json;
  if (auto text = ReadFileToString(dir + "/card.json"); text.ok()) {
    auto j = Json::Parse(*text);
    if (!j.ok() || !j->is_object()) {
      return absl::InvalidArgumentError(absl::StrCat(dir, "/card.json: not a JSON object"));
    }
    card_json = *std::move(j);
  }
  auto bytes = ReadFileToString(m->checkpoint);
  if (!bytes.ok()) return bytes.status();
  m->checkpoint_sha256 = Sha256Hex(*bytes);
  const Json* recorded = card_json ? card_json->find("checkpoint_sha256") : nullptr;
  if (recorded != nullptr) {
    if (!recorded->is_string()) {
      return absl::InvalidArgumentError(dir + "/card.json: checkpoint_sha256 must be a string");
    }
    if (recorded->as_string() != m->checkpoint_sha256) {
      return absl::DataLossError(absl::StrCat(
          m->checkpoint, ": SHA-256 ", m->checkpoint_sha256, " differs from card.json's ",
          recorded->as_string(), " (the file changed after export: damaged or replaced)"));
    }
    m->verified = true;
  }
  auto ckpt = nn::DecodeCheckpoint(*bytes, m->checkpoint);
  bytes->clear();
  if (!ckpt.ok()) return ckpt.status();
  for (const auto& [tensor, value] : ckpt->tensors) {
    if (!value.allFinite()) {
      return absl::DataLossError(
          absl::StrCat(m->checkpoint, ": tensor ", tensor, " holds NaN or infinite values"));
    }
  }
  auto loaded = serving::LoadGenerator(*ckpt);
  if (!loaded.ok()) {
    return absl::Status(loaded.status().code(),
                        absl::StrCat(m->checkpoint, ": ", loaded.status().message()));
  }
  m->config = std::move(loaded->config);
  m->params = std::move(loaded->params);
  const std::string& unit_name = m->config.units;
  if (unit_name == "sbu_raw") {
    m->units = Units::kSbuRaw;
  } else if (unit_name == "metres") {
    m->units = Units::kMetres;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat(m->checkpoint, ": unknown units \"", unit_name, "\""));
  }
  for (const char* card : {"card.md", "README.md"}) {
    auto text = ReadFileToString(dir + "/" + card);
    if (text.ok()) {
      m->card = *std::move(text);
      break;
    }
  }
  m->class_names = DefaultClassNames(m->config, m->units);
  std::string skeleton_file;
  if (card_json) {
    const Json* j = &*card_json;
    if (const Json* names = j->find("class_names"); names != nullptr) {
      if (!names->is_array() ||
          static_cast<int>(names->items().size()) != m->config.generator.num_classes) {
        return absl::InvalidArgumentError(absl::StrCat(dir, "/card.json: class_names needs ",
                                                       m->config.generator.num_classes, " names"));
      }
      m->class_names.clear();
      for (const Json& n : names->items()) {
        if (!n.is_string()) {
          return absl::InvalidArgumentError(dir + "/card.json: class_names must be strings");
        }
        m->class_names.push_back(n.as_string());
      }
    }
    if (const Json* fps = j->find("fps"); fps != nullptr) {
      if (!fps->is_number() || !(fps->as_number() > 0) || fps->as_number() > 1000) {
        return absl::InvalidArgumentError(dir + "/card.json: fps must be in (0, 1000]");
      }
      m->native_fps = fps->as_number();
    }
    if (const Json* sk = j->find("skeleton"); sk != nullptr) {
      if (!sk->is_string()) return absl::InvalidArgumentError(dir + "/card.json: skeleton");
      auto inside = FileInside(dir, sk->as_string());
      if (!inside.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat(dir, "/card.json: skeleton: ", inside.status().message()));
      }
      skeleton_file = *std::move(inside);
    }
  }
  if (!skeleton_file.empty()) {
    auto sk = ReadSkeletonFile(skeleton_file);
    if (!sk.ok()) return sk.status();
    m->skeleton = std::make_shared<const Skeleton>(*std::move(sk));
  } else {
    m->skeleton = std::make_shared<const Skeleton>(Skeleton::Sbu15());
  }
  if (m->skeleton->num_joints() != m->num_joints()) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir, ": the model has ", m->num_joints(), " joints, its skeleton ",
                     m->skeleton->num_joints(), " (set \"skeleton\" in card.json)"));
  }
  auto spec = gan::NormalizationFor(m->config, *m->skeleton);
  if (!spec.ok()) return spec.status();
  if (spec->heading == Heading::kAxis && unit_name != "metres") {  // CheckFollowerStart's metres
    return absl::FailedPreconditionError(absl::StrCat(dir, ": heading axis needs metric units"));
  }
  m->config.units = unit_name;  // the checkpoint's metadata is what the weights were fit in
  m->spec = *spec;
  if (auto s = nn::BoneFkOrder(m->skeleton->parents(), &m->fk_order); !s.ok()) return s;
  if (m->config.generator.exact_bones() &&
      m->config.generator.bone_parents != m->skeleton->parents()) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir, ": the model's bone_parents differ from its skeleton's parents"));
  }
  const gan::GeneratorConfig& g = m->config.generator;
  if (g.causal && g.window > 0 && !g.init_decoder_from_encoder) {
    auto stepper = gan::GeneratorStepper::Create(g, m->params);
    if (!stepper.ok()) return stepper.status();
    m->stepper = std::make_unique<const gan::GeneratorStepper>(*std::move(stepper));
  }
  if (auto s = Probe(*m); !s.ok()) return s;
  m->loaded_unix_ms = absl::ToUnixMillis(absl::Now());
  return std::shared_ptr<const LoadedModel>(std::move(m));
}

void LoadedModel::ApplyRig(const std::vector<float>& lengths, float* pose) const {
  if (lengths.empty()) return;
  nn::BoneFkPose(skeleton->parents(), fk_order, lengths, pose);
}

absl::StatusOr<std::vector<LoadResult>> ModelRegistry::Reload() {
  absl::MutexLock reload(&reload_mu_);
  std::error_code ec;
  if (!fs::is_directory(root_, ec)) {
    return absl::NotFoundError(absl::StrCat("models directory ", root_, " is not a directory"));
  }
  const std::shared_ptr<const ModelSet> old = Snapshot();
  auto next = std::make_shared<ModelSet>();
  std::vector<LoadResult> results;
  std::vector<fs::path> names;
  for (const auto& e : fs::directory_iterator(root_, ec)) {
    if (e.is_directory() && e.path().filename().string()[0] != '.') names.push_back(e.path());
  }
  std::sort(names.begin(), names.end());
  std::map<std::pair<std::string, std::string>, VersionLoadStatus> status;
  const int64_t attempt_ms = absl::ToUnixMillis(absl::Now());
  for (const fs::path& ndir : names) {
    const std::string name = ndir.filename().string();
    std::vector<fs::path> versions;
    for (const auto& e : fs::directory_iterator(ndir, ec)) {
      if (e.is_directory() && e.path().filename().string()[0] != '.') versions.push_back(e.path());
    }
    std::sort(versions.begin(), versions.end());
    for (const fs::path& vdir : versions) {
      LoadResult r;
      r.name = name;
      r.version = vdir.filename().string();
      const auto start = std::chrono::steady_clock::now();
      auto m = LoadModelVersion(vdir.string(), r.name, r.version);
      r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      r.status = m.status();
      status[{name, r.version}] = {m.ok(), std::string(m.status().message()), attempt_ms};
      if (m.ok()) {
        (*next)[name][r.version] = *std::move(m);
      } else if (auto on = old->find(name); on != old->end()) {
        if (auto ov = on->second.find(r.version); ov != on->second.end()) {
          (*next)[name][r.version] = ov->second;
          r.kept_previous = true;
        }
      }
      results.push_back(std::move(r));
    }
  }
  absl::MutexLock lock(&mu_);
  set_ = std::move(next);
  status_ = std::move(status);
  loaded_ = true;
  return results;
}

std::shared_ptr<const ModelSet> ModelRegistry::Snapshot() const {
  absl::MutexLock lock(&mu_);
  return set_;
}

absl::StatusOr<std::shared_ptr<const LoadedModel>> ModelRegistry::Find(
    const std::string& name, const std::string& version) const {
  const std::shared_ptr<const ModelSet> set = Snapshot();
  auto n = set->find(name);
  if (n == set->end() || n->second.empty()) {
    return absl::NotFoundError(absl::StrCat("model.name: no model \"", name, "\""));
  }
  if (version.empty()) return n->second.rbegin()->second;
  auto v = n->second.find(version);
  if (v == n->second.end()) {
    return absl::NotFoundError(
        absl::StrCat("model.version: model \"", name, "\" has no version \"", version, "\""));
  }
  return v->second;
}

VersionLoadStatus ModelRegistry::LoadStatus(const std::string& name,
                                            const std::string& version) const {
  absl::MutexLock lock(&mu_);
  auto it = status_.find({name, version});
  return it == status_.end() ? VersionLoadStatus{} : it->second;
}

bool ModelRegistry::loaded() const {
  absl::MutexLock lock(&mu_);
  return loaded_;
}

int ModelRegistry::num_loaded() const {
  const std::shared_ptr<const ModelSet> set = Snapshot();
  int n = 0;
  for (const auto& [name, versions] : *set) n += static_cast<int>(versions.size());
  return n;
}

}  // namespace mixmatch::server
