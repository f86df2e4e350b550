#include "tools/train/protocol_studies.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/eval/diversity.h"
#include "model/eval/fid.h"
#include "model/eval/recognizer.h"
#include "model/gan/trainer.h"
#include "model/serving/generator_file.h"

namespace mixmatch::tools {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

nn::MatD Rows(const nn::MatD& m, const std::vector<int>& rows) {
  nn::MatD out(static_cast<int>(rows.size()), m.cols());
  for (size_t i = 0; i < rows.size(); ++i) out.row(static_cast<int>(i)) = m.row(rows[i]);
  return out;
}

// Generates the followers of seqs[indices] with `label` (nullptr: each one-hot), each through
// the model of the fold that holds it (model_of[i]).
absl::StatusOr<std::vector<Frames>> Generate(const ModelData& geo, const std::vector<int>& indices,
                                             const std::vector<int>& model_of,
                                             const std::map<int, serving::LoadedGenerator>& models,
                                             const nn::Mat* label) {
  std::vector<Frames> out(indices.size());
  for (const auto& [fold, g] : models) {
    std::vector<int> idx, at;
    for (size_t i = 0; i < indices.size(); ++i) {
      if (model_of[i] == fold) idx.push_back(indices[i]), at.push_back(static_cast<int>(i));
    }
    if (idx.empty()) continue;
    auto f = gan::GenerateFollowers(g.config, g.params, geo.seqs, idx, label);
    if (!f.ok()) return f.status();
    for (size_t k = 0; k < idx.size(); ++k) out[at[k]] = std::move((*f)[k]);
  }
  return out;
}

// seqs[indices] of the config's classes split in two: per class, sorted by id, alternating.
std::pair<std::vector<int>, std::vector<int>> AlternateByClass(const ModelData& geo,
                                                               const gan::TrainConfig& config,
                                                               std::vector<int> indices) {
  std::sort(indices.begin(), indices.end(),
            [&](int x, int y) { return geo.seqs[x].id < geo.seqs[y].id; });
  std::vector<int> first, second, seen(config.class_ids.size(), 0);
  for (int i : indices) {
    const int k = config.LabelIndex(geo.seqs[i].class_id);
    if (k >= 0) (seen[k]++ % 2 == 0 ? first : second).push_back(i);
  }
  return {first, second};
}

// Both people of a frame as one body of 2J joints, the leader's first.
Frames PairBody(const Frames& leader, const Frames& follower) {
  Frames out(leader.rows(), leader.cols() + follower.cols());
  out << leader, follower;
  return out;
}

// The sequences with their pair body in both person slots (what a recognizer trained on them
// reads as the follower).
std::vector<MotionSequence> PairBodies(const std::vector<MotionSequence>& seqs) {
  std::vector<MotionSequence> out;
  out.reserve(seqs.size());
  for (const MotionSequence& s : seqs) {
    MotionSequence p = s;
    p.persons[0] = PairBody(s.leader_frames(), s.follower_frames());
    p.persons[1] = p.persons[0];
    p.skeleton = nullptr;  // 2J joints: no skeleton of the data set's
    out.push_back(std::move(p));
  }
  return out;
}

// One fit of a feature network on the followers of seqs: its width, epochs, augmentation and
// input chosen inside the training half (trained on t1, scored on t2), then trained on all of
// it. The held-out half is not looked at.
absl::StatusOr<eval::Recognizer> TrainFit(const std::vector<MotionSequence>& seqs,
                                          eval::RecognizerConfig rc, const std::vector<int>& half,
                                          const std::vector<int>& t1, const std::vector<int>& t2,
                                          const StudyOptions& options, bool metres,
                                          FeatureFit* fit) {
  rc.num_joints = seqs[0].num_joints();
  std::vector<Frames> t2_motion;
  std::vector<int> t2_class;
  for (int i : t2) {
    t2_motion.push_back(seqs[i].follower_frames());
    t2_class.push_back(seqs[i].class_id);
  }
  auto config_of = [&](const FeatureFit::GridPoint& p) {
    eval::RecognizerConfig c = rc;
    c.hidden = p.hidden;
    c.epochs = p.epochs;
    c.velocity = p.velocity;
    c.augment_yaw_degrees = p.augmented ? options.augment_yaw_degrees : 0;
    c.augment_scale = p.augmented ? options.augment_scale : 0;
    return c;
  };
  std::vector<bool> augment = {false}, velocity = {false};
  if (metres && (options.augment_yaw_degrees > 0 || options.augment_scale > 0)) {
    augment.push_back(true);
  }
  if (options.try_velocity) velocity.push_back(true);
  // The grid, simplest settings first: a tie keeps the earlier one.
  for (bool vel : velocity) {
    for (bool aug : augment) {
      for (int hidden : options.recognizer_hidden) {
        for (int epochs : options.recognizer_epochs) {
          fit->grid.push_back({hidden, epochs, aug, vel, 0.0});
        }
      }
    }
  }
  const FeatureFit::GridPoint* best = nullptr;
  for (FeatureFit::GridPoint& p : fit->grid) {
    auto r = eval::Recognizer::Train(config_of(p), seqs, t1);
    if (!r.ok()) return r.status();
    auto acc = eval::RecognitionAccuracy(*r, t2_motion, t2_class);
    if (!acc.ok()) return acc.status();
    p.accuracy = acc->mean_all;
    if (best == nullptr || p.accuracy > best->accuracy) best = &p;
  }
  fit->hidden = best->hidden;
  fit->epochs = best->epochs;
  fit->augmented = best->augmented;
  fit->velocity = best->velocity;
  fit->train_size = static_cast<int>(half.size());
  eval::RecognizerTrainStats ts;
  auto rec = eval::Recognizer::Train(config_of(*best), seqs, half, &ts);
  if (!rec.ok()) return rec.status();
  fit->train_accuracy = ts.train_accuracy;
  return rec;
}

// The halves: fit d trains on half d (A, B) and reads the tested sequences of the other half.
struct Halves {
  std::vector<int> seqs[2];       // all real sequences of A and of B (indices into geo.seqs)
  std::vector<int> t1[2], t2[2];  // each half split again, for the fits' own choices
  std::vector<int> fit_of;        // per tested position, the fit that did not train on it
};

// The positions that fit d reads.
std::vector<int> PositionsOf(const std::vector<int>& fit_of, int d) {
  std::vector<int> at;
  for (size_t i = 0; i < fit_of.size(); ++i) {
    if (fit_of[i] == d) at.push_back(static_cast<int>(i));
  }
  return at;
}

// Writes a fit's rows (probabilities and predictions) into a merged output at `at`; the fits'
// features are in different spaces and are not merged.
void Place(const eval::RecognizerOutput& from, const std::vector<int>& at,
           eval::RecognizerOutput* to) {
  for (size_t k = 0; k < at.size(); ++k) {
    to->probs.row(at[k]) = from.probs.row(static_cast<int>(k));
    to->predicted[at[k]] = from.predicted[k];
  }
}

eval::RecognizerOutput Merged(int rows, int classes) {
  eval::RecognizerOutput out;
  out.probs = nn::MatD::Zero(rows, classes);
  out.predicted.assign(rows, 0);
  return out;
}

template <typename T>
std::vector<T> Pick(const std::vector<T>& v, const std::vector<int>& at) {
  std::vector<T> out;
  out.reserve(at.size());
  for (int i : at) out.push_back(v[i]);
  return out;
}

// motions[i] read by nets[fit_of[i]]: probabilities and predictions in motions' order.
absl::StatusOr<eval::RecognizerOutput> RunByFit(const std::vector<eval::Recognizer>& nets,
                                                const std::vector<Frames>& motions,
                                                const std::vector<int>& fit_of, int classes) {
  eval::RecognizerOutput out = Merged(static_cast<int>(motions.size()), classes);
  for (int d = 0; d < 2; ++d) {
    const std::vector<int> at = PositionsOf(fit_of, d);
    if (at.empty()) continue;
    auto o = nets[d].Run(Pick(motions, at));
    if (!o.ok()) return o.status();
    Place(*o, at, &out);
  }
  return out;
}

// A cross-fitted network's figures: test accuracy on the real motions and recognition accuracy
// of the generated ones (each read by the fit that did not train on it, per fit and over all),
// and FID and diversity over options.repetitions random splits of each fit's held-out half
// (seeded by options.seed: every network sees the same splits). Returns the generated motions'
// merged outputs (probabilities and predictions).
absl::StatusOr<eval::RecognizerOutput> Score(const std::vector<eval::Recognizer>& nets,
                                             const std::vector<Frames>& real,
                                             const std::vector<Frames>& gen,
                                             const std::vector<int>& class_of, const Halves& h,
                                             const std::vector<int>& class_ids,
                                             const StudyOptions& options, FeatureNetwork* net) {
  const int classes = static_cast<int>(class_ids.size());
  const int m = static_cast<int>(real.size());
  eval::RecognizerOutput real_all = Merged(m, classes), gen_all = Merged(m, classes);
  eval::RecognizerOutput real_out[2], gen_out[2];
  const std::vector<int> held[2] = {PositionsOf(h.fit_of, 0), PositionsOf(h.fit_of, 1)};
  for (int d = 0; d < 2; ++d) {
    auto r = nets[d].Run(Pick(real, held[d]));
    if (!r.ok()) return r.status();
    auto g = nets[d].Run(Pick(gen, held[d]));
    if (!g.ok()) return g.status();
    real_out[d] = *std::move(r);
    gen_out[d] = *std::move(g);
    Place(real_out[d], held[d], &real_all);
    Place(gen_out[d], held[d], &gen_all);
    FeatureFit& fit = net->fits[d];
    fit.test_size = static_cast<int>(held[d].size());
    fit.test_accuracy =
        eval::RecognitionAccuracy(real_out[d], Pick(class_of, held[d]), class_ids).mean_all;
    fit.fid_set = fit.test_size / 2;
  }
  const eval::ClassMeans real_acc = eval::RecognitionAccuracy(real_all, class_of, class_ids);
  net->test_accuracy = real_acc.mean_all;
  net->test_accuracy_class = real_acc.mean;
  const eval::ClassMeans gen_acc = eval::RecognitionAccuracy(gen_all, class_of, class_ids);
  net->generated_accuracy = gen_acc.mean_all;
  net->generated_accuracy_class = gen_acc.mean;
  std::mt19937_64 rng(options.seed);
  std::vector<double> fid, real_fid, div, real_div;
  for (int r = 0; r < options.repetitions; ++r) {
    double f_sum = 0, fr_sum = 0, d_sum = 0, dr_sum = 0;
    for (int d = 0; d < 2; ++d) {
      std::vector<int> perm(held[d].size());
      std::iota(perm.begin(), perm.end(), 0);
      std::shuffle(perm.begin(), perm.end(), rng);
      const int half = static_cast<int>(perm.size() / 2);
      const std::vector<int> h1(perm.begin(), perm.begin() + half),
          h2(perm.begin() + half, perm.end());
      const nn::MatD ref = Rows(real_out[d].features, h2);
      auto f = eval::Fid(Rows(gen_out[d].features, h1), ref);
      auto fr = eval::Fid(Rows(real_out[d].features, h1), ref);
      if (!f.ok()) return f.status();
      if (!fr.ok()) return fr.status();
      f_sum += *f;
      fr_sum += *fr;
      eval::DiversityOptions dopt;
      dopt.seed = options.seed + static_cast<uint64_t>(r);
      d_sum += eval::Diversity(Rows(gen_out[d].features, h1), dopt);
      dr_sum += eval::Diversity(Rows(real_out[d].features, h1), dopt);
    }
    fid.push_back(f_sum / 2);
    real_fid.push_back(fr_sum / 2);
    div.push_back(d_sum / 2);
    real_div.push_back(dr_sum / 2);
  }
  net->fid = MeanWithCi(fid);
  net->real_fid = MeanWithCi(real_fid);
  net->diversity = MeanWithCi(div);
  net->real_diversity = MeanWithCi(real_div);
  return gen_all;
}

// The sequences with their follower in the leader's root frame (FollowerFromLeaderRoot).
std::vector<MotionSequence> FollowersFromLeaderRoot(const std::vector<MotionSequence>& seqs,
                                                    int root_joint) {
  std::vector<MotionSequence> out = seqs;
  for (MotionSequence& s : out) {
    s.persons[1 - s.leader] =
        FollowerFromLeaderRoot(s.leader_frames(), s.follower_frames(), root_joint);
  }
  return out;
}

// Generated followers (of geo.seqs[indices]) in their leaders' root frame.
std::vector<Frames> FromLeaderRoot(const ModelData& geo, const std::vector<int>& indices,
                                   std::vector<Frames> followers, int root_joint) {
  for (size_t i = 0; i < indices.size(); ++i) {
    followers[i] =
        FollowerFromLeaderRoot(geo.seqs[indices[i]].leader_frames(), followers[i], root_joint);
  }
  return followers;
}

// Trains both fits of a network on seqs (the followers, or the pair bodies).
absl::StatusOr<std::vector<eval::Recognizer>> TrainCrossFitted(
    const std::vector<MotionSequence>& seqs, const eval::RecognizerConfig& rc, const Halves& h,
    const StudyOptions& options, bool metres, FeatureNetwork* net) {
  std::vector<eval::Recognizer> nets;
  for (int d = 0; d < 2; ++d) {
    net->fits[d].trained_on = d == 0 ? 'A' : 'B';
    net->fits[d].scored_on = d == 0 ? 'B' : 'A';
    auto r = TrainFit(seqs, rc, h.seqs[d], h.t1[d], h.t2[d], options, metres, &net->fits[d]);
    if (!r.ok()) return r.status();
    nets.push_back(*std::move(r));
  }
  return nets;
}

}  // namespace

Frames FollowerFromLeaderRoot(const Frames& leader, const Frames& follower, int root_joint) {
  Frames out = follower;
  const int joints = static_cast<int>(follower.cols() / 3);
  for (int t = 0; t < out.rows(); ++t) {
    for (int j = 0; j < joints; ++j) {
      for (int c = 0; c < 3; ++c) out(t, 3 * j + c) -= leader(t, 3 * root_joint + c);
    }
  }
  return out;
}

absl::StatusOr<ProtocolStudy> RunProtocolStudy(const std::string& variant,
                                               const gan::TrainConfig& config, const ModelData& geo,
                                               const std::map<int, std::string>& checkpoints,
                                               const StudyOptions& options) {
  const int n = static_cast<int>(config.class_ids.size());
  ProtocolStudy st;
  st.variant = variant;
  st.feature_dim = options.feature_dim;
  st.augment_yaw_degrees = options.augment_yaw_degrees;
  st.augment_scale = options.augment_scale;
  // Halves A and B: per class, alternating over the sequences sorted by id.
  std::vector<int> all(geo.seqs.size());
  std::iota(all.begin(), all.end(), 0);
  Halves h;
  std::tie(h.seqs[0], h.seqs[1]) = AlternateByClass(geo, config, all);
  for (int d = 0; d < 2; ++d) std::tie(h.t1[d], h.t2[d]) = AlternateByClass(geo, config, h.seqs[d]);
  // The models, and for each sequence the fold that tests it (its first subject's, else its
  // second's); sequences no given fold tests are left out.
  std::map<int, serving::LoadedGenerator> models;
  for (const auto& [fold, path] : checkpoints) {
    auto g = serving::ReadGenerator(path);
    if (!g.ok()) return g.status();
    models.emplace(fold, *std::move(g));
  }
  std::vector<int> tested, model_of, class_of, label_of;
  for (int d = 0; d < 2; ++d) {
    for (int i : h.seqs[d]) {
      const MotionSequence& s = geo.seqs[i];
      const int fold = models.count(s.subject_a)   ? s.subject_a
                       : models.count(s.subject_b) ? s.subject_b
                                                   : 0;
      if (fold == 0) continue;
      h.fit_of.push_back(1 - d);
      tested.push_back(i);
      model_of.push_back(fold);
      class_of.push_back(s.class_id);
      label_of.push_back(config.LabelIndex(s.class_id));
    }
  }
  if (PositionsOf(h.fit_of, 0).size() < 4 || PositionsOf(h.fit_of, 1).size() < 4) {
    return absl::FailedPreconditionError("studies: too few test sequences in a half");
  }
  st.half_a = static_cast<int>(h.seqs[0].size());
  st.half_b = static_cast<int>(h.seqs[1].size());
  st.tested = static_cast<int>(tested.size());
  st.repetitions = options.repetitions;
  eval::RecognizerConfig rc;
  rc.class_ids = config.class_ids;
  rc.feature_dim = options.feature_dim;
  rc.seed = options.seed;
  // The generated followers with their own labels.
  auto gen = Generate(geo, tested, model_of, models, nullptr);
  if (!gen.ok()) return gen.status();
  // The follower network, in the leader's root frame.
  if (geo.seqs[0].skeleton == nullptr) {
    return absl::FailedPreconditionError("studies: the sequences have no skeleton");
  }
  auto spec = gan::NormalizationFor(config, *geo.seqs[0].skeleton);
  if (!spec.ok()) return spec.status();
  const int root = spec->root_joint;
  const std::vector<MotionSequence> followers = FollowersFromLeaderRoot(geo.seqs, root);
  std::vector<Frames> real;
  for (int i : tested) real.push_back(followers[i].follower_frames());
  const std::vector<Frames> gen_followers = FromLeaderRoot(geo, tested, *gen, root);
  const bool metres = config.units == "metres";
  auto rec = TrainCrossFitted(followers, rc, h, options, metres, &st.follower);
  if (!rec.ok()) return rec.status();
  auto gen_out =
      Score(*rec, real, gen_followers, class_of, h, config.class_ids, options, &st.follower);
  if (!gen_out.ok()) return gen_out.status();
  // The interaction network: the same, both people as one body.
  const std::vector<MotionSequence> pairs = PairBodies(geo.seqs);
  std::vector<Frames> real_pairs, gen_pairs;
  for (size_t i = 0; i < tested.size(); ++i) {
    real_pairs.push_back(pairs[tested[i]].follower_frames());
    gen_pairs.push_back(PairBody(geo.seqs[tested[i]].leader_frames(), (*gen)[i]));
  }
  auto irec = TrainCrossFitted(pairs, rc, h, options, metres, &st.interaction);
  if (!irec.ok()) return irec.status();
  if (auto s = Score(*irec, real_pairs, gen_pairs, class_of, h, config.class_ids, options,
                     &st.interaction);
      !s.ok()) {
    return s.status();
  }
  // Interaction Mix, per sample, each read by the follower network's fit that did not train on
  // it.
  std::vector<double> shares, drops;
  for (int a = 0; a < n; ++a) {
    for (int c = a + 1; c < n; ++c) {
      MixPair p;
      p.a = a;
      p.b = c;
      std::vector<int> own;  // tested positions of the pair's classes
      for (size_t i = 0; i < tested.size(); ++i) {
        if (label_of[i] == a || label_of[i] == c) own.push_back(static_cast<int>(i));
      }
      if (own.empty()) continue;
      nn::Mat mix = nn::Mat::Zero(1, n);
      mix(0, a) = 1;
      mix(0, c) = 1;
      auto m = Generate(geo, Pick(tested, own), Pick(model_of, own), models, &mix);
      if (!m.ok()) return m.status();
      auto mo = RunByFit(*rec, FromLeaderRoot(geo, Pick(tested, own), *std::move(m), root),
                         Pick(h.fit_of, own), n);
      if (!mo.ok()) return mo.status();
      int hits = 0;
      for (int i = 0; i < mo->probs.rows(); ++i) {
        std::vector<int> k(n);
        std::iota(k.begin(), k.end(), 0);
        std::partial_sort(k.begin(), k.begin() + 2, k.end(),
                          [&](int x, int y) { return mo->probs(i, x) > mo->probs(i, y); });
        hits += (k[0] == a && k[1] == c) || (k[0] == c && k[1] == a);
      }
      p.mix_samples = static_cast<int>(own.size());
      p.top_two_share = static_cast<double>(hits) / own.size();
      // Negatives: the leaders of a with e_a - e_b (avoid b), and of b with e_b - e_a.
      double drop = 0;
      int dropped = 0, count = 0;
      for (const auto& [own_k, avoid] : {std::pair{a, c}, std::pair{c, a}}) {
        std::vector<int> lo;
        for (int j : own) {
          if (label_of[j] == own_k) lo.push_back(j);
        }
        if (lo.empty()) continue;
        nn::Mat neg = nn::Mat::Zero(1, n);
        neg(0, own_k) = 1;
        neg(0, avoid) = -1;
        auto g = Generate(geo, Pick(tested, lo), Pick(model_of, lo), models, &neg);
        if (!g.ok()) return g.status();
        auto go = RunByFit(*rec, FromLeaderRoot(geo, Pick(tested, lo), *std::move(g), root),
                           Pick(h.fit_of, lo), n);
        if (!go.ok()) return go.status();
        for (size_t j = 0; j < lo.size(); ++j) {
          const double d = gen_out->probs(lo[j], avoid) - go->probs(static_cast<int>(j), avoid);
          drop += d;
          dropped += d > 0;
          ++count;
        }
      }
      p.negative_samples = count;
      p.avoided_drop = count > 0 ? drop / count : kNaN;
      p.avoided_drop_share = count > 0 ? static_cast<double>(dropped) / count : kNaN;
      shares.push_back(p.top_two_share);
      if (count > 0) drops.push_back(p.avoided_drop);
      st.pairs.push_back(p);
    }
  }
  st.mean_top_two_share = MeanWithCi(shares).mean;
  st.mean_avoided_drop = MeanWithCi(drops).mean;
  return st;
}

Json ProtocolStudyJson(const ProtocolStudy& s, const std::vector<std::string>& class_names) {
  Json j = Json::Object();
  j.set("variant", s.variant);
  j.set("real_half_a", s.half_a);
  j.set("real_half_b", s.half_b);
  j.set("tested", s.tested);
  j.set("cross_fitted", true);
  j.set("follower_network_frame", "leader_root");
  // The follower network's figures at the top level (the recognizer the mix labels use), the
  // interaction network's in "interaction_network"; each with its two fits in "fits".
  auto network = [](const FeatureNetwork& f, Json* j) {
    Json fits = Json::Array();
    for (const FeatureFit& fit : f.fits) {
      Json e = Json::Object();
      e.set("trained_on", std::string(1, fit.trained_on));
      e.set("scored_on", std::string(1, fit.scored_on));
      e.set("train_size", fit.train_size);
      e.set("test_size", fit.test_size);
      e.set("recognizer_hidden", fit.hidden);
      e.set("recognizer_epochs", fit.epochs);
      e.set("recognizer_augmented", fit.augmented);
      e.set("recognizer_velocity", fit.velocity);
      Json grid = Json::Array();
      for (const auto& g : fit.grid) {
        Json p = Json::Object();
        p.set("hidden", g.hidden);
        p.set("epochs", g.epochs);
        p.set("augmented", g.augmented);
        p.set("velocity", g.velocity);
        p.set("inner_accuracy", g.accuracy);
        grid.push_back(std::move(p));
      }
      e.set("recognizer_selection", std::move(grid));
      e.set("train_accuracy", fit.train_accuracy);
      e.set("test_accuracy", fit.test_accuracy);
      e.set("fid_set", fit.fid_set);
      fits.push_back(std::move(e));
    }
    j->set("fits", std::move(fits));
    j->set("recognizer_test_accuracy", f.test_accuracy);
    j->set("recognizer_test_accuracy_per_class", NumberArray(f.test_accuracy_class));
    j->set("generated_accuracy", f.generated_accuracy);
    j->set("generated_accuracy_per_class", NumberArray(f.generated_accuracy_class));
    j->set("fid", MeanCiJson(f.fid));
    j->set("real_fid", MeanCiJson(f.real_fid));
    j->set("diversity", MeanCiJson(f.diversity));
    j->set("real_diversity", MeanCiJson(f.real_diversity));
  };
  network(s.follower, &j);
  Json inter = Json::Object();
  inter.set("input", "leader and follower, one body of 2J joints");
  network(s.interaction, &inter);
  j.set("interaction_network", std::move(inter));
  j.set("repetitions", s.repetitions);
  Json pairs = Json::Array();
  for (const MixPair& p : s.pairs) {
    Json q = Json::Object();
    q.set("a", class_names[p.a]);
    q.set("b", class_names[p.b]);
    q.set("mix_samples", p.mix_samples);
    q.set("top_two_share", p.top_two_share);
    q.set("negative_samples", p.negative_samples);
    q.set("avoided_drop", NumberOrNull(p.avoided_drop));
    q.set("avoided_drop_share", NumberOrNull(p.avoided_drop_share));
    pairs.push_back(std::move(q));
  }
  j.set("mix_pairs", std::move(pairs));
  j.set("mean_top_two_share", s.mean_top_two_share);
  j.set("mean_avoided_drop", s.mean_avoided_drop);
  return j;
}

std::string ProtocolStudyMarkdown(const std::vector<ProtocolStudy>& studies,
                                  const std::vector<std::string>& class_names) {
  if (studies.empty()) return "";
  auto cell = [](const MeanCi& m) {
    if (!std::isfinite(m.mean)) return std::string("-");
    if (!std::isfinite(m.half_width)) return absl::StrFormat("%.3f", m.mean);
    return absl::StrFormat("%.3f ± %.3f", m.mean, m.half_width);
  };
  const ProtocolStudy& f = studies.front();
  std::string s = "## FID, diversity and recognition (the honest models of the first seed)\n\n";
  auto setting = [](const FeatureFit& n) {
    return absl::StrCat("BiLSTM(", n.hidden, "), ", n.epochs, " epochs, ",
                        n.augmented ? "augmented" : "not augmented",
                        n.velocity ? ", with velocity" : "");
  };
  bool any_augmented = false, any_velocity = false;
  for (const auto& g : f.interaction.fits[0].grid) {
    any_augmented |= g.augmented;
    any_velocity |= g.velocity;
  }
  const std::string augment_text =
      any_augmented ? absl::StrFormat(
                          "off, or a random yaw of up to %.0f degrees and a scale of "
                          "1 +- %.2f per sequence and batch",
                          f.augment_yaw_degrees, f.augment_scale)
                    : "off: the yaw needs metres";
  auto describe = [&](const FeatureNetwork& n) {
    return absl::StrFormat(
        "trained on A: %s, test accuracy on B %.3f (train %.3f); trained on B: %s, test "
        "accuracy on A %.3f (train %.3f); **%.3f** over all %d real sequences",
        setting(n.fits[0]), n.fits[0].test_accuracy, n.fits[0].train_accuracy, setting(n.fits[1]),
        n.fits[1].test_accuracy, n.fits[1].train_accuracy, n.test_accuracy, f.tested);
  };
  absl::StrAppendFormat(
      &s,
      "Two feature networks (BiLSTM recognizers; the tanh feature layer of %d dimensions), each "
      "**cross-fitted**: trained once on the real sequences of half A (%d sequences: per class, "
      "alternate sequences by id) and once on those of half B (%d), so that every real and "
      "generated sequence is read by the fit that never saw its real follower. Each fit chooses "
      "its width, epochs, training augmentation (%s)%s among %d settings by training on "
      "alternate sequences of its own half and scoring the others. The **interaction network** "
      "reads both people as one body (leader and follower), as interaction-generation papers' "
      "feature extractors do: %s; its features give the FID and diversity below. The **follower "
      "network** reads the follower alone (what the label controls), each frame relative to the "
      "leader's root, so it sees where the follower stands whatever the model's origin: %s; it "
      "gives the "
      "recognition accuracy and the mix labels. Each follower is generated once, by the honest "
      "model of the fold that tests it (%d sequences), and a generated pair keeps its real "
      "leader. FID: %d repetitions; in each, each fit's held-out half is split at random into "
      "two sets (%d and %d sequences), FID(generated) compares the generated sequences of one "
      "set with the real ones of the other in that fit's features, FID(real) the real sequences "
      "of the two sets (the floor of this sample size), and the repetition's figure is the mean "
      "of the two fits'. Pooled over the classes (a class's set holds about %d sequences, fewer "
      "than the %d feature dimensions). Mean ± 95%% CI over the repetitions. The generator is "
      "deterministic (one follower per leader and label), so multimodality is not defined "
      "here.\n\n",
      f.feature_dim, f.half_a, f.half_b, augment_text,
      any_velocity ? " and input (the poses, or the poses and each frame's step from the one "
                     "before: velocity)"
                   : "",
      static_cast<int>(f.interaction.fits[0].grid.size()), describe(f.interaction),
      describe(f.follower), f.tested, f.repetitions, f.interaction.fits[0].fid_set,
      f.interaction.fits[1].fid_set,
      f.interaction.fits[0].fid_set / static_cast<int>(class_names.size()), f.feature_dim);
  s += "| model | feature network | FID | FID (real vs real) | diversity | diversity (real) | "
       "recognition accuracy (generated / real) |\n|---|---|---|---|---|---|---|\n";
  for (const ProtocolStudy& st : studies) {
    for (const auto& [name, net] :
         {std::pair<const char*, const FeatureNetwork*>{"interaction", &st.interaction},
          {"follower", &st.follower}}) {
      absl::StrAppendFormat(&s, "| %s | %s | %s | %s | %s | %s | %.3f / %.3f |\n", st.variant, name,
                            cell(net->fid), cell(net->real_fid), cell(net->diversity),
                            cell(net->real_diversity), net->generated_accuracy, net->test_accuracy);
    }
  }
  s += "\nRecognition accuracy per class, follower network (generated / real):\n\n| model |";
  for (const std::string& c : class_names) s += " " + c + " |";
  s += "\n|---|";
  for (size_t k = 0; k < class_names.size(); ++k) s += "---|";
  s += "\n";
  for (const ProtocolStudy& st : studies) {
    s += "| " + st.variant + " |";
    for (size_t k = 0; k < class_names.size(); ++k) {
      absl::StrAppendFormat(&s, " %.2f / %.2f |", st.follower.generated_accuracy_class[k],
                            st.follower.test_accuracy_class[k]);
    }
    s += "\n";
  }
  s += "\n## Interaction Mix, per sample\n\n";
  s += "Mix: the leaders of both classes generated with e_a + e_b, each read by the follower "
       "network's fit that did not train on it; the share whose two most "
       "probable recognised classes are a and b (goal: at least 70%). Negative: the leaders of a "
       "with e_a - e_b (and of b with e_b - e_a); the mean drop of the avoided class's "
       "probability against the leader's own one-hot label, and the share where it drops.\n\n";
  s += "| model | pair | mix samples | top two = {a, b} | negative samples | drop of P(avoided) "
       "| share dropping |\n|---|---|---|---|---|---|---|\n";
  for (const ProtocolStudy& st : studies) {
    for (const MixPair& p : st.pairs) {
      absl::StrAppendFormat(&s, "| %s | %s + %s | %d | %.0f%% | %d | %.3f | %.0f%% |\n", st.variant,
                            class_names[p.a], class_names[p.b], p.mix_samples,
                            100 * p.top_two_share, p.negative_samples, p.avoided_drop,
                            100 * p.avoided_drop_share);
    }
    absl::StrAppendFormat(&s,
                          "| %s | **mean over pairs** | | **%.0f%%** (goal 70%%) | | %.3f | |\n",
                          st.variant, 100 * st.mean_top_two_share, st.mean_avoided_drop);
  }
  return s + "\n";
}

}  // namespace mixmatch::tools
