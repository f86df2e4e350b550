#include "tools/train/reproduce_command.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "model/data/sbu_reader.h"
#include "model/eval/paper_tables.h"
#include "model/eval/svg_chart.h"
#include "model/gan/nearest_neighbour.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/command.h"
#include "tools/train/evaluate_command.h"
#include "tools/train/reproduce_studies.h"
#include "tools/train/strips.h"
#include "tools/train/train_command.h"

namespace mixmatch::tools {
namespace {

namespace fs = std::filesystem;

constexpr char kUsage[] =
    "usage: mixmatch-train reproduce --sbu DIR --out DIR [--folds 1,2,...] [--variants a,b,...]\n"
    "         [--epochs N] [--validate-every E] [--patience P] [--sizes reference|tiny]\n"
    "         [--config FILE] [--window W] [--lookahead L] [--threads T] [--commit TEXT]\n"
    "         [--no-report] [--no-studies]\n"
    "variants: full online no_d no_bone no_cont no_fc no_multihot men2022 nn untrained\n"
    "defaults: folds 1-7, every variant, 300 epochs, validation every 10, patience 0 (all\n"
    "          epochs), reference sizes, window 8, lookahead 0, threads 1\n";

constexpr int kNumClasses = 6;

struct VariantInfo {
  const char* name;
  const char* label;      // in the report
  const char* paper_row;  // Table 4 row, or nullptr
  bool trains;
};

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

std::string Duration(double s) {
  const int64_t t = static_cast<int64_t>(s + 0.5);
  if (t >= 3600) return absl::StrFormat("%dh%02dm", t / 3600, (t / 60) % 60);
  return absl::StrFormat("%dm%02ds", t / 60, t % 60);
}

Json Num(double v) { return std::isfinite(v) ? Json(v) : Json(); }
double NumOr(const Json* j, double def) {
  return j != nullptr && j->is_number() ? j->as_number() : def;
}

Json Vec(const std::vector<double>& v) {
  Json a = Json::Array();
  for (double x : v) a.push_back(Num(x));
  return a;
}

std::vector<double> VecFrom(const Json* j) {
  std::vector<double> v;
  if (j == nullptr || !j->is_array()) return v;
  for (const Json& x : j->items()) {
    v.push_back(x.is_number() ? x.as_number() : std::numeric_limits<double>::quiet_NaN());
  }
  return v;
}

// ------------------------------------------------------------------------------------------
// Progress: one status line (runs, epochs, ETA) redrawn as the train command reports epochs.

class Progress {
 public:
  // tty: redraw one status line; otherwise (a log file) print the status at run ends only.
  Progress(std::ostream* out, int64_t total_epochs, bool tty)
      : out_(out), total_(total_epochs), tty_(tty) {}
  void StartRun(const std::string& name, int epochs) {
    name_ = name;
    run_epochs_ = epochs;
    run_done_ = 0;
  }
  // The train command finished epoch `e` of the current run (or resumed at it).
  void Epoch(int e, bool resumed) {
    const int64_t delta = std::max(0, e - run_done_);
    run_done_ = std::max(run_done_, e);
    if (resumed) {
      skipped_ += delta;
    } else {
      done_ += delta;
    }
    Draw();
  }
  // The run ended early (converged) or was already done: its remaining epochs are not due.
  void EndRun() {
    skipped_ += std::max(0, run_epochs_ - run_done_);
    run_done_ = run_epochs_;
    Draw();
  }
  void Line(const std::string& s) {
    if (!tty_) {
      *out_ << s << "  [" << Status() << "]\n" << std::flush;
      return;
    }
    *out_ << "\r\033[K" << s << "\n" << std::flush;
  }

 private:
  std::string Status() const {
    const int64_t due = std::max<int64_t>(1, total_ - skipped_);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (total_ - skipped_ <= 0) {  // every run was done before (or ended early)
      return absl::StrFormat("100%% of the epochs, elapsed %s, ETA %s", Duration(secs),
                             Duration(0));
    }
    return absl::StrFormat("%.0f%% of the epochs, elapsed %s, ETA %s",
                           100.0 * std::min<int64_t>(done_, due) / due, Duration(secs),
                           done_ > 0 ? Duration(secs / done_ * (due - done_)) : "?");
  }
  void Draw() {
    if (!tty_) return;
    const int64_t due = std::max<int64_t>(1, total_ - skipped_);
    const double frac =
        total_ - skipped_ <= 0 ? 1.0 : std::min(1.0, static_cast<double>(done_) / due);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const std::string eta = frac >= 1.0 ? Duration(0)
                            : done_ > 0 ? Duration(secs / done_ * (due - done_))
                                        : "?";
    const int width = 30, fill = static_cast<int>(frac * width);
    *out_ << "\r\033[K[" << std::string(fill, '#') << std::string(width - fill, '.') << "] "
          << absl::StrFormat("%3.0f%%  %s epoch %d/%d  elapsed %s  ETA %s", 100 * frac, name_,
                             run_done_, run_epochs_, Duration(secs), eta)
          << std::flush;
  }
  std::ostream* out_;
  const int64_t total_;
  const bool tty_;
  int64_t done_ = 0, skipped_ = 0;
  std::string name_;
  int run_epochs_ = 0, run_done_ = 0;
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// The train command's output: to the run's train.out, and "epoch N/M" lines to the progress.
class TeeBuf : public std::streambuf {
 public:
  TeeBuf(std::ostream* file, Progress* progress, bool resumed)
      : file_(file), progress_(progress), resumed_(resumed) {}

 protected:
  int overflow(int c) override {
    if (c == EOF) return 0;
    file_->put(static_cast<char>(c));
    if (c == '\n') {
      int e = 0;
      if (line_.rfind("epoch ", 0) == 0 &&
          absl::SimpleAtoi(line_.substr(6, line_.find('/') - 6), &e)) {
        progress_->Epoch(e, false);
      } else if (line_.rfind("resumed at epoch ", 0) == 0 &&
                 absl::SimpleAtoi(line_.substr(17), &e) && resumed_) {
        progress_->Epoch(e, true);
      }
      line_.clear();
    } else {
      line_ += static_cast<char>(c);
    }
    return c;
  }

 private:
  std::ostream* file_;
  Progress* progress_;
  const bool resumed_;
  std::string line_;
};

// ------------------------------------------------------------------------------------------
// One run's evaluation (result.json).

struct RunResult {
  std::string variant;
  int fold = 0;
  int epochs = 0;  // trained
  bool converged = false;
  double wall_seconds = 0;  // of the training (all sessions)
  std::string honest_checkpoint;
  int honest_epoch = 0;
  std::vector<double> honest_afd;  // per class (NaN without test sequences)
  std::vector<int> count;          // test sequences per class
  double honest_mean = 0;
  std::vector<double> paper_afd;  // per class: min over checkpoints (test-fold selection)
  std::vector<double> paper_epoch;
  std::vector<std::pair<int, double>> curve;  // (epoch, mean validation AFD)

  Json ToJson() const {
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
    h.set("afd", Vec(honest_afd));
    std::vector<double> c(count.begin(), count.end());
    h.set("count", Vec(c));
    h.set("mean", honest_mean);
    j.set("honest", std::move(h));
    if (!paper_afd.empty()) {
      Json p = Json::Object();
      p.set("protocol",
            "paper: per class the lowest test AFD over the checkpoints (selected on "
            "the test fold)");
      p.set("afd", Vec(paper_afd));
      p.set("epoch", Vec(paper_epoch));
      j.set("paper", std::move(p));
    }
    Json cv = Json::Array();
    for (const auto& [e, a] : curve) {
      Json pt = Json::Array();
      pt.push_back(e);
      pt.push_back(Num(a));
      cv.push_back(std::move(pt));
    }
    j.set("validation_curve", std::move(cv));
    return j;
  }

  static absl::StatusOr<RunResult> FromJson(const Json& j) {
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
};

void SetHonest(const gan::Evaluation& e, RunResult* r) {
  r->honest_afd = e.afd;
  r->count = e.count;
  r->honest_mean = e.mean_afd;
}

// log.jsonl: validation curve (the last record per epoch wins: a resumed run repeats epochs)
// and the final record's fields.
void ReadLog(const std::string& path, RunResult* r) {
  auto text = ReadFileToString(path);
  if (!text.ok()) return;
  std::map<int, double> curve, seconds;
  for (absl::string_view line : absl::StrSplit(*text, '\n', absl::SkipEmpty())) {
    auto j = Json::Parse(line);
    if (!j.ok()) continue;
    const int epoch = static_cast<int>(NumOr(j->find("epoch"), 0));
    r->epochs = std::max(r->epochs, epoch);
    if (const Json* v = j->find("validation_afd"); v != nullptr) {
      curve[epoch] = NumOr(v->find("mean"), std::numeric_limits<double>::quiet_NaN());
    }
    if (j->find("d_loss") != nullptr) seconds[epoch] = NumOr(j->find("seconds"), 0);
    if (const Json* c = j->find("converged"); c != nullptr && c->is_bool()) {
      r->converged = c->as_bool();  // the final record of a train session
    }
    if (const Json* b = j->find("best_epoch"); b != nullptr && b->is_number()) {
      r->honest_epoch = static_cast<int>(b->as_number());
    }
  }
  r->curve.assign(curve.begin(), curve.end());
  r->wall_seconds = 0;  // training time: the epochs' wall time over every session
  for (const auto& [e, sec] : seconds) r->wall_seconds += sec;
}

// The newest ckpt-EEEEEE.safetensors of a run directory (epoch, path), or (0, "").
std::pair<int, std::string> NewestCheckpoint(const std::string& dir) {
  std::pair<int, std::string> best{0, ""};
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    int epoch = 0;
    if (name.rfind("ckpt-", 0) == 0 && name.size() > 17 &&
        absl::SimpleAtoi(name.substr(5, name.size() - 5 - 12), &epoch) && epoch > best.first) {
      best = {epoch, e.path().string()};
    }
  }
  return best;
}

absl::StatusOr<gan::Evaluation> TestAfdOf(const std::string& checkpoint, const EvalData& data) {
  auto ckpt = nn::ReadCheckpoint(checkpoint);
  if (!ckpt.ok()) return ckpt.status();
  auto g = serving::LoadGenerator(*ckpt);
  if (!g.ok()) return g.status();
  return gan::EvaluateAfd(g->config, g->params, data.seqs, data.split.test);
}

// Evaluates a trained run directory under both protocols and removes the intermediate
// checkpoints.
absl::StatusOr<RunResult> EvaluateRun(const std::string& variant, int fold, const std::string& dir,
                                      const EvalData& data) {
  RunResult r;
  r.variant = variant;
  r.fold = fold;
  ReadLog(dir + "/log.jsonl", &r);
  const std::string best = dir + "/best.safetensors", last = dir + "/last.safetensors";
  r.honest_checkpoint = fs::exists(best) ? "best.safetensors" : "last.safetensors";
  if (!fs::exists(best)) r.honest_epoch = r.epochs;
  auto honest = TestAfdOf(dir + "/" + r.honest_checkpoint, data);
  if (!honest.ok()) return honest.status();
  SetHonest(*honest, &r);
  // The paper's protocol: every checkpoint of the run against the test fold.
  std::vector<std::pair<int, std::string>> ckpts;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    int epoch = 0;
    if (name.rfind("ckpt-", 0) == 0 && name.size() > 17 &&
        absl::SimpleAtoi(name.substr(5, name.size() - 5 - 12), &epoch)) {
      ckpts.emplace_back(epoch, e.path().string());
    }
  }
  ckpts.emplace_back(r.epochs, last);
  std::sort(ckpts.begin(), ckpts.end());
  r.paper_afd.assign(kNumClasses, std::numeric_limits<double>::infinity());
  r.paper_epoch.assign(kNumClasses, 0);
  for (const auto& [epoch, path] : ckpts) {
    auto ev = TestAfdOf(path, data);
    if (!ev.ok()) return ev.status();
    for (int k = 0; k < kNumClasses; ++k) {
      if (ev->afd[k] < r.paper_afd[k]) {
        r.paper_afd[k] = ev->afd[k];
        r.paper_epoch[k] = epoch;
      }
    }
  }
  for (double& a : r.paper_afd) {
    if (!std::isfinite(a)) a = std::numeric_limits<double>::quiet_NaN();
  }
  if (auto s = WriteFileAtomic(dir + "/result.json", r.ToJson().Dump(2) + "\n"); !s.ok()) return s;
  for (const auto& [epoch, path] : ckpts) {
    if (path != last) fs::remove(path, ec);
  }
  return r;
}

// ------------------------------------------------------------------------------------------
// Aggregation over folds and the report.

struct Pooled {
  std::vector<double> afd, paper_afd;  // per class, pooled over the folds' test sequences
  double mean = std::numeric_limits<double>::quiet_NaN();
  double paper_mean = std::numeric_limits<double>::quiet_NaN();
  std::vector<int> folds;
  int epochs_min = 0, epochs_max = 0;
  double wall_seconds = 0;
};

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

struct ReportInput {
  std::vector<std::string> class_names;
  std::map<std::string, std::vector<RunResult>> runs;  // variant -> per fold
  std::string command, commit;
  double wall_seconds = 0;
  int epochs = 0, validate_every = 0, patience = 0;
  std::string sizes;
  // The studies (absent when not run).
  std::map<std::string, FidResult> fid;  // variant -> FID
  std::optional<MixStudy> mix;
  std::map<std::string, EmbeddingMap> maps;  // variant -> t-SNE of its embedding
  std::optional<AugmentationStudy> augmentation;
  std::string recognizer_note;
  std::string strips;  // Markdown of strips/ (the full model's best, median, worst per class)
};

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
    return Row(std::string(info->label) + " [paper protocol]", p.paper_afd, p.paper_mean,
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
       "**paper** = per class the lowest test AFD over the run's checkpoints (the reference "
       "code's selection on the test fold; only for comparison with the paper).\n\n";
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
      same_folds_paper = Row("OURS (offline) [paper protocol], the ablations' folds", p->paper_afd,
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
    v.set("honest_afd", Vec(p.afd));
    v.set("honest_mean", Num(p.mean));
    if (!p.paper_afd.empty()) {
      v.set("paper_protocol_afd", Vec(p.paper_afd));
      v.set("paper_protocol_mean", Num(p.paper_mean));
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
      t.set(r.method, Vec(std::vector<double>(r.values.begin(), r.values.end())));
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
    bars.push_back({"OURS, paper protocol", it->second.paper_afd});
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

// The studies' feature extractor: OUT/recognizer.safetensors when present, else trained on the
// followers of every real sequence (seed 1) and saved there.
absl::StatusOr<eval::Recognizer> StudyRecognizer(const std::string& out_dir,
                                                 const std::string& sizes, const EvalData& data,
                                                 ReportInput* report, std::ostream* out) {
  const std::string path = out_dir + "/recognizer.safetensors";
  eval::RecognizerConfig config;
  if (sizes == "tiny") {
    config.hidden = 4;
    config.feature_dim = 4;
    config.epochs = 3;
  }
  report->recognizer_note = absl::StrFormat(
      "Features: the recognizer's tanh feature layer (BiLSTM(%d) -> masked mean -> Dense(%d)), "
      "trained with seed 1 for %d epochs on the followers of every real sequence of the six "
      "classes (`recognizer.safetensors`); FID per class against all real followers of the "
      "class, the generated motion pooled over the folds' test sets.",
      config.hidden, config.feature_dim, config.epochs);
  if (fs::exists(path)) {
    auto ckpt = nn::ReadCheckpoint(path);
    if (!ckpt.ok()) return ckpt.status();
    return eval::Recognizer::FromCheckpoint(*ckpt);
  }
  *out << "training the recognizer for FID (" << config.epochs << " epochs)\n" << std::flush;
  std::vector<int> all(data.seqs.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  auto r = eval::Recognizer::Train(config, data.seqs, all);
  if (!r.ok()) return r.status();
  if (auto s = nn::WriteCheckpoint(path, r->ToCheckpoint(), nn::DType::kF32); !s.ok()) return s;
  return r;
}

absl::StatusOr<std::vector<int>> ParseList(const std::string& s) {
  std::vector<int> v;
  for (absl::string_view p : absl::StrSplit(s, ',', absl::SkipEmpty())) {
    int x = 0;
    if (!absl::SimpleAtoi(p, &x)) return absl::InvalidArgumentError(absl::StrCat("'", p, "'"));
    v.push_back(x);
  }
  return v;
}

}  // namespace

const std::vector<std::string>& ReproduceVariants() {
  static const auto* v = [] {
    auto* names = new std::vector<std::string>;
    for (const VariantInfo& i : Infos()) names->push_back(i.name);
    return names;
  }();
  return *v;
}

absl::StatusOr<gan::TrainConfig> VariantConfig(const gan::TrainConfig& base,
                                               const std::string& variant, int window,
                                               int lookahead) {
  const VariantInfo* info = FindInfo(variant);
  if (info == nullptr || !info->trains) {
    return absl::InvalidArgumentError("variant: '" + variant + "' does not train");
  }
  gan::TrainConfig c = base;
  if (variant == "online") {
    // As GeneratorConfig::Online: causal streams of twice the hidden size (E as offline),
    // local attention, zero initial decoder state.
    c.generator.causal = true;
    c.generator.stream_hidden = 2 * base.generator.stream_hidden;
    c.generator.window = window;
    c.generator.lookahead = lookahead;
    c.generator.init_decoder_from_encoder = false;
  } else if (variant == "no_d") {
    c.loss.use_discriminator = false;
  } else if (variant == "no_bone") {
    c.loss.use_bone = false;
  } else if (variant == "no_cont") {
    c.loss.use_continuity = false;
  } else if (variant == "no_fc") {
    c.generator.stream_dense = false;
  } else if (variant == "no_multihot") {
    c.generator.label = gan::LabelPlacement::kNone;
  } else if (variant == "men2022") {
    c.generator.label = gan::LabelPlacement::kNone;
    c.discriminator.binary_head = true;
  }
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

// What every run of one reproduce invocation shares.
struct RunSettings {
  std::string sbu_dir;
  gan::TrainConfig base;
  int epochs = 0, window = 0, lookahead = 0;
};

// One variant on one fold, in `dir`: the result written there earlier; else, for a variant that
// does not train, its evaluation; else its training (resumed from the newest checkpoint there)
// and then the evaluation under both protocols. Progress lines go to `progress`.
absl::StatusOr<RunResult> RunVariantOnFold(const RunSettings& rs, const std::string& variant,
                                           int fold, const std::string& dir, const EvalData& data,
                                           Progress* progress) {
  const VariantInfo* info = FindInfo(variant);
  const std::string name = absl::StrFormat("%s fold %d", variant, fold);
  std::error_code ec;
  absl::StatusOr<RunResult> result = absl::NotFoundError("");
  if (auto text = ReadFileToString(dir + "/result.json"); text.ok()) {
    auto j = Json::Parse(*text);
    if (!j.ok()) {
      return absl::InvalidArgumentError(dir + "/result.json: " + std::string(j.status().message()));
    }
    result = RunResult::FromJson(*j);
    if (!result.ok()) return result.status();
    if (info->trains) {
      progress->StartRun(name, rs.epochs);
      progress->EndRun();
    }
    progress->Line(absl::StrFormat("%-22s done before: mean test AFD %.3f (honest)", name,
                                   result->honest_mean));
  } else if (!info->trains) {
    RunResult r;
    r.variant = variant;
    r.fold = fold;
    absl::StatusOr<gan::Evaluation> ev;
    if (variant == "nn") {
      // The label is known to every method: the neighbour is searched within the class.
      const std::vector<int> nb =
          gan::NearestLeaders(data.seqs, data.split.train, data.split.test, true);
      std::vector<Frames> followers;
      for (size_t i = 0; i < nb.size(); ++i) {
        followers.push_back(
            gan::NeighbourFollower(data.seqs[nb[i]], data.seqs[data.split.test[i]].num_frames()));
      }
      ev = gan::AfdOfFollowers(rs.base, data.seqs, data.split.test, followers);
    } else {  // untrained
      auto t = gan::Trainer::Create(rs.base);
      if (!t.ok()) return t.status();
      ev = gan::EvaluateAfd(rs.base, (*t)->generator(), data.seqs, data.split.test);
    }
    if (!ev.ok()) return ev.status();
    SetHonest(*ev, &r);
    if (auto s = WriteFileAtomic(dir + "/result.json", r.ToJson().Dump(2) + "\n"); !s.ok()) {
      return s;
    }
    result = r;
    progress->Line(absl::StrFormat("%-22s mean test AFD %.3f", name, r.honest_mean));
  } else {
    auto config = VariantConfig(rs.base, variant, rs.window, rs.lookahead);
    if (!config.ok()) return config.status();
    if (auto s = WriteFileAtomic(dir + "/config.json", config->ToJson().Dump(2) + "\n"); !s.ok()) {
      return s;
    }
    std::vector<std::string> targv = {"--sbu", rs.sbu_dir, "--fold",   absl::StrCat(fold),
                                      "--out", dir,        "--config", dir + "/config.json"};
    const auto [resume_epoch, resume] = NewestCheckpoint(dir);
    if (!resume.empty()) {
      targv.push_back("--resume");
      targv.push_back(resume);
    } else {
      fs::remove(dir + "/log.jsonl", ec);  // a run that never reached a checkpoint restarts
      fs::remove(dir + "/best.safetensors", ec);
    }
    std::ofstream file(dir + "/train.out", std::ios::app);
    progress->StartRun(name, rs.epochs);
    TeeBuf tee(&file, progress, !resume.empty());
    std::ostream tee_out(&tee);
    std::ostringstream train_err;
    const int rc = RunTrainCommand(targv, tee_out, train_err);
    file << train_err.str();
    if (rc != 0) {
      progress->Line("");
      return absl::InternalError(absl::StrCat(
          name, ": train failed (exit ", rc, "): ", train_err.str(), "(log: ", dir, "/train.out)"));
    }
    progress->EndRun();
    result = EvaluateRun(variant, fold, dir, data);
    if (!result.ok()) return result.status();
    progress->Line(
        absl::StrFormat("%-22s %d epochs%s, %s: mean test AFD %.3f (honest, epoch %d), %.3f (paper "
                        "protocol)",
                        name, result->epochs, result->converged ? " (converged)" : "",
                        Duration(result->wall_seconds), result->honest_mean, result->honest_epoch,
                        Pool({*result}).paper_mean));
  }
  return result;
}

// Runs finished earlier in `out_dir` for folds or variants not asked for now (for example the
// ablations on fewer folds) join the report; each row names the folds it pools.
absl::Status AddEarlierRuns(const std::string& out_dir, const std::vector<std::string>& variants,
                            const std::vector<int>& folds, Progress* progress,
                            ReportInput* report) {
  for (const VariantInfo& info : Infos()) {
    for (int fold = 1; fold <= kSbuSubjects; ++fold) {
      if (std::find(variants.begin(), variants.end(), info.name) != variants.end() &&
          std::find(folds.begin(), folds.end(), fold) != folds.end()) {
        continue;
      }
      const std::string path =
          absl::StrFormat("%s/runs/%s/fold%d/result.json", out_dir, info.name, fold);
      auto text = ReadFileToString(path);
      if (!text.ok()) continue;
      auto j = Json::Parse(*text);
      if (!j.ok()) {
        return absl::InvalidArgumentError(path + ": " + std::string(j.status().message()));
      }
      auto r = RunResult::FromJson(*j);
      if (!r.ok()) return r.status();
      progress->Line(absl::StrFormat("%-22s from an earlier run: mean test AFD %.3f (honest)",
                                     absl::StrFormat("%s fold %d", info.name, fold),
                                     r->honest_mean));
      report->wall_seconds += r->wall_seconds;
      auto& runs = report->runs[info.name];
      runs.push_back(*std::move(r));
      std::sort(runs.begin(), runs.end(),
                [](const RunResult& a, const RunResult& b) { return a.fold < b.fold; });
    }
  }
  return absl::OkStatus();
}

// The studies beyond AFD, on the requested runs of the full model and the baselines: FID and
// recognition accuracy, the mix study, the embedding maps and the augmentation study.
// REQUIRES: models holds "full".
absl::Status RunStudies(const std::string& out_dir, const std::string& sizes,
                        const std::map<int, EvalData>& all_data,
                        const std::map<std::string, FoldModels>& models, Progress* progress,
                        ReportInput* report, std::ostream* out) {
  auto recognizer = StudyRecognizer(out_dir, sizes, all_data.begin()->second, report, out);
  if (!recognizer.ok()) return recognizer.status();
  for (const char* v : {"full", "online", "men2022"}) {
    if (!models.count(v)) continue;
    auto fid = ComputeFid(*recognizer, all_data, models.at(v));
    if (!fid.ok()) return fid.status();
    progress->Line(absl::StrFormat("%-22s FID (all classes) %.2f, recognition accuracy %.3f", v,
                                   fid->fid_all, fid->accuracy_all));
    report->fid[v] = *std::move(fid);
  }
  auto mix = RunMixStudy(*recognizer, all_data, models.at("full"), {0.5, 0.75, 1.0, 1.25, 1.5});
  if (!mix.ok()) return mix.status();
  progress->Line("interaction mix study done");
  report->mix = *std::move(mix);
  for (const char* v : {"full", "men2022"}) {
    if (!models.count(v)) continue;
    const auto& [fold, checkpoint] = *models.at(v).checkpoint.begin();
    auto map = EmbeddingTsne(all_data.at(fold), fold, checkpoint);
    if (!map.ok()) return map.status();
    progress->Line(absl::StrFormat("%-22s embedding class purity %.3f (t-SNE map %.3f)", v,
                                   map->purity_embedding, map->purity_map));
    report->maps[v] = *std::move(map);
  }
  ClassifierOptions co;
  if (sizes == "tiny") {
    co.hidden = 4;
    co.layers = 1;
    co.epochs = 2;
  }
  const auto& [fold, checkpoint] = *models.at("full").checkpoint.begin();
  auto aug = RunAugmentationStudy(all_data.at(fold), fold, checkpoint, co);
  if (!aug.ok()) return aug.status();
  progress->Line(
      absl::StrFormat("augmentation study: accuracy original %.3f, augmented %.3f, "
                      "augmented train on real test %.3f",
                      aug->original_all, aug->augmented_all, aug->augmented_on_real_all));
  report->augmentation = *std::move(aug);
  return absl::OkStatus();
}

// Strips of the full model's best, median and worst test sequence per class, pooled over its
// folds, written under out_dir/strips; the markdown that shows them.
absl::StatusOr<std::string> FullModelStrips(const std::string& out_dir, const FoldModels& full,
                                            const std::map<int, EvalData>& all_data,
                                            const std::vector<int>& class_ids,
                                            const std::vector<std::string>& class_names) {
  std::vector<Frames> leader_m, truth_m, pred_m;
  std::vector<EvaluatedSequence> evaluated;
  std::vector<std::pair<std::string, int>> ids;
  std::vector<double> afds;
  for (const auto& [fold, checkpoint] : full.checkpoint) {
    const EvalData& d = all_data.at(fold);
    auto g = serving::ReadGenerator(checkpoint);
    if (!g.ok()) return g.status();
    auto gen = gan::GenerateFollowers(g->config, g->params, d.seqs, d.split.test);
    if (!gen.ok()) return gen.status();
    std::vector<Frames> truth;
    for (int i : d.split.test) truth.push_back(d.seqs[i].follower_frames());
    const eval::PoseErrors pe = eval::ComputePoseErrors(*gen, truth, {}, {});
    for (size_t n = 0; n < d.split.test.size(); ++n) {
      const int i = d.split.test[n];
      leader_m.push_back(
          eval::SbuNormalizedRawToMetres(d.seqs[i].leader_frames(), d.transforms[i]));
      truth_m.push_back(eval::SbuNormalizedRawToMetres(truth[n], d.transforms[i]));
      pred_m.push_back(eval::SbuNormalizedRawToMetres((*gen)[n], d.transforms[i]));
      ids.emplace_back(d.seqs[i].id, d.seqs[i].class_id);
      afds.push_back(pe.afd[n]);
    }
  }
  for (size_t n = 0; n < ids.size(); ++n) {
    evaluated.push_back(
        {ids[n].first, ids[n].second, afds[n], &leader_m[n], &truth_m[n], &pred_m[n]});
  }
  const EvalData& any = all_data.begin()->second;
  auto strips =
      WriteAfdStrips(out_dir + "/strips", evaluated, class_ids, class_names, *any.seqs[0].skeleton);
  if (!strips.ok()) return strips.status();
  return absl::StrReplaceAll(strips->markdown, {{"](", "](strips/"}});
}

int RunReproduceCommand(const std::vector<std::string>& argv, std::ostream& out,
                        std::ostream& err) {
  auto cl =
      ParseCommandLine(argv,
                       {"sbu", "out", "folds", "variants", "epochs", "validate-every", "patience",
                        "sizes", "config", "window", "lookahead", "threads", "commit"},
                       {"no-report", "no-studies", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  if (!args->Has("sbu") || !args->Has("out")) {
    err << "error: --sbu and --out are required\n" << kUsage;
    return 2;
  }
  auto folds = ParseList(args->Get("folds", "1,2,3,4,5,6,7"));
  if (!folds.ok() || folds->empty()) {
    err << "error: --folds: a comma-separated list of subjects 1..7\n";
    return 2;
  }
  for (int f : *folds) {
    if (f < 1 || f > 7) {
      err << "error: --folds: " << f << " is not a subject 1..7\n";
      return 2;
    }
  }
  std::vector<std::string> variants = ReproduceVariants();
  if (args->Has("variants")) {
    variants = absl::StrSplit(args->Get("variants"), ',', absl::SkipEmpty());
    for (const std::string& v : variants) {
      if (FindInfo(v) == nullptr) {
        err << "error: --variants: unknown variant '" << v << "'\n" << kUsage;
        return 2;
      }
    }
  }
  auto epochs = args->GetInt("epochs", 300);
  auto every = args->GetInt("validate-every", 10);
  auto patience = args->GetInt("patience", 0);
  auto window = args->GetInt("window", 8);
  auto lookahead = args->GetInt("lookahead", 0);
  auto threads = args->GetInt("threads", 1);
  for (const auto& [name, v] :
       {std::pair{"epochs", &epochs}, std::pair{"validate-every", &every},
        std::pair{"patience", &patience}, std::pair{"window", &window},
        std::pair{"lookahead", &lookahead}, std::pair{"threads", &threads}}) {
    if (!v->ok() || **v < 0) {
      err << "error: --" << name << " must be a non-negative integer\n";
      return 2;
    }
  }
  if (*epochs < 1 || *every < 1) {
    err << "error: --epochs and --validate-every must be at least 1\n";
    return 2;
  }
  const std::string sizes = args->Get("sizes", "reference");
  if (sizes != "reference" && sizes != "tiny") {
    err << "error: --sizes: reference or tiny\n";
    return 2;
  }
  auto base = TrainConfigFromArgs(*args, /*synthetic=*/false);
  if (!base.ok()) return Fail(err, base.status());
  if (sizes == "tiny") {
    base->generator.stream_hidden = 4;
    base->generator.stream_dense_extra = 4;
    base->discriminator.hidden = 4;
    base->discriminator.layers = 1;
  }
  base->epochs = *epochs;
  base->validate_every = *every;
  base->checkpoint_every = *every;  // the paper protocol's candidates
  base->patience = *patience;
  base->threads = *threads;
  std::vector<std::string> class_names;
  for (int id : base->class_ids) {
    class_names.push_back(id >= 1 && id <= 8 ? SbuClassNames()[id - 1] : absl::StrCat(id));
  }
  if (class_names.size() != kNumClasses) {
    return Fail(err, absl::InvalidArgumentError("reproduce needs the paper's six SBU classes"));
  }
  const std::string out_dir = args->Get("out");
  std::error_code ec;
  fs::create_directories(out_dir + "/runs", ec);
  if (ec) return Fail(err, absl::InternalError("cannot create " + out_dir + ": " + ec.message()));

  int trained_runs = 0;
  for (const std::string& v : variants) trained_runs += FindInfo(v)->trains;
  Progress progress(&out, static_cast<int64_t>(trained_runs) * folds->size() * *epochs,
                    &out == &std::cout && isatty(STDOUT_FILENO));
  ReportInput report;
  report.class_names = class_names;
  report.command = "mixmatch-train reproduce " + absl::StrJoin(argv, " ");
  report.commit = args->Get("commit");
  report.epochs = *epochs;
  report.validate_every = *every;
  report.patience = *patience;
  report.sizes = sizes;

  RunSettings settings;
  settings.sbu_dir = args->Get("sbu");
  settings.base = *base;
  settings.epochs = *epochs;
  settings.window = *window;
  settings.lookahead = *lookahead;
  std::map<int, EvalData> all_data;          // fold -> data
  std::map<std::string, FoldModels> models;  // trained variant -> honest checkpoints
  for (int fold : *folds) {
    auto data = LoadEvalData(args->Get("sbu"), false, fold, base->class_ids);
    if (!data.ok()) return Fail(err, data.status());
    for (const std::string& variant : variants) {
      const VariantInfo* info = FindInfo(variant);
      const std::string dir = absl::StrFormat("%s/runs/%s/fold%d", out_dir, variant, fold);
      fs::create_directories(dir, ec);
      if (ec) return Fail(err, absl::InternalError("cannot create " + dir + ": " + ec.message()));
      auto result = RunVariantOnFold(settings, variant, fold, dir, *data, &progress);
      if (!result.ok()) return Fail(err, result.status());
      report.wall_seconds += result->wall_seconds;
      if (info->trains) {
        models[variant].checkpoint[fold] = dir + "/" + result->honest_checkpoint;
      }
      report.runs[variant].push_back(*std::move(result));
    }
    all_data.emplace(fold, *std::move(data));
  }
  if (args->Has("no-report")) return 0;
  // The studies use the requested runs only.
  if (auto s = AddEarlierRuns(out_dir, variants, *folds, &progress, &report); !s.ok()) {
    return Fail(err, s);
  }
  if (!args->Has("no-studies") && models.count("full")) {
    if (auto s = RunStudies(out_dir, sizes, all_data, models, &progress, &report, &out); !s.ok()) {
      return Fail(err, s);
    }
  }
  if (models.count("full") > 0) {
    auto strips =
        FullModelStrips(out_dir, models["full"], all_data, base->class_ids, report.class_names);
    if (!strips.ok()) return Fail(err, strips.status());
    report.strips = *std::move(strips);
  }
  if (auto s = WriteOutputs(out_dir, report); !s.ok()) return Fail(err, s);
  out << "wrote " << out_dir << "/report.md, results.json, afd_per_class.svg, ablations.svg, "
      << "curves.svg\n";
  return 0;
}

}  // namespace mixmatch::tools
