#include "tools/train/reproduce_report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/eval/paper_tables.h"
#include "model/eval/svg_chart.h"
#include "model/util/file.h"
#include "tools/train/command.h"

namespace mixmatch::tools {
std::vector<double> VecFrom(const Json* j) {
  std::vector<double> v;
  if (j == nullptr || !j->is_array()) return v;
  for (const Json& x : j->items()) {
    v.push_back(x.is_number() ? x.as_number() : std::numeric_limits<double>::quiet_NaN());
  }
  return v;
}

const std::vector<VariantInfo>& Infos() {
  static const auto* v = new std::vector<VariantInfo>{
      {"full", "OURS (offline)", "OURS", true},
      {"online", "online (server)", nullptr, true},
      {"no_d", "OURS w/o D", "OURS w/o D", true},
      {"no_bone", "OURS w/o L_b", "OURS w/o L_b", true},
      {"no_cont", "OURS w/o L_c", "OURS w/o L_c", true},
      {"no_fc", "OURS w/o FC", "OURS w/o FC", true},
      {"no_multihot", "OURS w/o Multi-Hot Embed", "OURS w/o Multi-Hot Embed", true},
      {"men2022", "[MSHL22] baseline", nullptr, true},
      {"nn", "NN baseline", nullptr, false},
      {"untrained", "untrained (sanity)", nullptr, false},
  };
  return *v;
}

const VariantInfo* FindInfo(const std::string& name) {
  for (const VariantInfo& i : Infos()) {
    if (name == i.name) return &i;
  }
  return nullptr;
}

double NumOr(const Json* j, double def) {
  return j != nullptr && j->is_number() ? j->as_number() : def;
}

Json RunResult::ToJson() const {
  Json j = Json::Object();
  j.set("variant", variant);
  j.set("fold", fold);
  j.set("epochs", epochs);
  j.set("converged", converged);
  j.set("wall_seconds", wall_seconds);
  Json h = Json::Object();
  h.set("protocol", "honest: best validation checkpoint (held-out training subjects)");
  h.set("checkpoint", honest_checkpoint);
  h.set("epoch", honest_epoch);
  h.set("afd", NumberArray(honest_afd));
  std::vector<double> c(count.begin(), count.end());
  h.set("count", NumberArray(c));
  h.set("mean", honest_mean);
  j.set("honest", std::move(h));
  if (!paper_afd.empty()) {
    Json p = Json::Object();
    p.set("protocol",
          "test-selected: the single checkpoint with the lowest mean test AFD (selected on "
          "the test fold, the reference's rule)");
    p.set("afd", NumberArray(paper_afd));
    p.set("epoch", NumberArray(paper_epoch));
    j.set("paper", std::move(p));
  }
  Json cv = Json::Array();
  for (const auto& [e, a] : curve) {
    Json pt = Json::Array();
    pt.push_back(e);
    pt.push_back(NumberOrNull(a));
    cv.push_back(std::move(pt));
  }
  j.set("validation_curve", std::move(cv));
  return j;
}

absl::StatusOr<RunResult> RunResult::FromJson(const Json& j) {
  RunResult r;
  const Json* v = j.find("variant");
  const Json* h = j.find("honest");
  if (v == nullptr || !v->is_string() || h == nullptr || !h->is_object()) {
    return absl::InvalidArgumentError("result.json: missing variant or honest");
  }
  r.variant = v->as_string();
  r.fold = static_cast<int>(NumOr(j.find("fold"), 0));
  r.epochs = static_cast<int>(NumOr(j.find("epochs"), 0));
  const Json* conv = j.find("converged");
  r.converged = conv != nullptr && conv->is_bool() && conv->as_bool();
  r.wall_seconds = NumOr(j.find("wall_seconds"), 0);
  const Json* ck = h->find("checkpoint");
  if (ck != nullptr && ck->is_string()) r.honest_checkpoint = ck->as_string();
  r.honest_epoch = static_cast<int>(NumOr(h->find("epoch"), 0));
  r.honest_afd = VecFrom(h->find("afd"));
  for (double c : VecFrom(h->find("count"))) r.count.push_back(std::isfinite(c) ? int(c) : 0);
  r.honest_mean = NumOr(h->find("mean"), std::numeric_limits<double>::quiet_NaN());
  if (const Json* p = j.find("paper"); p != nullptr) {
    r.paper_afd = VecFrom(p->find("afd"));
    r.paper_epoch = VecFrom(p->find("epoch"));
  }
  if (r.honest_afd.size() != kNumClasses || r.count.size() != kNumClasses) {
    return absl::InvalidArgumentError("result.json: honest.afd/count need 6 values");
  }
  if (const Json* cv = j.find("validation_curve"); cv != nullptr && cv->is_array()) {
    for (const Json& pt : cv->items()) {
      const std::vector<double> xy = VecFrom(&pt);
      if (xy.size() == 2) r.curve.emplace_back(static_cast<int>(xy[0]), xy[1]);
    }
  }
  return r;
}

void SetHonest(const gan::Evaluation& e, RunResult* r) {
  r->honest_afd = e.afd;
  r->count = e.count;
  r->honest_mean = e.mean_afd;
}

double MeanOfClasses(const std::vector<double>& v) {
  double sum = 0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) sum += x, ++n;
  }
  return n > 0 ? sum / n : std::numeric_limits<double>::quiet_NaN();
}

Pooled Pool(const std::vector<RunResult>& runs) {
  Pooled p;
  std::vector<double> sum(kNumClasses, 0), psum(kNumClasses, 0), n(kNumClasses, 0);
  double nall = 0;
  bool have_paper = true;
  for (const RunResult& r : runs) {
    p.folds.push_back(r.fold);
    p.epochs_min = p.folds.size() == 1 ? r.epochs : std::min(p.epochs_min, r.epochs);
    p.epochs_max = std::max(p.epochs_max, r.epochs);
    p.wall_seconds += r.wall_seconds;
    have_paper = have_paper && r.paper_afd.size() == kNumClasses;
    for (int k = 0; k < kNumClasses; ++k) {
      if (r.count[k] == 0) continue;
      sum[k] += r.honest_afd[k] * r.count[k];
      n[k] += r.count[k];
      nall += r.count[k];
      if (have_paper) psum[k] += r.paper_afd[k] * r.count[k];
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int k = 0; k < kNumClasses; ++k) {
    p.afd.push_back(n[k] > 0 ? sum[k] / n[k] : nan);
    if (have_paper) p.paper_afd.push_back(n[k] > 0 ? psum[k] / n[k] : nan);
  }
  // The mean column is the mean of the class means, as in the paper's tables.
  if (nall > 0) {
    p.mean = MeanOfClasses(p.afd);
    if (have_paper) p.paper_mean = MeanOfClasses(p.paper_afd);
  }
  return p;
}

namespace {

double MeanOf(const std::array<double, 6>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / v.size();
}

std::string Cell(double v) { return std::isfinite(v) ? absl::StrFormat("%.3f", v) : "-"; }

std::string Row(const std::string& name, const std::vector<double>& v, double mean,
                const std::string& note) {
  std::string s = "| " + name;
  for (double x : v) s += " | " + Cell(x);
  return s + " | " + Cell(mean) + " | " + note + " |\n";
}

std::string PaperRow(const eval::paper::Row& r, const std::string& name) {
  return Row(name, std::vector<double>(r.values.begin(), r.values.end()), MeanOf(r.values),
             "paper (its protocol)");
}

std::string FoldsNote(const Pooled& p) {
  std::string folds = absl::StrJoin(p.folds, ",");
  std::string epochs = p.epochs_min == p.epochs_max ? absl::StrCat(p.epochs_max)
                                                    : absl::StrCat(p.epochs_min, "-", p.epochs_max);
  return absl::StrCat("folds ", folds, "; ", epochs, " epochs");
}

std::string Header(const ReportInput& in) {
  std::string s = "| method |";
  for (const std::string& c : in.class_names) s += " " + c + " |";
  s += " mean | budget / protocol |\n|---|";
  for (size_t i = 0; i <= in.class_names.size(); ++i) s += "---|";
  return s + "---|\n";
}

// The FID study's variants in the order of Table 1 (full, online, men2022).
std::vector<std::pair<std::string, FidResult>> FidInReportOrder(const ReportInput& in) {
  std::vector<std::pair<std::string, FidResult>> v;
  for (const VariantInfo& info : Infos()) {
    if (auto it = in.fid.find(info.name); it != in.fid.end()) v.emplace_back(*it);
  }
  return v;
}

// The full model pooled over the folds the ablations ran on, when those are fewer than the
// full model's.
std::optional<Pooled> FullOnAblationFolds(const ReportInput& in,
                                          const std::map<std::string, Pooled>& pooled) {
  std::set<int> folds;
  for (const VariantInfo& info : Infos()) {
    if (info.paper_row == nullptr || std::string(info.name) == "full") continue;
    if (auto it = pooled.find(info.name); it != pooled.end()) {
      folds.insert(it->second.folds.begin(), it->second.folds.end());
    }
  }
  auto full = in.runs.find("full");
  if (full == in.runs.end() || folds.empty()) return std::nullopt;
  std::vector<RunResult> subset;
  for (const RunResult& r : full->second) {
    if (folds.count(r.fold)) subset.push_back(r);
  }
  if (subset.empty() || subset.size() == full->second.size()) return std::nullopt;
  return Pool(subset);
}

// One variant's row of a table: the honest protocol, or (paper_protocol) the per-class test
// minimum; empty when the variant did not run.
std::string VariantRow(const std::map<std::string, Pooled>& pooled, const std::string& variant,
                       bool paper_protocol) {
  auto it = pooled.find(variant);
  if (it == pooled.end()) return "";
  const VariantInfo* info = FindInfo(variant);
  const Pooled& p = it->second;
  if (paper_protocol) {
    if (p.paper_afd.empty()) return "";
    return Row(std::string(info->label) + " [test-selected]", p.paper_afd, p.paper_mean,
               "selected on the test fold; " + FoldsNote(p));
  }
  return Row(std::string(info->label) + (info->trains ? " [honest]" : ""), p.afd, p.mean,
             FoldsNote(p));
}

// The report's title, provenance and the definition of AFD and of the two protocols.
std::string ReportIntro(const ReportInput& in) {
  std::string s;
  s += "# mixmatch: the paper's SBU tables, reproduced\n\n";
  absl::StrAppend(&s, "Command: `", in.command, "`  \n");
  if (!in.commit.empty()) absl::StrAppend(&s, "Commit: ", in.commit, "  \n");
  absl::StrAppendFormat(&s,
                        "Budget: up to %d epochs per run, validation every %d epochs, patience "
                        "%d, sizes %s; wall time of the runs: %s.\n\n",
                        in.epochs, in.validate_every, in.patience, in.sizes,
                        Duration(in.wall_seconds));
  s += "AFD as the reference computes it (docs/reference.md): squared distance of the 45-dim pose "
       "vector "
       "per frame, raw SBU units after the reference normalisation, averaged over frames and "
       "then over the test sequences of a class, pooled over the leave-one-subject-out folds "
       "run. Two protocols, labelled in every row: **honest** = the checkpoint with the best "
       "mean validation AFD on held-out training subjects (the test fold is never looked at); "
       "**test-selected** = the single checkpoint with the lowest mean test AFD, per class the "
       "values there (the reference code's rule, a selection on the test fold; only for "
       "comparison with the paper). `mixmatch-train protocol` reports the honest protocol "
       "without a validation subject carved out of the training set, over seeds with "
       "confidence intervals.\n\n";
  return s;
}

// Table 1: AFD per class, the paper's rows beside ours under both protocols.
std::string Table1Section(const ReportInput& in, const std::map<std::string, Pooled>& pooled) {
  std::string s;
  s += "## Table 1: AFD per class\n\n" + Header(in);
  s += PaperRow(*eval::paper::FindRow(eval::paper::Table1Afd(), "OURS"), "paper OURS");
  s += PaperRow(*eval::paper::FindRow(eval::paper::Table1Afd(), "[MSHL22]"), "paper [MSHL22]");
  s += PaperRow(*eval::paper::FindRow(eval::paper::Table1Afd(), "NN"), "paper NN");
  for (const char* v : {"full", "online", "men2022"}) s += VariantRow(pooled, v, false);
  for (const char* v : {"full", "online", "men2022"}) s += VariantRow(pooled, v, true);
  s += VariantRow(pooled, "nn", false) + VariantRow(pooled, "untrained", false) + "\n";

  return s;
}

// Table 4: the ablations, with the full model on the ablations' folds first.
std::string Table4Section(const ReportInput& in, const std::map<std::string, Pooled>& pooled) {
  std::string s;
  s += "## Table 4: ablations (AFD)\n\n" + Header(in);
  for (const VariantInfo& info : Infos()) {
    if (info.paper_row == nullptr) continue;
    s += PaperRow(*eval::paper::FindRow(eval::paper::Table4Ablations(), info.paper_row),
                  std::string("paper ") + info.paper_row);
  }
  // The ablations may have run on fewer folds than the full model: then the full model's row
  // over the same folds comes first, the fair comparison.
  std::string same_folds_honest, same_folds_paper;
  if (const auto p = FullOnAblationFolds(in, pooled)) {
    same_folds_honest =
        Row("OURS (offline) [honest], the ablations' folds", p->afd, p->mean, FoldsNote(*p));
    if (!p->paper_afd.empty()) {
      same_folds_paper = Row("OURS (offline) [test-selected], the ablations' folds", p->paper_afd,
                             p->paper_mean, "selected on the test fold; " + FoldsNote(*p));
    }
  }
  s += same_folds_honest;
  for (const VariantInfo& info : Infos()) {
    if (info.paper_row != nullptr) s += VariantRow(pooled, info.name, false);
  }
  s += same_folds_paper;
  for (const VariantInfo& info : Infos()) {
    if (info.paper_row != nullptr) s += VariantRow(pooled, info.name, true);
  }
  s += "\n";

  return s;
}

// The targets the report is held to, each met or missed.
std::string TargetsSection(const ReportInput& in, const std::map<std::string, Pooled>& pooled) {
  std::string s;
  s += "## Targets\n\n";
  if (auto f = pooled.find("full"); f != pooled.end()) {
    const auto& paper = eval::paper::FindRow(eval::paper::Table1Afd(), "OURS")->values;
    std::vector<std::string> missed;
    for (int k = 0; k < kNumClasses; ++k) {
      const double ours = f->second.afd[k];
      if (!(ours <= paper[k])) {
        missed.push_back(absl::StrFormat("%s %.3f vs %.2f (+%.0f%%)", in.class_names[k], ours,
                                         paper[k], 100 * (ours / paper[k] - 1)));
      }
    }
    absl::StrAppend(
        &s, "- Honest protocol, full model, AFD per class at or below the paper's: ",
        missed.empty() ? "**met** in every class" : "**missed** in " + absl::StrJoin(missed, "; "),
        ".\n");
    if (auto o = pooled.find("online"); o != pooled.end()) {
      const double ratio = o->second.mean / f->second.mean;
      absl::StrAppendFormat(&s,
                            "- Online variant within 15%% of the offline model's mean AFD: "
                            "%.3f vs %.3f (%+.1f%%): **%s**.\n",
                            o->second.mean, f->second.mean, 100 * (ratio - 1),
                            ratio <= 1.15 ? "met" : "missed");
    }
    if (auto u = pooled.find("untrained"); u != pooled.end()) {
      absl::StrAppendFormat(&s, "- Sanity: trained full model %.3f vs untrained %.3f: %s.\n",
                            f->second.mean, u->second.mean,
                            f->second.mean < u->second.mean ? "trained is better" : "NOT better");
    }
  }
  if (auto f = in.fid.find("full"), m = in.fid.find("men2022");
      f != in.fid.end() && m != in.fid.end()) {
    std::vector<std::string> missed;
    bool complete = true;
    for (int k = 0; k < kNumClasses; ++k) {
      complete = complete && std::isfinite(f->second.fid[k]) && std::isfinite(m->second.fid[k]);
    }
    for (int k = 0; k < kNumClasses && complete; ++k) {
      if (!(f->second.fid[k] < m->second.fid[k])) {
        missed.push_back(absl::StrFormat("%s %.2f vs %.2f", in.class_names[k], f->second.fid[k],
                                         m->second.fid[k]));
      }
    }
    absl::StrAppend(&s, "- FID of the full model below the Men et al. baseline in every class: ",
                    !complete        ? "**not evaluated** (a class has too few generated "
                                       "sequences for a covariance; run more folds)"
                    : missed.empty() ? "**met**"
                                     : "**missed** in " + absl::StrJoin(missed, "; "),
                    ".\n");
  }
  if (in.augmentation) {
    const auto& paper = eval::paper::Table6Accuracy();
    int up = 0, paper_up = 0;
    for (int k = 0; k < kNumClasses; ++k) {
      up += in.augmentation->augmented[k] > in.augmentation->original[k];
      paper_up += paper[1].values[k] > paper[0].values[k];
    }
    absl::StrAppendFormat(&s,
                          "- The augmented split raises accuracy in at least 5 of 6 classes "
                          "(paper's protocol): %d of 6 (paper: %d of 6): **%s**.\n",
                          up, paper_up, up >= 5 ? "met" : "missed");
  }
  s += "\n";

  return s;
}

// Table 2 (FID and recognition accuracy) and the motion-quality table.
std::string FidSection(const ReportInput& in) {
  std::string s;
  if (!in.fid.empty()) {
    s += "## Table 2: FID per class, and recognition accuracy of generated motion\n\n" +
         in.recognizer_note + "\n\n" + Header(in);
    for (const eval::paper::Row& r : eval::paper::Table2Fid()) {
      s += PaperRow(r, "paper FID " + r.method);
    }
    for (const auto& [variant, f] : FidInReportOrder(in)) {
      s += Row(std::string(FindInfo(variant)->label) + " FID [honest]", f.fid, MeanOfClasses(f.fid),
               absl::StrFormat("all classes pooled %.2f; %d generated (%s per class)", f.fid_all,
                               f.generated, absl::StrJoin(f.count, "/")));
    }
    for (const auto& [variant, f] : FidInReportOrder(in)) {
      s += Row(std::string(FindInfo(variant)->label) + " accuracy [honest]", f.accuracy,
               MeanOfClasses(f.accuracy), absl::StrFormat("overall %.3f", f.accuracy_all));
    }
    s += "\nA class's FID needs more generated sequences than feature dimensions (\"-\" "
         "otherwise). The paper's FID comes from an unpublished extractor: compare the ordering, "
         "not the values.\n\n";
    s += "## Beyond the paper: motion quality\n\n"
         "The same generated test sequences as Table 2 (honest checkpoints, pooled over the "
         "folds), in metres after undoing the normalisation: MPJPE and AFD against the real "
         "follower; bone-length error and jitter (std over frames) against the real follower's "
         "mean bone lengths; foot sliding (horizontal speed of a foot within 5 cm of the "
         "sequence's lowest foot height); interpenetration of the follower with its leader "
         "(share of frames in which limb capsules overlap, mean depth of those frames); "
         "diversity and multimodality of the recognizer's features (Action2Motion protocol, "
         "docs/reference.md). The last row is the real followers of the same test sequences.\n\n"
         "| method | MPJPE mm | AFD m^2 | bone error mm | bone jitter mm | foot sliding m/s | "
         "interpenetration frames | depth mm | diversity | multimodality |\n"
         "|---|---|---|---|---|---|---|---|---|---|\n";
    auto quality = [](const std::string& name, double mpjpe, double afd,
                      const eval::PhysicalSummary& p, double div, double mm) {
      const bool real = !std::isfinite(mpjpe);
      return absl::StrFormat(
          "| %s | %s | %s | %.1f | %.1f | %.3f | %.1f%% | %.1f | %.3f | %.3f |\n", name,
          real ? "-" : absl::StrFormat("%.1f", mpjpe), real ? "-" : absl::StrFormat("%.4f", afd),
          1000 * p.bone_abs, 1000 * p.bone_std, p.slide_speed, 100 * p.pen_share,
          1000 * p.pen_depth, div, mm);
    };
    for (const auto& [variant, f] : FidInReportOrder(in)) {
      s += quality(std::string(FindInfo(variant)->label) + " [honest]", f.mpjpe_mm, f.afd_m2,
                   f.physical, f.diversity, f.multimodality);
    }
    const FidResult& ref = in.fid.begin()->second;
    const double none = std::numeric_limits<double>::quiet_NaN();
    s += quality("real followers", none, none, ref.real_physical, ref.real_diversity,
                 ref.real_multimodality);
    s += "\n";
  }
  return s;
}

// Figures 6 and 7: class purity of the encoder's embedding and of its t-SNE map.
std::string EmbeddingSection(const ReportInput& in) {
  std::string s;
  if (!in.maps.empty()) {
    s += "## Embedding space (Figures 6 and 7)\n\nThe generator's encoder output (the "
         "concatenated hierarchical BiLSTM states) averaged over each sequence's frames, for "
         "every sequence with its one-hot label, through one fold's model (honest checkpoint); "
         "5-nearest-neighbour class purity (1 = classes apart) of the embedding and of its "
         "t-SNE map. With the label as an encoder stream (the reference's placement) the label's "
         "own "
         "BiLSTM states are part of this embedding, so classes separate by construction; the Men "
         "et al. baseline has no label input.\n\n| model | fold | points | purity (embedding) | "
         "purity (t-SNE map) | "
         "picture |\n|---|---|---|---|---|---|\n";
    for (const auto& [variant, m] : in.maps) {
      absl::StrAppendFormat(&s, "| %s | %d | %d | %.3f | %.3f | `tsne_%s.svg` |\n",
                            FindInfo(variant)->label, m.fold, m.group.size(), m.purity_embedding,
                            m.purity_map, variant);
    }
    s += "\n";
  }
  return s;
}

// Table 6: recognition trained with augmented data.
std::string AugmentationSection(const ReportInput& in) {
  std::string s;
  if (in.augmentation) {
    const AugmentationStudy& a = *in.augmentation;
    absl::StrAppendFormat(
        &s,
        "## Table 6: recognition with augmented data\n\nClassifier: the discriminator's "
        "structure with N outputs; half-half split per class; 300 generated sequences (50 per "
        "class, fold %d's full model, label scale jitter 0.8-1.2), half to each side. The "
        "generator was trained on subjects other than %d and its validation subject, so it has "
        "seen some sequences of the test half: the last row (augmented train, real test) is the "
        "fairer view but not leak-free.\n\n",
        a.fold, a.fold);
    s += "| split | train | test |";
    for (const std::string& c : in.class_names) s += " " + c + " |";
    s += " all |\n|---|---|---|";
    for (size_t i = 0; i <= in.class_names.size(); ++i) s += "---|";
    s += "\n";
    for (const eval::paper::Row& r : eval::paper::Table6Accuracy()) {
      s += "| paper " + r.method + (r.method == "Original" ? " | 99 | 98 |" : " | 124 | 123 |");
      for (double v : r.values) s += " " + Cell(v) + " |";
      s += " - |\n";
    }
    auto acc_row = [&](const std::string& name, int tr, int te, const std::vector<double>& v,
                       double all) {
      std::string r = absl::StrFormat("| %s | %d | %d |", name, tr, te);
      for (double x : v) r += " " + Cell(x) + " |";
      return r + " " + Cell(all) + " |\n";
    };
    s += acc_row("ours Original", a.train_original, a.test_original, a.original, a.original_all);
    s += acc_row("ours Augmented (paper's protocol)", a.train_augmented, a.test_augmented,
                 a.augmented, a.augmented_all);
    s += acc_row("ours Augmented train, real test", a.train_augmented, a.test_original,
                 a.augmented_on_real, a.augmented_on_real_all);
    s += "\n";
  }
  return s;
}

// Interaction Mix: class probabilities of mixed and negative labels, and label scale.
std::string MixSection(const ReportInput& in) {
  std::string s;
  if (in.mix) {
    s += "## Interaction Mix (full model, honest checkpoints, test leaders of both classes)\n\n"
         "Mean class probabilities of the recognizer for label e_a + e_b (mix) and e_a - e_b "
         "(avoid b).\n\n| label |";
    for (const std::string& c : in.class_names) s += " P(" + c + ") |";
    s += " leaders |\n|---|";
    for (size_t i = 0; i <= in.class_names.size(); ++i) s += "---|";
    s += "\n";
    for (const MixRow& r : in.mix->mixes) {
      absl::StrAppend(&s, "| ", in.class_names[r.a], r.sign > 0 ? " + " : " - ",
                      in.class_names[r.b], " |");
      for (double p : r.probs) s += " " + Cell(p) + " |";
      absl::StrAppend(&s, " ", r.sequences, " |\n");
    }
    s += "\nLabel scale (each leader with its own class, label = scale x one-hot): diversity of "
         "the generated features and recognition accuracy.\n\n| scale | diversity | accuracy "
         "|\n|---|---|---|\n";
    for (const ScaleRow& r : in.mix->scales) {
      absl::StrAppendFormat(&s, "| %.2f | %.3f | %.3f |\n", r.scale, r.diversity, r.accuracy);
    }
    absl::StrAppendFormat(&s, "| real followers | %.3f | - |\n\n", in.mix->real_diversity);
  }

  return s;
}

// Per fold: the mean of the class AFDs, honest protocol, and epochs trained.
std::string PerFoldSection(const ReportInput& in) {
  std::string s;
  s += "## Per fold (mean of the class AFDs on the test fold, honest protocol; epochs trained)"
       "\n\n| variant |";
  std::set<int> folds;
  for (const auto& [v, rs] : in.runs) {
    for (const RunResult& r : rs) folds.insert(r.fold);
  }
  for (int f : folds) absl::StrAppend(&s, " fold ", f, " |");
  s += "\n|---|";
  for (size_t i = 0; i < folds.size(); ++i) s += "---|";
  s += "\n";
  for (const VariantInfo& info : Infos()) {
    auto it = in.runs.find(info.name);
    if (it == in.runs.end()) continue;
    s += std::string("| ") + info.label + " |";
    for (int f : folds) {
      std::string cell = " - |";
      for (const RunResult& r : it->second) {
        if (r.fold != f) continue;
        const double mean = MeanOfClasses(r.honest_afd);
        cell = info.trains ? absl::StrFormat(" %.3f (%d%s) |", mean, r.epochs,
                                             r.converged ? ", converged" : "")
                           : absl::StrFormat(" %.3f |", mean);
      }
      s += cell;
    }
    s += "\n";
  }
  if (!in.strips.empty()) {
    s += "\n## Motion: best, median and worst test sequence per class\n\nThe full model's honest "
         "checkpoints on their folds' test sequences, ranked by AFD (leader blue, recorded "
         "follower green, generated follower orange; six frames from first to last):\n\n";
    s += in.strips;
  }
  return s;
}

// The pictures written beside the report.
std::string PicturesNote(const ReportInput& in) {
  std::string s;
  s += "\nPictures: `afd_per_class.svg` (Table 1), `ablations.svg` (Table 4), `curves.svg` "
       "(validation AFD while training)";
  if (in.mix) s += ", `mix_scale.svg` (diversity and accuracy against the label scale)";
  for (const auto& [variant, m] : in.maps) s += ", `tsne_" + variant + ".svg`";
  s += ".\n";
  return s;
}

}  // namespace

std::string Report(const ReportInput& in, const std::map<std::string, Pooled>& pooled) {
  return ReportIntro(in) + Table1Section(in, pooled) + Table4Section(in, pooled) +
         TargetsSection(in, pooled) + FidSection(in) + EmbeddingSection(in) +
         AugmentationSection(in) + MixSection(in) + PerFoldSection(in) + PicturesNote(in);
}

absl::Status WriteOutputs(const std::string& out_dir, const ReportInput& in) {
  std::map<std::string, Pooled> pooled;
  Json results = Json::Object();
  results.set("command", in.command);
  results.set("commit", in.commit);
  Json classes = Json::Array();
  for (const std::string& c : in.class_names) classes.push_back(c);
  results.set("classes", std::move(classes));
  Json variants = Json::Object();
  for (const auto& [variant, rs] : in.runs) {
    const Pooled p = Pool(rs);
    pooled[variant] = p;
    Json v = Json::Object();
    v.set("honest_afd", NumberArray(p.afd));
    v.set("honest_mean", NumberOrNull(p.mean));
    if (!p.paper_afd.empty()) {
      v.set("paper_protocol_afd", NumberArray(p.paper_afd));
      v.set("paper_protocol_mean", NumberOrNull(p.paper_mean));
    }
    Json runs = Json::Array();
    for (const RunResult& r : rs) runs.push_back(r.ToJson());
    v.set("runs", std::move(runs));
    variants.set(variant, std::move(v));
  }
  results.set("variants", std::move(variants));
  Json paper = Json::Object();
  for (const auto& [name, table] :
       {std::pair{"table1_afd", &eval::paper::Table1Afd()},
        std::pair{"table4_ablations", &eval::paper::Table4Ablations()}}) {
    Json t = Json::Object();
    for (const eval::paper::Row& r : *table) {
      t.set(r.method, NumberArray(std::vector<double>(r.values.begin(), r.values.end())));
    }
    paper.set(name, std::move(t));
  }
  results.set("paper", std::move(paper));
  if (!in.fid.empty()) {
    Json fid = Json::Object();
    for (const auto& [variant, f] : in.fid) fid.set(variant, FidJson(f));
    results.set("fid", std::move(fid));
  }
  if (in.mix) results.set("interaction_mix", MixJson(*in.mix, in.class_names));
  if (in.augmentation) results.set("augmentation", AugmentationJson(*in.augmentation));
  if (!in.maps.empty()) {
    Json maps = Json::Object();
    for (const auto& [variant, m] : in.maps) {
      Json j = Json::Object();
      j.set("fold", m.fold);
      j.set("points", static_cast<int>(m.group.size()));
      j.set("purity_embedding", m.purity_embedding);
      j.set("purity_map", m.purity_map);
      maps.set(variant, std::move(j));
    }
    results.set("embedding", std::move(maps));
  }
  if (auto s = WriteFileAtomic(out_dir + "/results.json", results.Dump(2) + "\n"); !s.ok()) {
    return s;
  }
  if (auto s = WriteFileAtomic(out_dir + "/report.md", Report(in, pooled)); !s.ok()) return s;

  // Pictures.
  auto values = [](const eval::paper::Row& r) {
    return std::vector<double>(r.values.begin(), r.values.end());
  };
  std::vector<eval::BarSeries> bars = {
      {"paper OURS", values(*eval::paper::FindRow(eval::paper::Table1Afd(), "OURS"))}};
  for (const char* v : {"full", "online", "men2022", "nn"}) {
    if (auto it = pooled.find(v); it != pooled.end()) {
      bars.push_back({std::string(FindInfo(v)->label), it->second.afd});
    }
  }
  if (auto it = pooled.find("full"); it != pooled.end() && !it->second.paper_afd.empty()) {
    bars.push_back({"OURS, test-selected", it->second.paper_afd});
  }
  if (auto s = WriteFileAtomic(out_dir + "/afd_per_class.svg",
                               eval::GroupedBarChartSvg("AFD per class (SBU; lower is better)",
                                                        "AFD (raw units)", in.class_names, bars));
      !s.ok()) {
    return s;
  }
  std::vector<eval::BarSeries> abl;
  for (const VariantInfo& info : Infos()) {
    if (info.paper_row == nullptr) continue;
    if (auto it = pooled.find(info.name); it != pooled.end()) {
      abl.push_back({info.label, it->second.afd});
    }
    if (std::string(info.name) == "full") {
      if (const auto p = FullOnAblationFolds(in, pooled)) {
        abl.back() = {absl::StrCat(info.label, ", folds ", absl::StrJoin(p->folds, ",")), p->afd};
      }
    }
  }
  if (auto s = WriteFileAtomic(out_dir + "/ablations.svg",
                               eval::GroupedBarChartSvg("Ablations: AFD per class (honest)",
                                                        "AFD (raw units)", in.class_names, abl));
      !s.ok()) {
    return s;
  }
  std::vector<eval::LineSeries> lines;
  for (const VariantInfo& info : Infos()) {
    auto it = in.runs.find(info.name);
    if (it == in.runs.end() || it->second.empty() || !info.trains) continue;
    const RunResult& r = it->second.front();  // the first fold run
    eval::LineSeries l{absl::StrCat(info.name, " fold ", r.fold), {}, {}};
    for (const auto& [e, a] : r.curve) {
      l.x.push_back(e);
      l.y.push_back(a);
    }
    lines.push_back(std::move(l));
  }
  if (auto s = WriteFileAtomic(out_dir + "/curves.svg",
                               eval::LineChartSvg("Mean validation AFD while training", "epoch",
                                                  "AFD (raw units)", lines));
      !s.ok()) {
    return s;
  }
  for (const auto& [variant, m] : in.maps) {
    if (auto s = WriteFileAtomic(
            out_dir + "/tsne_" + variant + ".svg",
            eval::ScatterChartSvg(absl::StrFormat("t-SNE of the generator embedding: %s (fold %d)",
                                                  FindInfo(variant)->label, m.fold),
                                  m.x, m.y, m.group, in.class_names));
        !s.ok()) {
      return s;
    }
  }
  if (in.mix) {
    eval::LineSeries div{"diversity (generated)", {}, {}}, acc{"accuracy x 10", {}, {}};
    eval::LineSeries real{"diversity (real)", {}, {}};
    for (const ScaleRow& r : in.mix->scales) {
      div.x.push_back(r.scale);
      div.y.push_back(r.diversity);
      acc.x.push_back(r.scale);
      acc.y.push_back(10 * r.accuracy);
      real.x.push_back(r.scale);
      real.y.push_back(in.mix->real_diversity);
    }
    return WriteFileAtomic(
        out_dir + "/mix_scale.svg",
        eval::LineChartSvg("Label scale: diversity and recognition accuracy", "label scale",
                           "diversity / accuracy x 10", {div, real, acc}));
  }
  return absl::OkStatus();
}

}  // namespace mixmatch::tools
