#include "tools/train/protocol_studies.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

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

// A feature network on the followers of seqs: its width and epochs chosen inside half A
// (trained on a1, scored on a2), then trained on all of A. B is not looked at.
absl::StatusOr<eval::Recognizer> TrainFeatureNetwork(
    const std::vector<MotionSequence>& seqs, eval::RecognizerConfig rc,
    const std::vector<int>& half_a, const std::vector<int>& a1, const std::vector<int>& a2,
    const StudyOptions& options, bool metres, FeatureNetwork* net) {
  rc.num_joints = seqs[0].num_joints();
  std::vector<Frames> a2_motion;
  std::vector<int> a2_class;
  for (int i : a2)
    a2_motion.push_back(seqs[i].follower_frames()), a2_class.push_back(seqs[i].class_id);
  auto config_of = [&](const FeatureNetwork::GridPoint& p) {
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
          net->grid.push_back({hidden, epochs, aug, vel, 0.0});
        }
      }
    }
  }
  const FeatureNetwork::GridPoint* best = nullptr;
  for (FeatureNetwork::GridPoint& p : net->grid) {
    auto r = eval::Recognizer::Train(config_of(p), seqs, a1);
    if (!r.ok()) return r.status();
    auto acc = eval::RecognitionAccuracy(*r, a2_motion, a2_class);
    if (!acc.ok()) return acc.status();
    p.accuracy = acc->mean_all;
    if (best == nullptr || p.accuracy > best->accuracy) best = &p;
  }
  net->hidden = best->hidden;
  net->epochs = best->epochs;
  net->augmented = best->augmented;
  net->velocity = best->velocity;
  eval::RecognizerTrainStats ts;
  auto rec = eval::Recognizer::Train(config_of(*best), seqs, half_a, &ts);
  if (!rec.ok()) return rec.status();
  net->train_accuracy = ts.train_accuracy;
  return rec;
}

// A feature network's figures on half B: test accuracy on the real motions, recognition
// accuracy of the generated ones, and FID and diversity over options.repetitions random halves
// (seeded by options.seed: every network sees the same halves of size |B| / 2). Returns the
// generated motions' outputs.
absl::StatusOr<eval::RecognizerOutput> Score(const eval::Recognizer& rec,
                                             const std::vector<Frames>& real,
                                             const std::vector<Frames>& gen,
                                             const std::vector<int>& class_of,
                                             const StudyOptions& options, FeatureNetwork* net) {
  auto real_out = rec.Run(real);
  if (!real_out.ok()) return real_out.status();
  const eval::ClassMeans real_acc =
      eval::RecognitionAccuracy(*real_out, class_of, rec.config().class_ids);
  net->test_accuracy = real_acc.mean_all;
  net->test_accuracy_class = real_acc.mean;
  auto gen_out = rec.Run(gen);
  if (!gen_out.ok()) return gen_out.status();
  const eval::ClassMeans gen_acc =
      eval::RecognitionAccuracy(*gen_out, class_of, rec.config().class_ids);
  net->generated_accuracy = gen_acc.mean_all;
  net->generated_accuracy_class = gen_acc.mean;
  std::mt19937_64 rng(options.seed);
  std::vector<double> fid, real_fid, div, real_div;
  for (int r = 0; r < options.repetitions; ++r) {
    std::vector<int> perm(real.size());
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), rng);
    const int h = static_cast<int>(perm.size() / 2);
    const std::vector<int> b1(perm.begin(), perm.begin() + h), b2(perm.begin() + h, perm.end());
    const nn::MatD ref = Rows(real_out->features, b2);
    auto f = eval::Fid(Rows(gen_out->features, b1), ref);
    auto fr = eval::Fid(Rows(real_out->features, b1), ref);
    if (!f.ok()) return f.status();
    if (!fr.ok()) return fr.status();
    fid.push_back(*f);
    real_fid.push_back(*fr);
    eval::DiversityOptions dopt;
    dopt.seed = options.seed + static_cast<uint64_t>(r);
    div.push_back(eval::Diversity(Rows(gen_out->features, b1), dopt));
    real_div.push_back(eval::Diversity(Rows(real_out->features, b1), dopt));
  }
  net->fid = MeanWithCi(fid);
  net->real_fid = MeanWithCi(real_fid);
  net->diversity = MeanWithCi(div);
  net->real_diversity = MeanWithCi(real_div);
  return gen_out;
}

}  // namespace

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
  const auto [half_a, half_b] = AlternateByClass(geo, config, all);
  // The models, and for each B sequence the fold that tests it (its first subject's, else its
  // second's); sequences no given fold tests are left out.
  std::map<int, serving::LoadedGenerator> models;
  for (const auto& [fold, path] : checkpoints) {
    auto g = serving::ReadGenerator(path);
    if (!g.ok()) return g.status();
    models.emplace(fold, *std::move(g));
  }
  std::vector<int> b, model_of, class_of, label_of;
  for (int i : half_b) {
    const MotionSequence& s = geo.seqs[i];
    const int fold = models.count(s.subject_a)   ? s.subject_a
                     : models.count(s.subject_b) ? s.subject_b
                                                 : 0;
    if (fold == 0) continue;
    b.push_back(i);
    model_of.push_back(fold);
    class_of.push_back(s.class_id);
    label_of.push_back(config.LabelIndex(s.class_id));
  }
  if (b.size() < 4) return absl::FailedPreconditionError("studies: too few test sequences");
  st.train_real = static_cast<int>(half_a.size());
  st.test_real = static_cast<int>(b.size());
  st.half = st.test_real / 2;
  eval::RecognizerConfig rc;
  rc.class_ids = config.class_ids;
  rc.feature_dim = options.feature_dim;
  rc.seed = options.seed;
  const auto [a1, a2] = AlternateByClass(geo, config, half_a);
  // The generated followers of B with their own labels.
  auto gen = Generate(geo, b, model_of, models, nullptr);
  if (!gen.ok()) return gen.status();
  st.repetitions = options.repetitions;
  // The follower network.
  std::vector<Frames> real;
  for (int i : b) real.push_back(geo.seqs[i].follower_frames());
  const bool metres = config.units == "metres";
  auto rec = TrainFeatureNetwork(geo.seqs, rc, half_a, a1, a2, options, metres, &st.follower);
  if (!rec.ok()) return rec.status();
  auto gen_out = Score(*rec, real, *gen, class_of, options, &st.follower);
  if (!gen_out.ok()) return gen_out.status();
  // The interaction network: the same, both people as one body.
  const std::vector<MotionSequence> pairs = PairBodies(geo.seqs);
  std::vector<Frames> real_pairs, gen_pairs;
  for (size_t i = 0; i < b.size(); ++i) {
    real_pairs.push_back(pairs[b[i]].follower_frames());
    gen_pairs.push_back(PairBody(geo.seqs[b[i]].leader_frames(), (*gen)[i]));
  }
  auto irec = TrainFeatureNetwork(pairs, rc, half_a, a1, a2, options, metres, &st.interaction);
  if (!irec.ok()) return irec.status();
  if (auto s = Score(*irec, real_pairs, gen_pairs, class_of, options, &st.interaction); !s.ok()) {
    return s.status();
  }
  // Interaction Mix, per sample.
  std::vector<double> shares, drops;
  for (int a = 0; a < n; ++a) {
    for (int c = a + 1; c < n; ++c) {
      MixPair p;
      p.a = a;
      p.b = c;
      std::vector<int> idx, folds, own;
      for (size_t i = 0; i < b.size(); ++i) {
        if (label_of[i] == a || label_of[i] == c) {
          idx.push_back(b[i]);
          folds.push_back(model_of[i]);
          own.push_back(static_cast<int>(i));
        }
      }
      if (idx.empty()) continue;
      nn::Mat mix = nn::Mat::Zero(1, n);
      mix(0, a) = 1;
      mix(0, c) = 1;
      auto m = Generate(geo, idx, folds, models, &mix);
      if (!m.ok()) return m.status();
      auto mo = rec->Run(*m);
      if (!mo.ok()) return mo.status();
      int hits = 0;
      for (int i = 0; i < mo->probs.rows(); ++i) {
        std::vector<int> k(n);
        std::iota(k.begin(), k.end(), 0);
        std::partial_sort(k.begin(), k.begin() + 2, k.end(),
                          [&](int x, int y) { return mo->probs(i, x) > mo->probs(i, y); });
        hits += (k[0] == a && k[1] == c) || (k[0] == c && k[1] == a);
      }
      p.mix_samples = static_cast<int>(idx.size());
      p.top_two_share = static_cast<double>(hits) / idx.size();
      // Negatives: the leaders of a with e_a - e_b (avoid b), and of b with e_b - e_a.
      double drop = 0;
      int dropped = 0, count = 0;
      for (const auto& [own_k, avoid] : {std::pair{a, c}, std::pair{c, a}}) {
        std::vector<int> li, lf, lo;
        for (size_t j = 0; j < idx.size(); ++j) {
          if (label_of[own[j]] == own_k)
            li.push_back(idx[j]), lf.push_back(folds[j]), lo.push_back(own[j]);
        }
        if (li.empty()) continue;
        nn::Mat neg = nn::Mat::Zero(1, n);
        neg(0, own_k) = 1;
        neg(0, avoid) = -1;
        auto g = Generate(geo, li, lf, models, &neg);
        if (!g.ok()) return g.status();
        auto go = rec->Run(*g);
        if (!go.ok()) return go.status();
        for (size_t j = 0; j < li.size(); ++j) {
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
  j.set("real_half_a", s.train_real);
  j.set("real_half_b", s.test_real);
  // The follower network's figures at the top level (the recognizer the mix labels use), the
  // interaction network's in "interaction_network".
  auto network = [](const FeatureNetwork& f, Json* j) {
    j->set("recognizer_hidden", f.hidden);
    j->set("recognizer_epochs", f.epochs);
    j->set("recognizer_augmented", f.augmented);
    j->set("recognizer_velocity", f.velocity);
    Json grid = Json::Array();
    for (const auto& g : f.grid) {
      Json e = Json::Object();
      e.set("hidden", g.hidden);
      e.set("epochs", g.epochs);
      e.set("augmented", g.augmented);
      e.set("velocity", g.velocity);
      e.set("inner_accuracy", g.accuracy);
      grid.push_back(std::move(e));
    }
    j->set("recognizer_selection", std::move(grid));
    j->set("recognizer_train_accuracy", f.train_accuracy);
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
  j.set("half", s.half);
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
  auto aug = [](const FeatureNetwork& n) {
    return absl::StrCat(n.augmented ? "augmented" : "not augmented",
                        n.velocity ? ", with velocity" : "");
  };
  bool any_augmented = false;
  for (const auto& g : f.interaction.grid) any_augmented |= g.augmented;
  const std::string augment_text =
      any_augmented ? absl::StrFormat(
                          "off, or a random yaw of up to %.0f degrees and a scale of "
                          "1 +- %.2f per sequence and batch",
                          f.augment_yaw_degrees, f.augment_scale)
                    : "off: the yaw needs metres";
  bool any_velocity = false;
  for (const auto& g : f.interaction.grid) any_velocity |= g.velocity;
  absl::StrAppendFormat(
      &s,
      "Two feature networks (BiLSTM recognizers; the tanh feature layer of %d dimensions) train "
      "on the real sequences of half A (%d sequences: per class, alternate sequences by id), "
      "each with its width, epochs, training augmentation (%s)%s chosen among %d settings by "
      "training on alternate sequences of A and scoring the others. The **interaction "
      "network** reads both people as one body (leader and follower), as interaction-generation "
      "papers' feature extractors do: BiLSTM(%d), %d epochs, %s, test accuracy on the %d real "
      "pairs of half B **%.3f** (train %.3f); its features give the FID and diversity below. The "
      "**follower network** reads the follower alone (what the label controls): BiLSTM(%d), %d "
      "epochs, %s, test accuracy **%.3f** (train %.3f); it gives the recognition accuracy and "
      "the mix labels. Each B follower is "
      "generated once, by the honest model of the fold that tests it, and a generated pair "
      "keeps its real leader. FID: %d repetitions, each splitting B at random into halves of "
      "%d; FID(generated) compares the generated sequences of one half with the real ones of "
      "the other, FID(real) the real sequences of the two halves (the floor of this sample "
      "size). Pooled over the classes (a class's half holds about %d sequences, fewer than the "
      "%d feature dimensions). Mean ± 95%% CI over the repetitions. The generator is "
      "deterministic (one follower per leader and label), so multimodality is not defined "
      "here.\n\n",
      f.feature_dim, f.train_real, augment_text,
      any_velocity ? " and input (the poses, or the poses and each frame's step from the one "
                     "before: velocity)"
                   : "",
      static_cast<int>(f.interaction.grid.size()), f.interaction.hidden, f.interaction.epochs,
      aug(f.interaction), f.test_real, f.interaction.test_accuracy, f.interaction.train_accuracy,
      f.follower.hidden, f.follower.epochs, aug(f.follower), f.follower.test_accuracy,
      f.follower.train_accuracy, f.repetitions, f.half,
      f.half / static_cast<int>(class_names.size()), f.feature_dim);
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
  s += "Mix: the B leaders of both classes generated with e_a + e_b; the share whose two most "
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
