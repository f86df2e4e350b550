// The model registry: every `<name>/<version>/` folder under the models directory, loaded into
// immutable LoadedModel objects shared by all RPCs (std::shared_ptr<const LoadedModel>).
//
// A version folder holds:
//   *.safetensors   the checkpoint (exactly one, or one named model.safetensors); it stores the
//                   training config (metadata "config") and the model's units ("units")
//   card.md         the model card (optional text; README.md is accepted too), served verbatim
//   card.json       optional: {"checkpoint_sha256": "hex", "class_names": [...], "fps": 15,
//                   "skeleton": "file"} (skeleton: a skeleton text file inside the folder, see
//                   model/data/skeleton.h; default: the built-in SBU skeleton for 15-joint
//                   models). `mixmatch-train export` records checkpoint_sha256.
//
// Checks before a version serves: the checkpoint's SHA-256 equals card.json's
// checkpoint_sha256 when recorded (DataLoss otherwise: a flipped bit is refused); the config
// fits the tensors present (serving::LoadGenerator); every weight is finite; the answer to a probe
// input is finite; card paths stay inside the folder.
//
// Reload scans the directory again and swaps the whole set in one step: a version that fails
// to load keeps its previous copy when there is one; versions gone from disk are dropped.
// Holders of a LoadedModel (running streams) keep theirs until they release it.
//
// Thread safety: all methods are thread-safe; Reload calls are serialised.
#ifndef MIXMATCH_SERVER_MODEL_REGISTRY_H_
#define MIXMATCH_SERVER_MODEL_REGISTRY_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "model/data/normalize.h"
#include "model/data/skeleton.h"
#include "model/gan/generator_stepper.h"
#include "model/gan/train_config.h"

namespace mixmatch::server {

struct LoadedModel {
  std::string name;
  std::string version;
  std::string dir;                // the version folder
  std::string checkpoint;         // path of the checkpoint file
  std::string checkpoint_sha256;  // of the file's bytes (hex)
  bool verified = false;          // card.json recorded the hash (and it matched)
  std::string card;               // card.md text (may be empty)
  gan::TrainConfig config;
  gan::GeneratorParams<float> params;
  // Non-null for online (causal, windowed) models: the shared const stepper of StreamReaction.
  std::unique_ptr<const gan::GeneratorStepper> stepper;
  std::shared_ptr<const Skeleton> skeleton;
  NormalizationSpec spec;                // with the heading of config.heading
  std::vector<int> fk_order;             // BoneFkOrder(skeleton parents): applies client rigs
  Units units = Units::kSbuRaw;          // the units the model works in
  std::vector<std::string> class_names;  // (N)
  double native_fps = 15;
  int64_t loaded_unix_ms = 0;

  int num_joints() const { return config.generator.num_joints; }
  int num_classes() const { return config.generator.num_classes; }
  bool streamable() const { return stepper != nullptr; }
  bool online() const { return config.generator.causal; }
  // Heading axis: every request carries the follower's start position (SessionOptions).
  bool needs_follower_start() const { return spec.heading == Heading::kAxis; }
  // Puts a client-space pose (3J) on the bones `lengths` (J, client units; RigFromProto).
  // Nothing when lengths is empty.
  void ApplyRig(const std::vector<float>& lengths, float* pose) const;
};

// Orders versions: numeric ones as numbers (2 < 10), before non-numeric ones, which compare
// lexicographically.
struct VersionLess {
  bool operator()(const std::string& a, const std::string& b) const;
};

using VersionMap = std::map<std::string, std::shared_ptr<const LoadedModel>, VersionLess>;
using ModelSet = std::map<std::string, VersionMap>;  // name -> versions

// Loads one version folder. NotFound when the folder has no checkpoint; InvalidArgument or
// FailedPrecondition for a checkpoint or card that does not make a servable model.
absl::StatusOr<std::shared_ptr<const LoadedModel>> LoadModelVersion(const std::string& dir,
                                                                    const std::string& name,
                                                                    const std::string& version);

struct LoadResult {
  std::string name, version;
  absl::Status status;         // of this load
  bool kept_previous = false;  // failed, and the previous copy stays in service
  double seconds = 0;          // load time
};

// The outcome of the last attempt to load one version folder.
struct VersionLoadStatus {
  bool ok = false;
  std::string error;  // empty when ok
  int64_t attempt_unix_ms = 0;
};

class ModelRegistry {
 public:
  explicit ModelRegistry(std::string root) : root_(std::move(root)) {}

  // Scans the root and swaps the new set in. Returns one result per version folder found, or
  // NotFound when the root is not a readable directory (the current set is then kept).
  absl::StatusOr<std::vector<LoadResult>> Reload() ABSL_LOCKS_EXCLUDED(reload_mu_, mu_);

  // The current set (never null; empty before the first Reload).
  std::shared_ptr<const ModelSet> Snapshot() const ABSL_LOCKS_EXCLUDED(mu_);
  // NotFound naming the model or version; empty version = the default (highest) version.
  absl::StatusOr<std::shared_ptr<const LoadedModel>> Find(const std::string& name,
                                                          const std::string& version) const
      ABSL_LOCKS_EXCLUDED(mu_);
  // True once a Reload has completed (even one that found no models).
  bool loaded() const ABSL_LOCKS_EXCLUDED(mu_);
  int num_loaded() const ABSL_LOCKS_EXCLUDED(mu_);
  // The last load attempt of name/version's folder (ok = false, attempt 0 when never seen).
  VersionLoadStatus LoadStatus(const std::string& name, const std::string& version) const
      ABSL_LOCKS_EXCLUDED(mu_);
  const std::string& root() const { return root_; }

 private:
  const std::string root_;
  absl::Mutex reload_mu_;  // serialises Reload
  mutable absl::Mutex mu_;
  std::shared_ptr<const ModelSet> set_ ABSL_GUARDED_BY(mu_) = std::make_shared<ModelSet>();
  bool loaded_ ABSL_GUARDED_BY(mu_) = false;
  std::map<std::pair<std::string, std::string>, VersionLoadStatus> status_ ABSL_GUARDED_BY(mu_);
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_MODEL_REGISTRY_H_
