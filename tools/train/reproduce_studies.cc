#include "tools/train/reproduce_studies.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "model/data/batch.h"
#include "model/eval/diversity.h"
#include "model/eval/fid.h"
#include "model/eval/pose_metrics.h"
#include "model/eval/tsne.h"
#include "model/gan/discriminator.h"
#include "model/gan/trainer.h"
#include "model/nn/checkpoint.h"
#include "model/nn/loss.h"
#include "model/nn/params.h"
#include "model/serving/generator_file.h"

namespace mixmatch::tools {
namespace {

using Generator = serving::LoadedGenerator;

absl::StatusOr<Generator> Load(const std::string& path) { return serving::ReadGenerator(path); }

// Rows of `features` whose class_of equals `id`.
nn::MatD RowsOf(const nn::MatD& features, const std::vector<int>& class_of, int id) {
  std::vector<int> rows;
  for (size_t i = 0; i < class_of.size(); ++i) {
    if (class_of[i] == id) rows.push_back(static_cast<int>(i));
  }
  nn::MatD out(static_cast<int>(rows.size()), features.cols());
  for (size_t i = 0; i < rows.size(); ++i) out.row(static_cast<int>(i)) = features.row(rows[i]);
  return out;
}

double NaN() { return std::numeric_limits<double>::quiet_NaN(); }

// Every real follower of the data set once (the folds hold the same sequences).
void RealFollowers(const std::map<int, EvalData>& data, std::vector<Frames>* motions,
                   std::vector<int>* class_of) {
  const EvalData& d = data.begin()->second;
  for (const MotionSequence& s : d.seqs) {
    motions->push_back(s.follower_frames());
    class_of->push_back(s.class_id);
  }
}

}  // namespace

absl::StatusOr<FidResult> ComputeFid(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data,
                                     const FoldModels& models) {
  if (data.empty() || models.checkpoint.empty()) {
    return absl::InvalidArgumentError("FID: no folds");
  }
  std::vector<Frames> gen, truth;
  std::vector<int> gen_class;
  // Metric poses (metres, the SBU camera frame) of the generated and real followers and the
  // leaders, for MPJPE and the physical metrics.
  std::vector<Frames> gen_m, truth_m, leader_m;
  std::vector<double> mpjpe, afd_m2;
  const Skeleton* skeleton = nullptr;
  for (const auto& [fold, path] : models.checkpoint) {
    auto it = data.find(fold);
    if (it == data.end()) return absl::NotFoundError(absl::StrCat("FID: no data for fold ", fold));
    const EvalData& d = it->second;
    auto g = Load(path);
    if (!g.ok()) return g.status();
    auto f = gan::GenerateFollowers(g->config, g->params, d.seqs, d.split.test);
    if (!f.ok()) return f.status();
    auto to_metres = [&](const Frames& x, int i) {
      return d.raw_units ? eval::SbuNormalizedRawToMetres(x, d.transforms[i])
                         : Denormalize(x, d.transforms[i]);
    };
    for (size_t n = 0; n < f->size(); ++n) {
      const int i = d.split.test[n];
      const MotionSequence& s = d.seqs[i];
      skeleton = s.skeleton.get();
      gen_m.push_back(to_metres((*f)[n], i));
      truth_m.push_back(to_metres(s.follower_frames(), i));
      leader_m.push_back(to_metres(s.leader_frames(), i));
      mpjpe.push_back(1000 * eval::SequenceMpjpe(gen_m.back(), truth_m.back()));
      afd_m2.push_back(eval::SequenceAfd(gen_m.back(), truth_m.back()));
      gen.push_back(std::move((*f)[n]));
      truth.push_back(s.follower_frames());
      gen_class.push_back(s.class_id);
    }
  }
  std::vector<Frames> real;
  std::vector<int> real_class;
  RealFollowers(data, &real, &real_class);
  auto gen_out = recognizer.Run(gen);
  if (!gen_out.ok()) return gen_out.status();
  auto real_out = recognizer.Run(real);
  if (!real_out.ok()) return real_out.status();
  FidResult r;
  r.generated = static_cast<int>(gen.size());
  for (int id : recognizer.config().class_ids) {
    const nn::MatD a = RowsOf(gen_out->features, gen_class, id);
    const nn::MatD b = RowsOf(real_out->features, real_class, id);
    // A covariance estimate needs more samples than feature dimensions; fewer give no value.
    const int need = static_cast<int>(gen_out->features.cols()) + 1;
    auto fid =
        a.rows() >= need && b.rows() >= need ? eval::Fid(a, b) : absl::StatusOr<double>(NaN());
    r.fid.push_back(fid.ok() ? *fid : NaN());
    r.count.push_back(static_cast<int>(a.rows()));
  }
  auto all = eval::Fid(gen_out->features, real_out->features);
  r.fid_all = all.ok() ? *all : NaN();
  auto acc = eval::RecognitionAccuracy(recognizer, gen, gen_class);
  if (!acc.ok()) return acc.status();
  r.accuracy = acc->mean;
  r.accuracy_all = acc->mean_all;
  for (size_t i = 0; i < mpjpe.size(); ++i) {
    r.mpjpe_mm += mpjpe[i] / static_cast<double>(mpjpe.size());
    r.afd_m2 += afd_m2[i] / static_cast<double>(afd_m2.size());
  }
  if (skeleton != nullptr) {
    r.physical = eval::SummarizePhysical(gen_m, truth_m, leader_m, *skeleton);
    r.real_physical = eval::SummarizePhysical(truth_m, truth_m, leader_m, *skeleton);
  }
  auto truth_out = recognizer.Run(truth);
  if (!truth_out.ok()) return truth_out.status();
  const std::vector<int>& ids = recognizer.config().class_ids;
  r.diversity = eval::Diversity(gen_out->features);
  r.real_diversity = eval::Diversity(truth_out->features);
  r.multimodality = eval::ComputeMultimodality(gen_out->features, gen_class, ids).mean;
  r.real_multimodality = eval::ComputeMultimodality(truth_out->features, gen_class, ids).mean;
  return r;
}

absl::StatusOr<MixStudy> RunMixStudy(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data, const FoldModels& models,
                                     const std::vector<double>& scales) {
  const std::vector<int>& ids = recognizer.config().class_ids;
  const int n = static_cast<int>(ids.size());
  std::map<int, Generator> gens;
  for (const auto& [fold, path] : models.checkpoint) {
    auto g = Load(path);
    if (!g.ok()) return g.status();
    if (g->config.generator.num_classes != n) {
      return absl::InvalidArgumentError(
          "mix study: the model's classes differ from the "
          "recognizer's");
    }
    gens.emplace(fold, *std::move(g));
  }
  // Generates with `label` for the test sequences of the given classes, over every fold.
  auto generate = [&](const nn::Mat& label, const std::set<int>& classes, std::vector<Frames>* out,
                      std::vector<int>* class_of) -> absl::Status {
    for (const auto& [fold, g] : gens) {
      auto it = data.find(fold);
      if (it == data.end()) return absl::NotFoundError(absl::StrCat("no data for fold ", fold));
      std::vector<int> idx;
      for (int i : it->second.split.test) {
        if (classes.count(it->second.seqs[i].class_id)) idx.push_back(i);
      }
      if (idx.empty()) continue;
      auto f = gan::GenerateFollowers(g.config, g.params, it->second.seqs, idx, &label);
      if (!f.ok()) return f.status();
      for (size_t i = 0; i < f->size(); ++i) {
        out->push_back(std::move((*f)[i]));
        class_of->push_back(it->second.seqs[idx[i]].class_id);
      }
    }
    return absl::OkStatus();
  };
  MixStudy m;
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      for (double sign : {1.0, -1.0}) {
        nn::Mat label = nn::Mat::Zero(1, n);
        label(0, a) = 1;
        label(0, b) = static_cast<float>(sign);
        std::vector<Frames> motions;
        std::vector<int> class_of;
        if (auto s = generate(label, {ids[a], ids[b]}, &motions, &class_of); !s.ok()) return s;
        MixRow row;
        row.a = a;
        row.b = b;
        row.sign = sign;
        row.sequences = static_cast<int>(motions.size());
        row.probs.assign(n, NaN());
        if (!motions.empty()) {
          auto out = recognizer.Run(motions);
          if (!out.ok()) return out.status();
          for (int k = 0; k < n; ++k) row.probs[k] = out->probs.col(k).mean();
        }
        m.mixes.push_back(std::move(row));
      }
    }
  }
  const std::set<int> all_classes(ids.begin(), ids.end());
  for (double scale : scales) {
    std::vector<Frames> motions;
    std::vector<int> class_of;
    for (int k = 0; k < n; ++k) {  // each leader with its own class, scaled
      nn::Mat label = nn::Mat::Zero(1, n);
      label(0, k) = static_cast<float>(scale);
      if (auto s = generate(label, {ids[k]}, &motions, &class_of); !s.ok()) return s;
    }
    if (motions.empty()) return absl::NotFoundError("mix study: no test sequences");
    auto out = recognizer.Run(motions);
    if (!out.ok()) return out.status();
    ScaleRow row;
    row.scale = scale;
    row.diversity = eval::Diversity(out->features);
    int correct = 0;
    for (size_t i = 0; i < class_of.size(); ++i) correct += out->predicted[i] == class_of[i];
    row.accuracy = static_cast<double>(correct) / class_of.size();
    m.scales.push_back(row);
  }
  std::vector<Frames> real;
  std::vector<int> real_class;
  RealFollowers(data, &real, &real_class);
  auto real_out = recognizer.Run(real);
  if (!real_out.ok()) return real_out.status();
  m.real_diversity = eval::Diversity(real_out->features);
  return m;
}

absl::StatusOr<EmbeddingMap> EmbeddingTsne(const EvalData& data, int fold,
                                           const std::string& checkpoint) {
  auto g = Load(checkpoint);
  if (!g.ok()) return g.status();
  const gan::TrainConfig& c = g->config;
  std::vector<int> all;
  for (int i = 0; i < static_cast<int>(data.seqs.size()); ++i) {
    if (c.LabelIndex(data.seqs[i].class_id) >= 0) all.push_back(i);
  }
  EmbeddingMap map;
  map.fold = fold;
  nn::MatD emb(static_cast<int>(all.size()), c.generator.encoder_dim());
  std::vector<int> row_of(data.seqs.size(), -1);
  for (size_t r = 0; r < all.size(); ++r) row_of[all[r]] = static_cast<int>(r);
  map.group.assign(all.size(), 0);
  for (const std::vector<int>& idx : BucketByLength(data.seqs, all, c.batch_size, /*seed=*/0)) {
    const Batch batch = MakeBatch(data.seqs, idx, c.pad_to);
    const int B = batch.batch_size;
    nn::Mat labels = nn::Mat::Zero(B, c.generator.num_classes);
    for (int b = 0; b < B; ++b) labels(b, c.LabelIndex(batch.class_ids[b])) = 1;
    nn::Mat y;
    gan::GeneratorCache<float> cache;
    if (auto s = gan::GeneratorForward(c.generator, g->params, batch.leader, labels, batch.lengths,
                                       &y, &cache);
        !s.ok()) {
      return s;
    }
    for (int b = 0; b < B; ++b) {
      const int row = row_of[idx[b]];
      Eigen::RowVectorXd mean = Eigen::RowVectorXd::Zero(cache.enc.cols());
      for (int t = 0; t < batch.lengths[b]; ++t) mean += cache.enc.row(t * B + b).cast<double>();
      emb.row(row) = mean / std::max(1, batch.lengths[b]);
      map.group[row] = c.LabelIndex(batch.class_ids[b]);
    }
  }
  map.purity_embedding = eval::KnnClassPurity(emb, map.group, 5);
  auto y = eval::Tsne(emb);
  if (!y.ok()) return y.status();
  map.purity_map = eval::KnnClassPurity(*y, map.group, 5);
  for (int r = 0; r < y->rows(); ++r) {
    map.x.push_back((*y)(r, 0));
    map.y.push_back((*y)(r, 1));
  }
  return map;
}

namespace {

// Per-class and overall accuracy of predictions against classes (label indices).
void Accuracy(const std::vector<int>& predicted, const std::vector<int>& truth, int n,
              std::vector<double>* per_class, double* all) {
  std::vector<int> right(n, 0), count(n, 0);
  int total = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    ++count[truth[i]];
    if (predicted[i] == truth[i]) ++right[truth[i]], ++total;
  }
  per_class->clear();
  for (int k = 0; k < n; ++k) per_class->push_back(count[k] ? double(right[k]) / count[k] : NaN());
  *all = truth.empty() ? NaN() : double(total) / truth.size();
}

// The discriminator's structure as an N-way classifier. Returns the predicted label index of
// each sequence of every test set.
absl::StatusOr<std::vector<std::vector<int>>> TrainClassifier(
    const gan::TrainConfig& gan_config, const std::vector<MotionSequence>& train,
    const std::vector<std::vector<MotionSequence>>& tests, const ClassifierOptions& o) {
  gan::DiscriminatorConfig c = gan_config.discriminator;
  c.hidden = o.hidden;
  c.layers = o.layers;
  c.binary_head = false;
  for (const auto* set : {&train}) {
    for (const MotionSequence& s : *set) c.max_frames = std::max(c.max_frames, s.num_frames());
  }
  for (const auto& set : tests) {
    for (const MotionSequence& s : set) c.max_frames = std::max(c.max_frames, s.num_frames());
  }
  nn::Rng rng(o.seed);
  auto p = gan::DiscriminatorParams<float>::Init(c, &rng);
  auto grads = gan::DiscriminatorParams<float>::Zeros(c);
  nn::ParamRegistry reg;
  auto values = p.Tensors();
  auto gs = grads.Tensors();
  for (size_t i = 0; i < values.size(); ++i) {
    if (auto s = reg.Add(values[i].name, values[i].tensor, gs[i].tensor); !s.ok()) return s;
  }
  nn::RmsProp opt;
  std::vector<int> all(train.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  for (int epoch = 0; epoch < o.epochs; ++epoch) {
    for (const std::vector<int>& idx : BucketByLength(train, all, 16, o.seed + epoch)) {
      const Batch b = MakeBatch(train, idx);
      std::vector<int> classes;
      for (int id : b.class_ids) classes.push_back(gan_config.LabelIndex(id));
      nn::Mat logits, d_logits;
      gan::DiscriminatorCache<float> cache;
      if (auto s = gan::DiscriminatorForward(c, p, b.follower, b.lengths, &logits, &cache);
          !s.ok()) {
        return s;
      }
      const nn::Mat targets = gan::RealTargets<float>(c, classes);
      nn::SoftmaxCrossEntropy<float>(logits, targets, {}, &d_logits);
      for (const auto& e : reg.entries()) e.grad->setZero();
      gan::DiscriminatorBackward(c, p, cache, d_logits, &grads, nullptr);
      if (auto s = opt.Step(reg); !s.ok()) return s;
    }
  }
  std::vector<std::vector<int>> out;
  for (const auto& set : tests) {
    std::vector<int> pred(set.size(), -1);
    std::vector<int> idx(set.size());
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
    for (const std::vector<int>& batch_idx : BucketByLength(set, idx, 16, 0)) {
      const Batch b = MakeBatch(set, batch_idx);
      nn::Mat logits;
      gan::DiscriminatorCache<float> cache;
      if (auto s = gan::DiscriminatorForward(c, p, b.follower, b.lengths, &logits, &cache);
          !s.ok()) {
        return s;
      }
      for (int r = 0; r < b.batch_size; ++r) {  // argmax over the N class logits
        int best = 0;
        for (int k = 1; k < c.num_classes; ++k) {
          if (logits(r, k) > logits(r, best)) best = k;
        }
        pred[batch_idx[r]] = best;
      }
    }
    out.push_back(std::move(pred));
  }
  return out;
}

}  // namespace

absl::StatusOr<AugmentationStudy> RunAugmentationStudy(const EvalData& data, int fold,
                                                       const std::string& checkpoint,
                                                       const ClassifierOptions& options) {
  auto g = Load(checkpoint);
  if (!g.ok()) return g.status();
  const gan::TrainConfig& c = g->config;
  const int n = c.generator.num_classes;
  // Half-half: per class, sequences sorted by id, alternating.
  std::vector<std::vector<int>> by_class(n);
  for (int i = 0; i < static_cast<int>(data.seqs.size()); ++i) {
    const int k = c.LabelIndex(data.seqs[i].class_id);
    if (k >= 0) by_class[k].push_back(i);
  }
  std::vector<MotionSequence> train, test, train_aug, test_aug;
  nn::Rng rng(options.seed);
  for (int k = 0; k < n; ++k) {
    std::vector<int>& v = by_class[k];
    if (v.empty())
      return absl::NotFoundError(absl::StrCat("augmentation: no sequences of class ", k));
    std::sort(v.begin(), v.end(), [&](int a, int b) { return data.seqs[a].id < data.seqs[b].id; });
    for (size_t i = 0; i < v.size(); ++i) (i % 2 == 0 ? train : test).push_back(data.seqs[v[i]]);
    // 50 generated: leader v[j % size], label scale in [0.8, 1.2].
    for (int j = 0; j < 50; ++j) {
      const int src = v[j % v.size()];
      nn::Mat label = nn::Mat::Zero(1, n);
      label(0, k) = static_cast<float>(rng.Uniform(0.8, 1.2));
      auto f = gan::GenerateFollowers(c, g->params, data.seqs, {src}, &label);
      if (!f.ok()) return f.status();
      MotionSequence s = data.seqs[src];
      s.id += absl::StrCat("/generated-", j);
      s.persons[1 - s.leader] = std::move((*f)[0]);
      (j % 2 == 0 ? train_aug : test_aug).push_back(std::move(s));
    }
  }
  AugmentationStudy a;
  a.fold = fold;
  a.train_original = static_cast<int>(train.size());
  a.test_original = static_cast<int>(test.size());
  std::vector<MotionSequence> train_all = train, test_all = test;
  train_all.insert(train_all.end(), train_aug.begin(), train_aug.end());
  test_all.insert(test_all.end(), test_aug.begin(), test_aug.end());
  a.train_augmented = static_cast<int>(train_all.size());
  a.test_augmented = static_cast<int>(test_all.size());
  auto truth = [&](const std::vector<MotionSequence>& set) {
    std::vector<int> t;
    for (const MotionSequence& s : set) t.push_back(c.LabelIndex(s.class_id));
    return t;
  };
  auto orig = TrainClassifier(c, train, {test}, options);
  if (!orig.ok()) return orig.status();
  Accuracy((*orig)[0], truth(test), n, &a.original, &a.original_all);
  auto aug = TrainClassifier(c, train_all, {test_all, test}, options);
  if (!aug.ok()) return aug.status();
  Accuracy((*aug)[0], truth(test_all), n, &a.augmented, &a.augmented_all);
  Accuracy((*aug)[1], truth(test), n, &a.augmented_on_real, &a.augmented_on_real_all);
  return a;
}

Json AugmentationJson(const AugmentationStudy& a) {
  Json j = Json::Object();
  j.set("generator_fold", a.fold);
  j.set("train_original", a.train_original);
  j.set("test_original", a.test_original);
  j.set("train_augmented", a.train_augmented);
  j.set("test_augmented", a.test_augmented);
  j.set("original", NumberArray(a.original));
  j.set("original_all", a.original_all);
  j.set("augmented", NumberArray(a.augmented));
  j.set("augmented_all", a.augmented_all);
  j.set("augmented_train_real_test", NumberArray(a.augmented_on_real));
  j.set("augmented_train_real_test_all", a.augmented_on_real_all);
  return j;
}

Json FidJson(const FidResult& f) {
  Json j = Json::Object();
  j.set("fid", NumberArray(f.fid));
  j.set("fid_all", std::isfinite(f.fid_all) ? Json(f.fid_all) : Json());
  j.set("accuracy", NumberArray(f.accuracy));
  j.set("accuracy_all", f.accuracy_all);
  j.set("generated_sequences", f.generated);
  j.set("generated_per_class", NumberArray(std::vector<double>(f.count.begin(), f.count.end())));
  j.set("mpjpe_mm", f.mpjpe_mm);
  j.set("afd_m2", f.afd_m2);
  j.set("physical", PhysicalJson(f.physical));
  j.set("real_physical", PhysicalJson(f.real_physical));
  j.set("diversity", f.diversity);
  j.set("multimodality", f.multimodality);
  j.set("real_diversity", f.real_diversity);
  j.set("real_multimodality", f.real_multimodality);
  return j;
}

Json MixJson(const MixStudy& m, const std::vector<std::string>& class_names) {
  Json j = Json::Object();
  Json mixes = Json::Array();
  for (const MixRow& r : m.mixes) {
    Json row = Json::Object();
    row.set("label", absl::StrCat(class_names[r.a], r.sign > 0 ? "+" : "-", class_names[r.b]));
    row.set("probabilities", NumberArray(r.probs));
    row.set("sequences", r.sequences);
    mixes.push_back(std::move(row));
  }
  j.set("mixes", std::move(mixes));
  Json scales = Json::Array();
  for (const ScaleRow& r : m.scales) {
    Json row = Json::Object();
    row.set("scale", r.scale);
    row.set("diversity", r.diversity);
    row.set("accuracy", r.accuracy);
    scales.push_back(std::move(row));
  }
  j.set("scales", std::move(scales));
  j.set("real_diversity", m.real_diversity);
  return j;
}

}  // namespace mixmatch::tools
