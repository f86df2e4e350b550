// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <future>
#include <limits>
#include <map>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/data/batch.h"
#include "model/gan/json_fields.h"
#include "model/nn/parallel.h"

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
  if (pad_to < 0 || validate_every < 0 || checkpoint_every < 0) {
    return bad("pad_to, validate_every and checkpoint_every must be >= 0");
  }
  if (threads != 1 && threads != 2) return bad("threads must be 1 or 2");
  if (patience < 0) return bad("patience must be >= 0");
  if (patience > 0 && validate_every == 0) return bad("patience needs validate_every > 0");
  if (units != "sbu_raw" && units != "metres") return bad("units must be sbu_raw or metres");
  if (heading != "reference" && heading != "robust") {
    return bad("heading must be reference or robust");
  }
  if (heading == "robust" && units != "metres") return bad("heading robust needs units metres");
  if (heading_frames < 1 || heading_frames > 64) return bad("heading_frames must be in [1, 64]");
  if (exact_bones && units != "metres") return bad("exact_bones needs units metres");
  return absl::OkStatus();
}

Json TrainConfig::ToJson() const {
  Json j = Json::Object();
  j.set("version", kTrainConfigVersion);
  j.set("generator", generator.ToJson());
  j.set("discriminator", discriminator.ToJson());
  j.set("loss", loss.ToJson());
  Json ids = Json::Array();
  for (int c : class_ids) ids.push_back(c);
  j.set("class_ids", std::move(ids));
  j.set("batch_size", batch_size);
  j.set("epochs", epochs);
  j.set("seed", static_cast<int64_t>(seed));
  j.set("optimizer", optimizer);
  j.set("learning_rate", static_cast<double>(learning_rate));
  j.set("clip_norm", clip_norm);
  j.set("pad_to", pad_to);
  j.set("validate_every", validate_every);
  j.set("checkpoint_every", checkpoint_every);
  j.set("threads", threads);
  j.set("patience", patience);
  j.set("units", units);
  j.set("heading", heading);
  j.set("heading_frames", heading_frames);
  j.set("exact_bones", exact_bones);
  return j;
}

absl::StatusOr<TrainConfig> TrainConfig::FromJson(const Json& j) {
  TrainConfig c;
  JsonFields f(j, "train");
  int version = kTrainConfigVersion;
  f.Int("version", &version);
  if (const Json* g = f.Object("generator")) {
    auto v = GeneratorConfig::FromJson(*g);
    if (!v.ok()) return v.status();
    c.generator = *v;
  }
  if (const Json* d = f.Object("discriminator")) {
    auto v = DiscriminatorConfig::FromJson(*d);
    if (!v.ok()) return v.status();
    c.discriminator = *v;
  }
  if (const Json* l = f.Object("loss")) {
    auto v = LossConfig::FromJson(*l);
    if (!v.ok()) return v.status();
    c.loss = *v;
  }
  f.Ints("class_ids", &c.class_ids);
  f.Int("batch_size", &c.batch_size);
  f.Int("epochs", &c.epochs);
  f.Uint64("seed", &c.seed);
  f.String("optimizer", &c.optimizer);
  f.Number("learning_rate", &c.learning_rate);
  f.Number("clip_norm", &c.clip_norm);
  f.Int("pad_to", &c.pad_to);
  f.Int("validate_every", &c.validate_every);
  f.Int("checkpoint_every", &c.checkpoint_every);
  f.Int("threads", &c.threads);
  f.Int("patience", &c.patience);
  f.String("units", &c.units);
  f.String("heading", &c.heading);
  f.Int("heading_frames", &c.heading_frames);
  f.Bool("exact_bones", &c.exact_bones);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (version > kTrainConfigVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat("train config version ", version, " is newer than ", kTrainConfigVersion));
  }
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

// ---------------------------------------------------------------------------------------------

namespace {

struct PreparedBatch {
  Batch batch;
  Mat mask;                  // (T, B)
  Mat labels;                // (B, N) one-hot
  std::vector<int> classes;  // (B) label indices
  Mat bones;                 // (B, J) the true followers' bone lengths (exact bones only)
};

absl::StatusOr<PreparedBatch> Prepare(const TrainConfig& c, const std::vector<MotionSequence>& seqs,
                                      const std::vector<int>& idx) {
  PreparedBatch p;
  p.batch = MakeBatch(seqs, idx, c.pad_to);
  p.mask = p.batch.mask;
  const int n = static_cast<int>(c.class_ids.size());
  p.labels = Mat::Zero(p.batch.batch_size, n);
  for (int b = 0; b < p.batch.batch_size; ++b) {
    const int k = c.LabelIndex(p.batch.class_ids[b]);
    if (k < 0) {
      return absl::InvalidArgumentError(absl::StrCat("sequence ", seqs[idx[b]].id, " has class ",
                                                     p.batch.class_ids[b],
                                                     " which is not in class_ids"));
    }
    p.labels(b, k) = 1;
    p.classes.push_back(k);
  }
  if (c.generator.exact_bones()) {
    const int J = c.generator.num_joints;
    p.bones.resize(p.batch.batch_size, J);
    for (int b = 0; b < p.batch.batch_size; ++b) {
      const std::vector<float> len =
          MeanBoneLengths(seqs[idx[b]].follower_frames(), c.generator.bone_parents);
      for (int j = 0; j < J; ++j) p.bones(b, j) = len[j];
    }
  }
  return p;
}

std::vector<std::vector<int>> EvalBatches(const std::vector<MotionSequence>& seqs,
                                          const std::vector<int>& indices, int batch_size) {
  return BucketByLength(seqs, indices, batch_size, /*seed=*/0);
}

std::string OptPrefix(const char* which) { return absl::StrCat(which, "."); }

// Moves an optimiser's exported state into ckpt with its metadata keys prefixed.
void ExportOptimizer(const nn::Optimizer& opt, const char* which, nn::Checkpoint* ckpt) {
  nn::Checkpoint tmp;
  opt.ExportState(&tmp);
  for (auto& [k, v] : tmp.metadata) ckpt->metadata[OptPrefix(which) + k] = v;
  for (auto& [name, m] : tmp.tensors) ckpt->Add(name, std::move(m));
}

absl::Status ImportOptimizer(const nn::Checkpoint& ckpt, const char* which,
                             const nn::ParamRegistry& reg, nn::Optimizer* opt) {
  nn::Checkpoint tmp;
  const std::string prefix = OptPrefix(which);
  for (const auto& [k, v] : ckpt.metadata) {
    if (k.rfind(prefix, 0) == 0) tmp.metadata[k.substr(prefix.size())] = v;
  }
  // Only this registry's slots: "optimizer/<param>/<slot>" of its parameters.
  for (const auto& [name, m] : ckpt.tensors) {
    for (const auto& e : reg.entries()) {
      if (name.rfind("optimizer/" + e.name + "/", 0) == 0) {
        tmp.Add(name, m);
        break;
      }
    }
  }
  return opt->ImportState(tmp, reg);
}

std::unique_ptr<nn::Optimizer> MakeOptimizer(const TrainConfig& c) {
  if (c.optimizer == "adam") {
    nn::AdamOptions o;
    o.learning_rate = c.learning_rate;
    return std::make_unique<nn::Adam>(o);
  }
  nn::RmsPropOptions o;
  o.learning_rate = c.learning_rate;
  return std::make_unique<nn::RmsProp>(o);
}

absl::Status Register(nn::ParamRegistry* reg, std::vector<nn::NamedTensor<float>> values,
                      std::vector<nn::NamedTensor<float>> grads) {
  for (size_t i = 0; i < values.size(); ++i) {
    if (auto s = reg->Add(values[i].name, values[i].tensor, grads[i].tensor); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<float> MeanBoneLengths(const Frames& person, const std::vector<int>& parents,
                                   int frames) {
  const int J = static_cast<int>(parents.size());
  const int T = frames < 0 ? static_cast<int>(person.rows())
                           : std::min<int>(frames, static_cast<int>(person.rows()));
  std::vector<float> out(J, 0.0f);
  for (int j = 0; j < J; ++j) {
    const int p = parents[j];
    if (p < 0 || T == 0) continue;
    double sum = 0;
    for (int t = 0; t < T; ++t) {
      sum += (person.block(t, 3 * j, 1, 3) - person.block(t, 3 * p, 1, 3)).cast<double>().norm();
    }
    out[j] = static_cast<float>(sum / T);
  }
  return out;
}

std::vector<float> TypicalFollowerBones(const std::vector<MotionSequence>& seqs,
                                        const std::vector<int>& indices,
                                        const std::vector<int>& parents) {
  const int J = static_cast<int>(parents.size());
  std::vector<std::vector<float>> per_bone(J);
  for (int i : indices) {
    const std::vector<float> len = MeanBoneLengths(seqs[i].follower_frames(), parents);
    for (int j = 0; j < J; ++j) per_bone[j].push_back(len[j]);
  }
  std::vector<float> out(J, 0.0f);
  for (int j = 0; j < J; ++j) {
    auto& v = per_bone[j];
    if (v.empty() || parents[j] < 0) continue;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    out[j] = v[v.size() / 2];
  }
  return out;
}

absl::StatusOr<std::vector<Frames>> GenerateFollowers(const TrainConfig& c,
                                                      const GeneratorParams<float>& g,
                                                      const std::vector<MotionSequence>& seqs,
                                                      const std::vector<int>& indices,
                                                      const Mat* label) {
  if (label != nullptr && (label->rows() != 1 || label->cols() != c.generator.num_classes)) {
    return absl::InvalidArgumentError(absl::StrCat("label: expected (1, ", c.generator.num_classes,
                                                   "), got (", label->rows(), ", ", label->cols(),
                                                   ")"));
  }
  std::vector<Frames> out(indices.size());
  std::map<int, size_t> where;
  for (size_t i = 0; i < indices.size(); ++i) where[indices[i]] = i;
  for (const auto& idx : EvalBatches(seqs, indices, c.batch_size)) {
    auto p = Prepare(c, seqs, idx);
    if (!p.ok()) return p.status();
    if (label != nullptr) p->labels = label->replicate(p->batch.batch_size, 1);
    Mat y;
    GeneratorCache<float> cache;
    if (auto s = GeneratorForward(c.generator, g, p->batch.leader, p->labels, p->batch.lengths, &y,
                                  &cache);
        !s.ok()) {
      return s;
    }
    const int B = p->batch.batch_size;
    for (int b = 0; b < B; ++b) {
      Frames f(p->batch.lengths[b], y.cols());
      for (int t = 0; t < p->batch.lengths[b]; ++t) f.row(t) = y.row(t * B + b);
      out[where[idx[b]]] = std::move(f);
    }
  }
  return out;
}

Evaluation AfdOfFollowers(const TrainConfig& c, const std::vector<MotionSequence>& seqs,
                          const std::vector<int>& indices, const std::vector<Frames>& followers) {
  const int n = static_cast<int>(c.class_ids.size());
  Evaluation e;
  e.afd.assign(n, 0.0);
  e.count.assign(n, 0);
  double total = 0;
  for (size_t i = 0; i < indices.size(); ++i) {
    const MotionSequence& s = seqs[indices[i]];
    const Frames& truth = s.follower_frames();
    const Frames& pred = followers[i];
    double sum = 0;
    for (int t = 0; t < pred.rows(); ++t) {
      sum += (pred.row(t) - truth.row(t)).cast<double>().squaredNorm();
    }
    const double afd = pred.rows() > 0 ? sum / pred.rows() : 0.0;
    const int k = c.LabelIndex(s.class_id);
    if (k >= 0) {
      e.afd[k] += afd;
      e.count[k] += 1;
    }
    total += afd;
  }
  for (int k = 0; k < n; ++k) {
    e.afd[k] = e.count[k] > 0 ? e.afd[k] / e.count[k] : std::numeric_limits<double>::quiet_NaN();
  }
  e.mean_afd = indices.empty() ? 0.0 : total / indices.size();
  return e;
}

absl::StatusOr<Evaluation> EvaluateAfd(const TrainConfig& c, const GeneratorParams<float>& g,
                                       const std::vector<MotionSequence>& seqs,
                                       const std::vector<int>& indices) {
  auto gen = GenerateFollowers(c, g, seqs, indices);
  if (!gen.ok()) return gen.status();
  return AfdOfFollowers(c, seqs, indices, *gen);
}

// ---------------------------------------------------------------------------------------------

bool EarlyStopping::Update(int epoch, double mean_afd) {
  if (mean_afd < best_afd) {
    best_afd = mean_afd;
    best_epoch = epoch;
    stale = 0;
    return true;
  }
  ++stale;
  return false;
}

void EarlyStopping::ToMetadata(std::map<std::string, std::string>* metadata) const {
  (*metadata)["early_stopping.best_epoch"] = absl::StrCat(best_epoch);
  (*metadata)["early_stopping.best_afd"] = absl::StrFormat("%.17g", best_afd);
  (*metadata)["early_stopping.stale"] = absl::StrCat(stale);
}

absl::StatusOr<EarlyStopping> EarlyStopping::FromMetadata(
    const std::map<std::string, std::string>& metadata) {
  EarlyStopping e;
  auto get = [&](const char* key) -> const std::string* {
    auto it = metadata.find(std::string("early_stopping.") + key);
    return it == metadata.end() ? nullptr : &it->second;
  };
  const std::string* be = get("best_epoch");
  const std::string* ba = get("best_afd");
  const std::string* st = get("stale");
  if (be == nullptr && ba == nullptr && st == nullptr) return e;
  if (be == nullptr || ba == nullptr || st == nullptr || !absl::SimpleAtoi(*be, &e.best_epoch) ||
      !absl::SimpleAtod(*ba, &e.best_afd) || !absl::SimpleAtoi(*st, &e.stale) || e.best_epoch < 0 ||
      e.stale < 0) {
    return absl::InvalidArgumentError("checkpoint metadata early_stopping.* is incomplete or bad");
  }
  return e;
}

// ---------------------------------------------------------------------------------------------

Trainer::Trainer(const TrainConfig& config) : config_(config) {}

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainConfig& config) {
  if (auto s = config.Validate(); !s.ok()) return s;
  std::unique_ptr<Trainer> t(new Trainer(config));
  if (auto s = t->Setup(); !s.ok()) return s;
  return t;
}

absl::Status Trainer::Setup() {
  nn::Rng rng(config_.seed);
  g_ = GeneratorParams<float>::Init(config_.generator, &rng);
  g_grad_ = GeneratorParams<float>::Zeros(config_.generator);
  d_ = DiscriminatorParams<float>::Init(config_.discriminator, &rng);
  d_grad_ = DiscriminatorParams<float>::Zeros(config_.discriminator);
  if (config_.threads > 1) d_grad_real_ = DiscriminatorParams<float>::Zeros(config_.discriminator);
  if (auto s = Register(&g_reg_, g_.Tensors(config_.generator), g_grad_.Tensors(config_.generator));
      !s.ok()) {
    return s;
  }
  if (auto s = Register(&d_reg_, d_.Tensors(), d_grad_.Tensors()); !s.ok()) {
    return s;
  }
  g_opt_ = MakeOptimizer(config_);
  d_opt_ = MakeOptimizer(config_);
  return absl::OkStatus();
}

absl::StatusOr<EpochStats> Trainer::TrainEpoch(const std::vector<MotionSequence>& seqs,
                                               const std::vector<int>& indices) {
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  EpochStats st;
  if (indices.empty()) return absl::InvalidArgumentError("TrainEpoch: no training sequences");
  const auto& bones = seqs[indices[0]].skeleton->bones();
  const bool use_d = config_.loss.use_discriminator;
  const auto batches =
      BucketByLength(seqs, indices, config_.batch_size, config_.seed + 1000003ULL * epoch_);
  for (const auto& idx : batches) {
    auto p = Prepare(config_, seqs, idx);
    if (!p.ok()) return p.status();
    const Batch& b = p->batch;
    using Clock = std::chrono::steady_clock;
    auto seconds_since = [](Clock::time_point t) {
      return std::chrono::duration<double>(Clock::now() - t).count();
    };
    auto t0 = Clock::now();
    Mat fake;
    GeneratorCache<float> gcache;
    const Mat* bones_ptr = config_.generator.exact_bones() ? &p->bones : nullptr;
    if (use_d && config_.threads > 1) {
      // The real pass on a second thread, G(A) and the fake pass here; sum fake + real.
      const DiscriminatorConfig& dc = config_.discriminator;
      const std::vector<float> w = ClassWeights<float>(dc, p->classes);
      for (auto& nt : d_grad_real_.Tensors()) nt.tensor->setZero();
      d_reg_.ZeroGrad();
      const Mat real_targets = RealTargets<float>(dc, p->classes);
      auto real = std::async(std::launch::async, [&] {
        return DiscriminatorPass<float>(dc, d_, b.follower, b.lengths, real_targets, w,
                                        /*is_real=*/true, &d_grad_real_);
      });
      absl::Status gs = GeneratorForward(config_.generator, g_, b.leader, p->labels, b.lengths,
                                         &fake, &gcache, bones_ptr);
      absl::StatusOr<double> fl = absl::InternalError("G forward failed");
      if (gs.ok()) {
        fl = DiscriminatorPass<float>(dc, d_, fake, b.lengths, FakeTargets<float>(dc, b.batch_size),
                                      w, /*is_real=*/false, &d_grad_);
      }
      absl::StatusOr<double> rl = real.get();
      st.g_forward_seconds += seconds_since(t0);
      t0 = Clock::now();
      if (!gs.ok()) return gs;
      if (!fl.ok()) return fl.status();
      if (!rl.ok()) return rl.status();
      auto dst = d_grad_.Tensors();
      auto src = d_grad_real_.Tensors();
      for (size_t i = 0; i < dst.size(); ++i) *dst[i].tensor += *src[i].tensor;
      if (config_.clip_norm > 0) d_reg_.ClipGradNorm(config_.clip_norm);
      if (auto s = d_opt_->Step(d_reg_); !s.ok()) return s;
      st.d_loss += *rl + *fl;
    } else {
      if (auto s = GeneratorForward(config_.generator, g_, b.leader, p->labels, b.lengths, &fake,
                                    &gcache, bones_ptr);
          !s.ok()) {
        return s;
      }
      st.g_forward_seconds += seconds_since(t0);
      t0 = Clock::now();
      // Discriminator step.
      if (use_d) {
        d_reg_.ZeroGrad();
        auto dl = DiscriminatorLoss<float>(config_.discriminator, d_, b.follower, fake, b.lengths,
                                           p->classes, &d_grad_);
        if (!dl.ok()) return dl.status();
        if (config_.clip_norm > 0) d_reg_.ClipGradNorm(config_.clip_norm);
        if (auto s = d_opt_->Step(d_reg_); !s.ok()) return s;
        st.d_loss += dl->total;
      }
    }
    st.d_step_seconds += seconds_since(t0);
    t0 = Clock::now();
    // Generator step. threads = 2: D's two directions (adversarial pass) and G's stream
    // backward halves run on two threads (nn::ParallelScope; bit-identical to one thread).
    const nn::ParallelScope parallel(config_.threads > 1);
    g_reg_.ZeroGrad();
    Mat d_fake;
    LossTerms terms =
        ReconstructionLoss<float>(config_.loss, fake, b.follower, p->mask, bones, &d_fake);
    if (use_d) {
      Mat d_adv;
      auto adv =
          GeneratorAdversarialLoss<float>(config_.discriminator, d_, fake, b.lengths, p->classes,
                                          static_cast<float>(config_.loss.lambda_adv), &d_adv);
      if (!adv.ok()) return adv.status();
      terms.adv = *adv;
      terms.total += config_.loss.lambda_adv * *adv;
      d_fake += d_adv;
    }
    st.g_adv_seconds += seconds_since(t0);
    t0 = Clock::now();
    GeneratorBackward(config_.generator, g_, gcache, d_fake, &g_grad_);
    if (config_.clip_norm > 0) g_reg_.ClipGradNorm(config_.clip_norm);
    if (auto s = g_opt_->Step(g_reg_); !s.ok()) return s;
    st.g_backward_seconds += seconds_since(t0);
    st.g_loss += terms.total;
    st.g_terms.adv += terms.adv;
    st.g_terms.bone += terms.bone;
    st.g_terms.continuity += terms.continuity;
    st.g_terms.l1 += terms.l1;
    st.sequences += b.batch_size;
  }
  const double nb = static_cast<double>(batches.size());
  st.d_loss /= nb;
  st.g_loss /= nb;
  st.g_terms.adv /= nb;
  st.g_terms.bone /= nb;
  st.g_terms.continuity /= nb;
  st.g_terms.l1 /= nb;
  st.g_terms.total = st.g_loss;
  ++epoch_;
  st.epoch = epoch_;
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  st.cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  return st;
}

nn::Checkpoint Trainer::ToCheckpoint() const {
  nn::Checkpoint ckpt = g_reg_.ToCheckpoint();
  nn::Checkpoint d = d_reg_.ToCheckpoint();
  for (auto& [name, m] : d.tensors) ckpt.Add(name, m);
  ExportOptimizer(*g_opt_, "g", &ckpt);
  ExportOptimizer(*d_opt_, "d", &ckpt);
  ckpt.metadata["config"] = config_.ToJson().Dump();
  ckpt.metadata["epoch"] = absl::StrCat(epoch_);
  return ckpt;
}

absl::Status Trainer::Restore(const nn::Checkpoint& ckpt) {
  auto cfg = ConfigFromCheckpoint(ckpt);
  if (!cfg.ok()) return cfg.status();
  if (cfg->generator.ToJson().Dump() != config_.generator.ToJson().Dump() ||
      cfg->discriminator.ToJson().Dump() != config_.discriminator.ToJson().Dump()) {
    return absl::InvalidArgumentError("Restore: the checkpoint's architecture differs");
  }
  auto it = ckpt.metadata.find("epoch");
  int epoch = 0;
  if (it == ckpt.metadata.end() || !absl::SimpleAtoi(it->second, &epoch) || epoch < 0) {
    return absl::InvalidArgumentError("Restore: checkpoint has no valid epoch");
  }
  if (auto s = g_reg_.LoadFrom(ckpt); !s.ok()) return s;
  if (auto s = d_reg_.LoadFrom(ckpt); !s.ok()) return s;
  if (auto s = ImportOptimizer(ckpt, "g", g_reg_, g_opt_.get()); !s.ok()) return s;
  if (auto s = ImportOptimizer(ckpt, "d", d_reg_, d_opt_.get()); !s.ok()) return s;
  epoch_ = epoch;
  return absl::OkStatus();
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

namespace {

// An upper bound of the generator's parameter count for config c (in double: a hostile config
// must not overflow it): what GeneratorParams::Zeros would allocate, give or take the biases.
double GeneratorParamsBound(const GeneratorConfig& c) {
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

absl::Status LoadGenerator(const nn::Checkpoint& ckpt, TrainConfig* config,
                           GeneratorParams<float>* g) {
  auto cfg = ConfigFromCheckpoint(ckpt);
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
  GeneratorParams<float> params = GeneratorParams<float>::Zeros(cfg->generator);
  GeneratorParams<float> grads = GeneratorParams<float>::Zeros(cfg->generator);
  nn::ParamRegistry reg;
  if (auto s = Register(&reg, params.Tensors(cfg->generator), grads.Tensors(cfg->generator));
      !s.ok()) {
    return s;
  }
  if (auto s = reg.LoadFrom(ckpt); !s.ok()) return s;
  *config = *cfg;
  *g = std::move(params);
  return absl::OkStatus();
}

}  // namespace mixmatch::gan
