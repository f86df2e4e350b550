#include "model/gan/train_config.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "model/util/json_fields.h"

namespace mixmatch::gan {

int TrainConfig::LabelIndex(int class_id) const {
  for (size_t k = 0; k < class_ids.size(); ++k) {
    if (class_ids[k] == class_id) return static_cast<int>(k);
  }
  return -1;
}

absl::Status TrainConfig::Validate() const {
  if (auto s = generator.Validate(); !s.ok()) return s;
  if (auto s = discriminator.Validate(); !s.ok()) return s;
  if (auto s = loss.Validate(); !s.ok()) return s;
  auto bad = [](const std::string& m) { return absl::InvalidArgumentError("train: " + m); };
  const int n = static_cast<int>(class_ids.size());
  if (n == 0) return bad("class_ids must not be empty");
  if ((generator.label != LabelPlacement::kNone && generator.num_classes != n) ||
      discriminator.num_classes != n) {
    return bad(absl::StrCat("generator.num_classes and discriminator.num_classes must equal the ",
                            n, " class_ids"));
  }
  if (generator.num_joints != discriminator.num_joints) {
    return bad("generator and discriminator num_joints differ");
  }
  if (batch_size <= 0) return bad("batch_size must be positive");
  if (epochs < 0) return bad("epochs must be >= 0");
  if (optimizer != "rmsprop" && optimizer != "adam")
    return bad("optimizer must be rmsprop or adam");
  if (!(learning_rate > 0)) return bad("learning_rate must be positive");
  if (clip_norm < 0) return bad("clip_norm must be >= 0");
  if (!(lr_halflife_epochs >= 0)) return bad("lr_halflife_epochs must be >= 0");
  if (!(mix_weight >= 0)) return bad("mix_weight must be >= 0");
  if (mix_weight > 0 &&
      (!loss.use_discriminator || generator.label == LabelPlacement::kNone || n < 2)) {
    return bad("mix_weight needs the discriminator, a label and at least 2 classes");
  }
  if (mix_teacher != "discriminator" && mix_teacher != "classifier") {
    return bad("mix_teacher must be discriminator or classifier");
  }
  if (mix_teacher == "classifier" && !(mix_weight > 0)) {
    return bad("mix_teacher classifier needs mix_weight > 0");
  }
  if (pad_to < 0 || validate_every < 0 || checkpoint_every < 0) {
    return bad("pad_to, validate_every and checkpoint_every must be >= 0");
  }
  if (threads != 1 && threads != 2) return bad("threads must be 1 or 2");
  if (patience < 0) return bad("patience must be >= 0");
  if (!(ema_decay >= 0 && ema_decay < 1)) return bad("ema_decay must be in [0, 1)");
  if (patience > 0 && validate_every == 0) return bad("patience needs validate_every > 0");
  if (units != "sbu_raw" && units != "metres") return bad("units must be sbu_raw or metres");
  if (heading != "reference" && heading != "robust" && heading != "axis") {
    return bad("heading must be reference, robust or axis");
  }
  if (heading == "axis" && units != "metres") return bad("heading axis needs units metres");
  if (heading == "robust" && units != "metres") return bad("heading robust needs units metres");
  if (origin != "leader" && origin != "follower_start") {
    return bad("origin must be leader or follower_start");
  }
  if (origin == "follower_start" && heading != "axis") {
    return bad("origin follower_start needs heading axis");
  }
  if (!(origin_lag_frames >= 0 && origin_lag_frames <= 1e6)) {
    return bad("origin_lag_frames must be in [0, 1e6]");
  }
  if (heading_frames < 1 || heading_frames > 64) return bad("heading_frames must be in [1, 64]");
  if (exact_bones && units != "metres") return bad("exact_bones needs units metres");
  if (loss_frame != "model" && loss_frame != "paper") {
    return bad("loss_frame must be model or paper");
  }
  if (loss_frame == "paper" && units != "metres") return bad("loss_frame paper needs units metres");
  return absl::OkStatus();
}

namespace {

// "version" (kTrainConfigVersion) comes first, outside: a reader checks it after the rest.
template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Config("generator", &c.generator);
  f.Config("discriminator", &c.discriminator);
  f.Config("loss", &c.loss);
  f.Ints("class_ids", &c.class_ids);
  f.Int("batch_size", &c.batch_size);
  f.Int("epochs", &c.epochs);
  f.Uint64("seed", &c.seed);
  f.String("optimizer", &c.optimizer);
  f.Number("learning_rate", &c.learning_rate);
  f.Number("clip_norm", &c.clip_norm);
  f.Number("lr_halflife_epochs", &c.lr_halflife_epochs, /*write=*/c.lr_halflife_epochs > 0);
  f.Number("mix_weight", &c.mix_weight, /*write=*/c.mix_weight > 0);
  f.String("mix_teacher", &c.mix_teacher, /*write=*/c.mix_teacher != "discriminator");
  f.Number("ema_decay", &c.ema_decay, /*write=*/c.ema_decay > 0);
  f.Int("pad_to", &c.pad_to);
  f.Int("validate_every", &c.validate_every);
  f.Int("checkpoint_every", &c.checkpoint_every);
  f.Int("threads", &c.threads);
  f.Int("patience", &c.patience);
  f.String("units", &c.units);
  f.String("heading", &c.heading);
  f.Int("heading_frames", &c.heading_frames);
  f.String("origin", &c.origin, /*write=*/c.origin != "leader");
  f.Number("origin_lag_frames", &c.origin_lag_frames, /*write=*/c.origin_lag_frames > 0);
  f.Bool("exact_bones", &c.exact_bones);
  f.String("loss_frame", &c.loss_frame, /*write=*/c.loss_frame != "model");
  f.Bool("mirror_copies", &c.mirror_copies, /*write=*/c.mirror_copies);
  f.Bool("role_swap_copies", &c.role_swap_copies, /*write=*/c.role_swap_copies);
}

}  // namespace

Json TrainConfig::ToJson() const {
  JsonWriter w;
  const int version = kTrainConfigVersion;
  w.Int("version", &version);
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<TrainConfig> TrainConfig::FromJson(const Json& j) {
  TrainConfig c;
  JsonFields f(j, "train");
  int version = kTrainConfigVersion;
  f.Int("version", &version);
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (version > kTrainConfigVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat("train config version ", version, " is newer than ", kTrainConfigVersion));
  }
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

absl::StatusOr<NormalizationSpec> NormalizationFor(const TrainConfig& config,
                                                   const Skeleton& skeleton) {
  auto heading = ParseHeading(config.heading);
  if (!heading.ok()) return heading.status();
  auto spec = SpecForSkeleton(skeleton, *heading);
  if (!spec.ok()) return spec.status();
  spec->heading_frames = config.heading_frames;
  spec->origin_at_follower_start = config.origin == "follower_start";
  spec->origin_lag_frames = config.origin_lag_frames;
  return spec;
}

absl::StatusOr<TrainConfig> ConfigFromCheckpoint(const nn::Checkpoint& ckpt) {
  auto it = ckpt.metadata.find("config");
  if (it == ckpt.metadata.end()) {
    return absl::InvalidArgumentError("checkpoint has no \"config\" metadata");
  }
  auto j = Json::Parse(it->second);
  if (!j.ok()) return j.status();
  return TrainConfig::FromJson(*j);
}

}  // namespace mixmatch::gan
