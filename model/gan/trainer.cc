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
#include "model/nn/parallel.h"
#include "model/util/json_fields.h"

namespace mixmatch::gan {

// ---------------------------------------------------------------------------------------------

namespace {

struct PreparedBatch {
  Batch batch;
  Mat mask;                  // (T, B)
  Mat labels;                // (B, N) one-hot
  std::vector<int> classes;  // (B) label indices
  Mat bones;                 // (B, J) the true followers' bone lengths (exact bones only)
  Mat l1_maps;               // (T*B, 9) loss_frame "paper": the L1 term's maps (else empty)
};

absl::StatusOr<PreparedBatch> Prepare(const TrainConfig& c, const std::vector<MotionSequence>& seqs,
                                      const std::vector<int>& idx,
                                      const std::vector<Frames>* l1_maps) {
  PreparedBatch p;
  p.batch = MakeBatch(seqs, idx, c.pad_to);
  p.mask = p.batch.mask;
  if (l1_maps != nullptr) {
    const int B = p.batch.batch_size;
    p.l1_maps = Mat::Zero(static_cast<Eigen::Index>(p.batch.max_len) * B, 9);
    for (int b = 0; b < B; ++b) {
      const Frames& m = (*l1_maps)[idx[b]];
      if (m.cols() != 9 || m.rows() < p.batch.lengths[b]) {
        return absl::InvalidArgumentError(
            absl::StrCat("sequence ", seqs[idx[b]].id, ": its L1 maps are (", m.rows(), ", ",
                         m.cols(), "), need (", p.batch.lengths[b], ", 9)"));
      }
      for (int t = 0; t < p.batch.lengths[b]; ++t) p.l1_maps.row(t * B + b) = m.row(t);
    }
  }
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

// TrainConfig::mix_weight: for each sequence of a batch, its own label index a and one other b
// drawn from rng -> labels (B, N) = e_a + e_b and the class targets (B, N) = (e_a + e_b) / 2.
void MixLabels(const std::vector<int>& classes, int n, nn::Rng* rng, Mat* labels, Mat* targets) {
  const int B = static_cast<int>(classes.size());
  *labels = Mat::Zero(B, n);
  *targets = Mat::Zero(B, n);
  for (int b = 0; b < B; ++b) {
    const int a = classes[b];
    int other = static_cast<int>(rng->Next() % static_cast<uint64_t>(n - 1));
    if (other >= a) ++other;
    (*labels)(b, a) = (*labels)(b, other) = 1;
    (*targets)(b, a) = (*targets)(b, other) = 0.5f;
  }
}

}  // namespace

double LearningRateAt(const TrainConfig& c, int epoch) {
  if (c.lr_halflife_epochs <= 0) return c.learning_rate;
  return c.learning_rate * std::exp2(-epoch / c.lr_halflife_epochs);
}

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
                                                      const Mat* label, FollowerBones bones) {
  if (label != nullptr && (label->rows() != 1 || label->cols() != c.generator.num_classes)) {
    return absl::InvalidArgumentError(absl::StrCat("label: expected (1, ", c.generator.num_classes,
                                                   "), got (", label->rows(), ", ", label->cols(),
                                                   ")"));
  }
  std::vector<Frames> out(indices.size());
  std::map<int, size_t> where;
  for (size_t i = 0; i < indices.size(); ++i) where[indices[i]] = i;
  for (const auto& idx : EvalBatches(seqs, indices, c.batch_size)) {
    auto p = Prepare(c, seqs, idx, nullptr);
    if (!p.ok()) return p.status();
    if (label != nullptr) p->labels = label->replicate(p->batch.batch_size, 1);
    Mat y;
    GeneratorCache<float> cache;
    const Mat* recorded =
        bones == FollowerBones::kRecorded && c.generator.exact_bones() ? &p->bones : nullptr;
    if (auto s = GeneratorForward(c.generator, g, p->batch.leader, p->labels, p->batch.lengths, &y,
                                  &cache, recorded);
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
  }
  int classes = 0;
  for (int k = 0; k < n; ++k) {
    e.afd[k] = e.count[k] > 0 ? e.afd[k] / e.count[k] : std::numeric_limits<double>::quiet_NaN();
    if (e.count[k] > 0) e.mean_afd += e.afd[k], ++classes;
  }
  e.mean_afd = classes > 0 ? e.mean_afd / classes : 0.0;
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
  if (teacher_on()) {
    // Its own stream, so that G and D start as without it.
    nn::Rng teacher_rng(config_.seed ^ 0xC1A55F1E5ULL);
    c_ = DiscriminatorParams<float>::Init(config_.discriminator, &teacher_rng);
    c_grad_ = DiscriminatorParams<float>::Zeros(config_.discriminator);
    if (auto s = c_reg_.AddLayer("teacher", &c_, &c_grad_); !s.ok()) return s;
    c_opt_ = MakeOptimizer(config_);
  }
  if (ema_on()) g_ema_ = g_;
  return absl::OkStatus();
}

void Trainer::UpdateAverage() {
  const auto w = g_.Tensors(config_.generator);
  const auto a = g_ema_.Tensors(config_.generator);
  const float decay = static_cast<float>(config_.ema_decay);
  for (size_t i = 0; i < w.size(); ++i) {
    *a[i].tensor = decay * *a[i].tensor + (1.0f - decay) * *w[i].tensor;
  }
}

absl::StatusOr<EpochStats> Trainer::TrainEpoch(const std::vector<MotionSequence>& seqs,
                                               const std::vector<int>& indices,
                                               const std::vector<Frames>* l1_maps) {
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  EpochStats st;
  if (indices.empty()) return absl::InvalidArgumentError("TrainEpoch: no training sequences");
  if ((config_.loss_frame == "paper") != (l1_maps != nullptr)) {
    return absl::InvalidArgumentError(
        l1_maps == nullptr ? "TrainEpoch: loss_frame paper needs the L1 maps of the sequences"
                           : "TrainEpoch: L1 maps given but loss_frame is model");
  }
  if (l1_maps != nullptr && l1_maps->size() != seqs.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("TrainEpoch: ", l1_maps->size(), " L1 maps for ", seqs.size(), " sequences"));
  }
  const auto& bones = seqs[indices[0]].skeleton->bones();
  const bool use_d = config_.loss.use_discriminator;
  st.learning_rate = LearningRateAt(config_, epoch_);
  g_opt_->set_learning_rate(static_cast<float>(st.learning_rate));
  d_opt_->set_learning_rate(static_cast<float>(st.learning_rate));
  if (teacher_on()) c_opt_->set_learning_rate(static_cast<float>(st.learning_rate));
  const auto batches =
      BucketByLength(seqs, indices, config_.batch_size, config_.seed + 1000003ULL * epoch_);
  const bool mix = use_d && config_.mix_weight > 0;
  nn::Rng mix_rng(config_.seed ^ (0x9E3779B97F4A7C15ULL * (static_cast<uint64_t>(epoch_) + 1)));
  for (const auto& idx : batches) {
    auto p = Prepare(config_, seqs, idx, l1_maps);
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
    if (teacher_on()) {  // the mix term's classifier learns the real followers' classes
      const DiscriminatorConfig& dc = config_.discriminator;
      c_reg_.ZeroGrad();
      auto cl = DiscriminatorPass<float>(dc, c_, b.follower, b.lengths,
                                         RealTargets<float>(dc, p->classes),
                                         ClassWeights<float>(dc, p->classes),
                                         /*is_real=*/true, &c_grad_);
      if (!cl.ok()) return cl.status();
      if (config_.clip_norm > 0) c_reg_.ClipGradNorm(config_.clip_norm);
      if (auto s = c_opt_->Step(c_reg_); !s.ok()) return s;
      st.teacher_loss += *cl;
    }
    st.d_step_seconds += seconds_since(t0);
    t0 = Clock::now();
    // Generator step. threads = 2: D's two directions (adversarial pass) and G's stream
    // backward halves run on two threads (nn::ParallelScope; bit-identical to one thread).
    const nn::ParallelScope parallel(config_.threads > 1);
    g_reg_.ZeroGrad();
    Mat d_fake;
    LossTerms terms =
        ReconstructionLoss<float>(config_.loss, fake, b.follower, p->mask, bones, &d_fake,
                                  l1_maps != nullptr ? &p->l1_maps : nullptr);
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
    if (mix) {  // the same leaders with a two-class label; only the teacher's class head judges
      Mat mix_labels, mix_targets, mix_fake, d_mix;
      MixLabels(p->classes, static_cast<int>(config_.class_ids.size()), &mix_rng, &mix_labels,
                &mix_targets);
      GeneratorCache<float> mix_cache;
      if (auto s = GeneratorForward(config_.generator, g_, b.leader, mix_labels, b.lengths,
                                    &mix_fake, &mix_cache, bones_ptr);
          !s.ok()) {
        return s;
      }
      const double w = config_.mix_weight * config_.loss.lambda_adv;
      auto ml = GeneratorClassLoss<float>(config_.discriminator, mix_teacher(), mix_fake, b.lengths,
                                          mix_targets, static_cast<float>(w), &d_mix);
      if (!ml.ok()) return ml.status();
      terms.mix = *ml;
      terms.total += w * *ml;
      GeneratorBackward(config_.generator, g_, mix_cache, d_mix, &g_grad_);
    }
    st.g_adv_seconds += seconds_since(t0);
    t0 = Clock::now();
    GeneratorBackward(config_.generator, g_, gcache, d_fake, &g_grad_);
    if (config_.clip_norm > 0) g_reg_.ClipGradNorm(config_.clip_norm);
    if (auto s = g_opt_->Step(g_reg_); !s.ok()) return s;
    if (ema_on()) UpdateAverage();
    st.g_backward_seconds += seconds_since(t0);
    st.g_loss += terms.total;
    st.g_terms.adv += terms.adv;
    st.g_terms.bone += terms.bone;
    st.g_terms.continuity += terms.continuity;
    st.g_terms.l1 += terms.l1;
    st.g_terms.l2 += terms.l2;
    st.g_terms.mix += terms.mix;
    st.sequences += b.batch_size;
  }
  const double nb = static_cast<double>(batches.size());
  st.d_loss /= nb;
  st.teacher_loss /= nb;
  st.g_loss /= nb;
  st.g_terms.adv /= nb;
  st.g_terms.bone /= nb;
  st.g_terms.continuity /= nb;
  st.g_terms.l1 /= nb;
  st.g_terms.l2 /= nb;
  st.g_terms.mix /= nb;
  st.g_terms.total = st.g_loss;
  ++epoch_;
  st.epoch = epoch_;
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  st.cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  return st;
}

nn::Checkpoint Trainer::ToCheckpoint() const {
  nn::Checkpoint ckpt;
  if (ema_on()) {
    // Tensors() hands out mutable pointers; they are only read here.
    auto& average = const_cast<GeneratorParams<float>&>(g_ema_);
    for (const auto& t : average.Tensors(config_.generator)) ckpt.Add(t.name, *t.tensor);
    for (const auto& e : g_reg_.entries()) ckpt.Add("train/" + e.name, *e.value);
  } else {
    ckpt = g_reg_.ToCheckpoint();
  }
  nn::Checkpoint d = d_reg_.ToCheckpoint();
  for (auto& [name, m] : d.tensors) ckpt.Add(name, m);
  ExportOptimizer(*g_opt_, "g", &ckpt);
  ExportOptimizer(*d_opt_, "d", &ckpt);
  if (teacher_on()) {
    nn::Checkpoint c = c_reg_.ToCheckpoint();
    for (auto& [name, m] : c.tensors) ckpt.Add(name, m);
    ExportOptimizer(*c_opt_, "teacher", &ckpt);
  }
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
  if (ema_on() && ckpt.Find("train/" + g_reg_.entries().front().name) != nullptr) {
    // The average under the generator's names, the trained weights under "train/".
    nn::Checkpoint trained;
    for (const auto& e : g_reg_.entries()) {
      const Mat* m = ckpt.Find("train/" + e.name);
      if (m == nullptr)
        return absl::NotFoundError("checkpoint has no tensor \"train/" + e.name + "\"");
      trained.Add(e.name, *m);
    }
    if (auto s = g_reg_.LoadFrom(trained); !s.ok()) return s;
    nn::ParamRegistry average;
    std::vector<Mat> unused(g_reg_.entries().size());
    size_t i = 0;
    for (const auto& t : g_ema_.Tensors(config_.generator)) {
      if (auto s = average.Add(t.name, t.tensor, &unused[i++]); !s.ok()) return s;
    }
    if (auto s = average.LoadFrom(ckpt); !s.ok()) return s;
  } else {
    if (auto s = g_reg_.LoadFrom(ckpt); !s.ok()) return s;
    if (ema_on()) g_ema_ = g_;  // a checkpoint written without the average starts it here
  }
  if (auto s = d_reg_.LoadFrom(ckpt); !s.ok()) return s;
  if (auto s = ImportOptimizer(ckpt, "g", g_reg_, g_opt_.get()); !s.ok()) return s;
  if (auto s = ImportOptimizer(ckpt, "d", d_reg_, d_opt_.get()); !s.ok()) return s;
  if (teacher_on()) {
    if (auto s = c_reg_.LoadFrom(ckpt); !s.ok()) return s;
    if (auto s = ImportOptimizer(ckpt, "teacher", c_reg_, c_opt_.get()); !s.ok()) return s;
  }
  epoch_ = epoch;
  return absl::OkStatus();
}

}  // namespace mixmatch::gan
