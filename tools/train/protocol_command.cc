#include "tools/train/protocol_command.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>
#include <set>
#include <tuple>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/eval/paper_tables.h"
#include "model/eval/svg_chart.h"
#include "model/gan/generator_config.h"
#include "model/gan/nearest_neighbour.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"
#include "tools/train/protocol_studies.h"
#include "tools/train/reproduce_command.h"
#include "tools/train/reproduce_report.h"
#include "tools/train/train_command.h"
#include "tools/train/train_runs.h"

namespace mixmatch::tools {
namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

constexpr char kUsage[] =
    "usage: mixmatch-train protocol --sbu DIR --out DIR [--variants full,online] [--folds 1,...]\n"
    "         [--seeds 1,2,3] [--epochs N] [--inner-epochs N] [--inner I] [--inner-every E]\n"
    "         [--grid G] [--ema-decay D] [--window W] [--config FILE] [--sizes reference|tiny]\n"
    "         [--commit TEXT] [--no-train] [--studies]\n"
    "defaults: both variants, folds 1-7, seeds 1,2,3, 100 epochs per final run, 2 inner folds\n"
    "          of --epochs epochs (--inner-epochs: fewer, which caps the budget) scored every\n"
    "          5, budgets on a grid of 10 epochs, the offline model in metres with the robust\n"
    "          heading and exact bones, generator weight average 0.99 (0 = off), the online\n"
    "          variant's attention window 8 encoder steps (--window), reference sizes\n";

Json IntVec(const std::vector<int>& v) {
  Json a = Json::Array();
  for (int x : v) a.push_back(x);
  return a;
}

// Which weights of a run are scored: the generator the training reports (the weight average
// with ema_decay > 0) or, beside an average, the trained weights. `log_key` is their record in
// log.jsonl; only the reported generator is in the checkpoints.
struct Reading {
  std::string suffix;   // of the variant's key in the report: "" or "-trained"
  std::string log_key;  // "validation_afd" or "validation_afd_trained"
  bool in_checkpoints;
};

std::vector<Reading> ReadingsOf(const gan::TrainConfig& config) {
  std::vector<Reading> r = {{"", "validation_afd", true}};
  if (config.ema_decay > 0) r.push_back({"-trained", "validation_afd_trained", false});
  return r;
}

// A run's log.jsonl: per reading and scored epoch the class AFDs of its validation (or test)
// subject (the last record of an epoch wins: a resumed run repeats epochs), and whether the run
// finished.
struct RunLog {
  std::map<std::string, std::map<int, std::vector<double>>> scores;  // log key -> epoch -> AFD
  bool finished = false;
  double wall_seconds = 0;
};

RunLog ReadRunLog(const std::string& path, const std::vector<std::string>& class_names) {
  RunLog log;
  auto text = ReadFileToString(path);
  if (!text.ok()) return log;
  std::map<int, double> seconds;
  for (absl::string_view line : absl::StrSplit(*text, '\n', absl::SkipEmpty())) {
    auto j = Json::Parse(line);
    if (!j.ok()) continue;
    const int epoch = static_cast<int>(NumOr(j->find("epoch"), 0));
    for (const char* key : {"validation_afd", "validation_afd_trained"}) {
      if (const Json* v = j->find(key); v != nullptr && v->is_object()) {
        std::vector<double> afd;
        for (const std::string& c : class_names) afd.push_back(NumOr(v->find(c), kNaN));
        log.scores[key][epoch] = std::move(afd);
      }
    }
    if (j->find("d_loss") != nullptr) seconds[epoch] = NumOr(j->find("seconds"), kNaN);
    if (j->find("wall_seconds") != nullptr) log.finished = true;  // a session's final record
  }
  for (const auto& [e, s] : seconds) log.wall_seconds += std::isfinite(s) ? s : 0;
  return log;
}

// Test AFD per class of a set of sequences.
struct ClassAfd {
  std::vector<double> afd;
  std::vector<int> count;
  double mean = kNaN;
  Json ToJson() const {
    Json j = Json::Object();
    j.set("afd", NumberArray(afd));
    j.set("count", IntVec(count));
    j.set("mean", NumberOrNull(mean));
    return j;
  }
  static ClassAfd FromJson(const Json* j) {
    ClassAfd c;
    if (j == nullptr) return c;
    c.afd = VecFrom(j->find("afd"));
    for (double x : VecFrom(j->find("count"))) c.count.push_back(std::isfinite(x) ? int(x) : 0);
    c.mean = NumOr(j->find("mean"), kNaN);
    return c;
  }
  bool valid() const { return afd.size() == kNumClasses && count.size() == kNumClasses; }
};

ClassAfd FromEvaluation(const gan::Evaluation& e) { return {e.afd, e.count, e.mean_afd}; }

// One final run (a fold, a seed) under both protocols.
struct FinalRun {
  int fold = 0, seed = 0, budget = 0, epochs = 0;
  ClassAfd honest, honest_clean;  // the budget's checkpoint; without the flagged sequences
  int selected_epoch = 0;         // test-selected
  std::vector<double> selected;   // per class at that epoch (counts: honest.count)
  double selected_mean = kNaN;
  double wall_seconds = 0;

  Json ToJson() const {
    Json j = Json::Object();
    j.set("fold", fold);
    j.set("seed", seed);
    j.set("epochs", epochs);
    j.set("wall_seconds", wall_seconds);
    Json h = honest.ToJson();
    h.set("protocol",
          "honest: the checkpoint of the epoch budget chosen by inner cross-validation on the "
          "training subjects; the test subject scored once");
    h.set("epoch", budget);
    j.set("honest", std::move(h));
    j.set("honest_without_flagged", honest_clean.ToJson());
    Json s = Json::Object();
    s.set("protocol",
          "test-selected: the single epoch with the lowest mean test AFD (selected on the test "
          "data, the reference code's rule)");
    s.set("epoch", selected_epoch);
    s.set("afd", NumberArray(selected));
    s.set("mean", NumberOrNull(selected_mean));
    j.set("test_selected", std::move(s));
    return j;
  }
  static absl::StatusOr<FinalRun> FromJson(const Json& j) {
    FinalRun r;
    r.fold = static_cast<int>(NumOr(j.find("fold"), 0));
    r.seed = static_cast<int>(NumOr(j.find("seed"), 0));
    r.epochs = static_cast<int>(NumOr(j.find("epochs"), 0));
    r.wall_seconds = NumOr(j.find("wall_seconds"), 0);
    const Json* h = j.find("honest");
    const Json* s = j.find("test_selected");
    if (h == nullptr || s == nullptr) {
      return absl::InvalidArgumentError("result.json: missing honest or test_selected");
    }
    r.honest = ClassAfd::FromJson(h);
    r.budget = static_cast<int>(NumOr(h->find("epoch"), 0));
    r.honest_clean = ClassAfd::FromJson(j.find("honest_without_flagged"));
    r.selected_epoch = static_cast<int>(NumOr(s->find("epoch"), 0));
    r.selected = VecFrom(s->find("afd"));
    r.selected_mean = NumOr(s->find("mean"), kNaN);
    if (!r.honest.valid() || !r.honest_clean.valid() || r.selected.size() != kNumClasses) {
      return absl::InvalidArgumentError("result.json: every protocol needs six classes");
    }
    return r;
  }
};

struct FoldResult {
  int fold = 0;
  int budget = 0;  // 0: the inner cross-validation is not complete
  std::vector<int> inner_subjects;
  std::vector<std::map<int, double>> inner_curves;  // epoch -> mean validation AFD
  std::vector<FinalRun> runs;                       // by seed
  ClassAfd nn, nn_clean;
  // The seeds' honest checkpoints as one model, their followers averaged frame by frame (only
  // when every seed asked for has finished; afd empty otherwise).
  ClassAfd ensemble, ensemble_clean;
  int test_sequences = 0;
};

struct Settings {
  std::string sbu, out;
  std::vector<int> folds, seeds;
  // epochs: of a final run (the test-selected protocol scans them all); inner_epochs: of an
  // inner run, so the honest budget is at most inner_epochs (<= epochs).
  int epochs = 100, inner_epochs = 100, inner = 2, inner_every = 5, grid = 10;
  double ema_decay = 0.99;
  double lr_halflife_epochs = 0;       // the training config's learning-rate schedule (0: constant)
  std::string units, heading, origin;  // the training config's geometry
  double origin_lag_frames = 0;
  // The online variant's local attention window; default the shipped models'.
  int window = gan::GeneratorConfig::Online().window;
  bool train = true;
  std::vector<std::string> class_names;
};

// A run's directory: OUT/runs/VARIANT/foldK/KIND (KIND: innerV or seedS).
std::string RunDir(const Settings& st, const std::string& variant, int fold,
                   const std::string& kind) {
  return absl::StrFormat("%s/runs/%s/fold%d/%s", st.out, variant, fold, kind);
}

// Writes config (with the run's seed, validation cadence and checkpoints) and trains in dir.
absl::Status TrainRun(gan::TrainConfig config, int epochs, int seed, int validate_every,
                      int checkpoint_every, const std::string& sbu, const std::string& dir,
                      std::vector<std::string> split_args, const std::string& name,
                      Progress* progress) {
  config.epochs = epochs;
  config.seed = seed;
  config.validate_every = validate_every;
  config.checkpoint_every = checkpoint_every;
  config.patience = 0;
  if (auto s = WriteFileAtomic(dir + "/config.json", config.ToJson().Dump(2) + "\n"); !s.ok()) {
    return s;
  }
  std::vector<std::string> argv = {"--sbu", sbu, "--out", dir, "--config", dir + "/config.json"};
  argv.insert(argv.end(), split_args.begin(), split_args.end());
  return TrainInDir(dir, std::move(argv), name, epochs, progress);
}

// The checkpoint of epoch `epoch` in a finished run directory.
std::string CheckpointAt(const std::string& dir, int epoch, int last_epoch) {
  const std::string ckpt = absl::StrFormat("%s/ckpt-%06d.safetensors", dir, epoch);
  if (fs::exists(ckpt)) return ckpt;
  return epoch == last_epoch ? dir + "/last.safetensors" : "";
}

// The inner cross-validation of one fold: per reading its validation curves and the budget
// (frs[r] for readings[r], their fold set).
absl::Status InnerCrossValidation(const Settings& st, const std::string& variant,
                                  const gan::TrainConfig& config,
                                  const std::vector<Reading>& readings,
                                  std::vector<FoldResult>* frs, Progress* progress) {
  const int fold = frs->front().fold;
  for (int i = 1; i <= st.inner; ++i) {
    const int v = (fold + i - 1) % kSbuSubjects + 1;
    for (FoldResult& fr : *frs) fr.inner_subjects.push_back(v);
    const std::string dir = RunDir(st, variant, fold, absl::StrCat("inner", v));
    const std::string name = absl::StrFormat("%s fold %d inner %d", variant, fold, v);
    RunLog log = ReadRunLog(dir + "/log.jsonl", st.class_names);
    if (!log.finished && st.train) {
      std::error_code ec;
      fs::create_directories(dir, ec);
      if (ec) return absl::InternalError("cannot create " + dir + ": " + ec.message());
      if (auto s = TrainRun(config, st.inner_epochs, st.seeds.front(), st.inner_every,
                            st.inner_epochs, st.sbu, dir,
                            {"--fold", absl::StrCat(fold), "--validation-subject", absl::StrCat(v)},
                            name, progress);
          !s.ok()) {
        return s;
      }
      log = ReadRunLog(dir + "/log.jsonl", st.class_names);
    } else if (log.finished) {
      progress->StartRun(name, st.inner_epochs);
      progress->EndRun();
    }
    if (!log.finished) continue;
    // A finished inner run is read from its log alone: its checkpoints (some 120 MB per run)
    // go.
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (e.path().extension() == ".safetensors") fs::remove(e.path(), ec);
    }
    for (size_t r = 0; r < readings.size(); ++r) {
      std::map<int, double> curve;
      for (const auto& [e, afd] : log.scores[readings[r].log_key]) curve[e] = MeanOfClasses(afd);
      (*frs)[r].inner_curves.push_back(std::move(curve));
    }
  }
  for (size_t r = 0; r < readings.size(); ++r) {
    FoldResult& fr = (*frs)[r];
    if (static_cast<int>(fr.inner_curves.size()) != st.inner) continue;
    fr.budget = ChooseBudget(fr.inner_curves, st.grid);
    if (fr.budget == 0) {
      return absl::FailedPreconditionError(
          absl::StrFormat("%s%s fold %d: the inner runs scored no epoch on the grid of %d", variant,
                          readings[r].suffix, fold, st.grid));
    }
    progress->Line(absl::StrFormat(
        "%s%s fold %d: epoch budget %d (inner cross-validation on subjects %s)", variant,
        readings[r].suffix, fold, fr.budget, absl::StrJoin(fr.inner_subjects, ",")));
  }
  return absl::OkStatus();
}

// The reading's result file in a final run's directory.
std::string ResultPath(const std::string& dir, const Reading& reading) {
  return dir + "/result" + reading.suffix + ".json";
}

// One final run, one reading: trained (unless done or --no-train), then evaluated under both
// protocols once the fold's budget is known. nullopt while unfinished.
absl::StatusOr<std::optional<FinalRun>> FinalRunOf(
    const Settings& st, const std::string& variant, const gan::TrainConfig& config,
    const Reading& reading, const ModelData& geo, const Split& split,
    const std::vector<int>& test_clean, const FoldResult& fr, int seed, Progress* progress) {
  const std::string dir = RunDir(st, variant, fr.fold, absl::StrCat("seed", seed));
  const std::string name =
      absl::StrFormat("%s%s fold %d seed %d", variant, reading.suffix, fr.fold, seed);
  if (auto text = ReadFileToString(ResultPath(dir, reading)); text.ok()) {
    auto j = Json::Parse(*text);
    if (!j.ok()) {
      return absl::InvalidArgumentError(ResultPath(dir, reading) + ": " +
                                        std::string(j.status().message()));
    }
    auto r = FinalRun::FromJson(*j);
    if (!r.ok()) return absl::InvalidArgumentError(dir + "/" + std::string(r.status().message()));
    if (reading.in_checkpoints) {
      progress->StartRun(name, st.epochs);
      progress->EndRun();
    }
    return std::optional<FinalRun>(*std::move(r));
  }
  RunLog log = ReadRunLog(dir + "/log.jsonl", st.class_names);
  if (!log.finished && st.train) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) return absl::InternalError("cannot create " + dir + ": " + ec.message());
    if (auto s = TrainRun(config, st.epochs, seed, 1, st.grid, st.sbu, dir,
                          {"--holdout", absl::StrCat(fr.fold)}, name, progress);
        !s.ok()) {
      return s;
    }
    log = ReadRunLog(dir + "/log.jsonl", st.class_names);
  }
  if (!log.finished || fr.budget == 0) return std::optional<FinalRun>();
  const std::map<int, std::vector<double>>& scores = log.scores[reading.log_key];
  FinalRun r;
  r.fold = fr.fold;
  r.seed = seed;
  r.budget = fr.budget;
  r.epochs = scores.empty() ? 0 : scores.rbegin()->first;
  r.wall_seconds = log.wall_seconds;
  std::string honest;
  if (reading.in_checkpoints) {
    honest = CheckpointAt(dir, fr.budget, r.epochs);
    if (honest.empty()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s: no checkpoint of epoch %d (the budget); was it trained with --grid %d?", dir,
          fr.budget, st.grid));
    }
    auto g = serving::ReadGenerator(honest);
    if (!g.ok()) return g.status();
    auto all = PaperAfd(g->config, g->params, geo, split.test);
    if (!all.ok()) return all.status();
    auto clean = PaperAfd(g->config, g->params, geo, test_clean);
    if (!clean.ok()) return clean.status();
    r.honest = FromEvaluation(*all);
    r.honest_clean = FromEvaluation(*clean);
  } else {  // the run scored these weights on the test subject at the budget epoch too
    auto it = scores.find(fr.budget);
    if (it == scores.end()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s/log.jsonl: no %s at epoch %d (the budget)", dir, reading.log_key, fr.budget));
    }
    r.honest.afd = it->second;
    r.honest.count.assign(kNumClasses, 0);
    for (int i : split.test) {
      if (const int k = config.LabelIndex(geo.seqs[i].class_id); k >= 0) ++r.honest.count[k];
    }
    r.honest.mean = MeanOfClasses(r.honest.afd);
    r.honest_clean = {std::vector<double>(kNumClasses, kNaN), std::vector<int>(kNumClasses, 0),
                      kNaN};
  }
  r.selected_mean = std::numeric_limits<double>::infinity();
  for (const auto& [e, afd] : scores) {
    const double m = MeanOfClasses(afd);
    if (m < r.selected_mean) {
      r.selected_mean = m;
      r.selected_epoch = e;
      r.selected = afd;
    }
  }
  if (r.selected.size() != kNumClasses) {
    return absl::FailedPreconditionError(dir + "/log.jsonl: no scored epoch");
  }
  const std::string text = r.ToJson().Dump(2) + "\n";
  if (auto s = WriteFileAtomic(ResultPath(dir, reading), text); !s.ok()) return s;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string f = e.path().string();
    if (reading.in_checkpoints && e.path().filename().string().rfind("ckpt-", 0) == 0 &&
        f != honest) {
      fs::remove(f, ec);
    }
  }
  progress->Line(absl::StrFormat("%-32s honest %.3f (epoch %d), test-selected %.3f (epoch %d)",
                                 name, r.honest.mean, r.budget, r.selected_mean, r.selected_epoch));
  // What a rerun reads back (JSON keeps 9 significant digits): the same report either way.
  auto j = Json::Parse(text);
  if (!j.ok()) return j.status();
  auto back = FinalRun::FromJson(*j);
  if (!back.ok()) return back.status();
  return std::optional<FinalRun>(*std::move(back));
}

// The ensemble of a fold's final runs: each seed's honest checkpoint generates the test
// followers, and the pose of every frame is the mean over the seeds. Nothing in it is chosen on
// the test subject (the budget is the inner cross-validation's, the seeds are fixed in advance).
absl::Status ScoreEnsemble(const Settings& st, const std::string& variant, const ModelData& geo,
                           const Split& split, const std::vector<int>& test_clean, FoldResult* fr) {
  if (fr->runs.size() != st.seeds.size() || st.seeds.size() < 2) return absl::OkStatus();
  std::vector<Frames> mean;
  gan::TrainConfig config;
  for (const FinalRun& r : fr->runs) {
    const std::string dir = RunDir(st, variant, fr->fold, absl::StrCat("seed", r.seed));
    const std::string path = CheckpointAt(dir, r.budget, r.epochs);
    if (path.empty()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s: no checkpoint of epoch %d (the budget) for the ensemble", dir, r.budget));
    }
    auto g = serving::ReadGenerator(path);
    if (!g.ok()) return g.status();
    auto followers = gan::GenerateFollowers(g->config, g->params, geo.seqs, split.test);
    if (!followers.ok()) return followers.status();
    config = g->config;
    if (mean.empty()) {
      mean = *std::move(followers);
    } else {
      for (size_t i = 0; i < mean.size(); ++i) mean[i] += (*followers)[i];
    }
  }
  for (Frames& f : mean) f /= static_cast<float>(fr->runs.size());
  fr->ensemble = FromEvaluation(PaperAfdOfFollowers(config, geo, split.test, mean));
  std::vector<Frames> clean;
  for (int i : test_clean) {
    const auto at = std::find(split.test.begin(), split.test.end(), i) - split.test.begin();
    clean.push_back(mean[at]);
  }
  fr->ensemble_clean = FromEvaluation(PaperAfdOfFollowers(config, geo, test_clean, clean));
  return absl::OkStatus();
}

// ------------------------------------------------------------------------------------------
// Aggregation over folds and seeds.

// Per class: the folds' test sequences together (pooled) or the mean of the folds' class AFDs.
std::vector<double> Combine(const std::vector<std::vector<double>>& afd,
                            const std::vector<std::vector<int>>& count, bool pooled) {
  std::vector<double> out(kNumClasses, kNaN);
  for (int k = 0; k < kNumClasses; ++k) {
    double sum = 0, n = 0;
    for (size_t f = 0; f < afd.size(); ++f) {
      if (count[f][k] == 0 || !std::isfinite(afd[f][k])) continue;
      sum += pooled ? afd[f][k] * count[f][k] : afd[f][k];
      n += pooled ? count[f][k] : 1;
    }
    if (n > 0) out[k] = sum / n;
  }
  return out;
}

// A protocol's figures over seeds: per class and for the mean, mean +- 95% CI.
struct Summary {
  std::vector<MeanCi> afd;  // per class
  MeanCi mean;
  std::vector<int> seeds;  // those with every fold
  size_t asked = 0;        // seeds asked for
};

enum class Which { kHonest, kHonestClean, kSelected };

// The seeds whose runs are all present, each combined over the folds, summarised over seeds.
Summary Summarize(const std::vector<FoldResult>& folds, const std::vector<int>& seeds, Which w,
                  bool pooled) {
  Summary s;
  s.asked = seeds.size();
  std::vector<std::vector<double>> per_class(kNumClasses);
  std::vector<double> means;
  for (int seed : seeds) {
    std::vector<std::vector<double>> afd;
    std::vector<std::vector<int>> count;
    for (const FoldResult& fr : folds) {
      for (const FinalRun& r : fr.runs) {
        if (r.seed != seed) continue;
        afd.push_back(w == Which::kHonest        ? r.honest.afd
                      : w == Which::kHonestClean ? r.honest_clean.afd
                                                 : r.selected);
        count.push_back(w == Which::kHonestClean ? r.honest_clean.count : r.honest.count);
      }
    }
    if (afd.size() != folds.size() || afd.empty()) continue;
    const std::vector<double> c = Combine(afd, count, pooled);
    for (int k = 0; k < kNumClasses; ++k) per_class[k].push_back(c[k]);
    means.push_back(MeanOfClasses(c));
    s.seeds.push_back(seed);
  }
  for (int k = 0; k < kNumClasses; ++k) s.afd.push_back(MeanWithCi(per_class[k]));
  s.mean = MeanWithCi(means);
  return s;
}

// A per-fold figure (the nearest neighbour, the ensemble) over the folds; afd empty unless every
// fold has it.
ClassAfd CombineFolds(const std::vector<FoldResult>& folds, ClassAfd FoldResult::*field,
                      bool pooled) {
  std::vector<std::vector<double>> afd;
  std::vector<std::vector<int>> count;
  for (const FoldResult& fr : folds) {
    if (!(fr.*field).valid()) return {};
    afd.push_back((fr.*field).afd);
    count.push_back((fr.*field).count);
  }
  ClassAfd c;
  c.afd = Combine(afd, count, pooled);
  c.count.assign(kNumClasses, 0);
  for (const auto& n : count) {
    for (int k = 0; k < kNumClasses; ++k) c.count[k] += n[k];
  }
  c.mean = MeanOfClasses(c.afd);
  return c;
}

ClassAfd CombineNn(const std::vector<FoldResult>& folds, bool clean, bool pooled) {
  return CombineFolds(folds, clean ? &FoldResult::nn_clean : &FoldResult::nn, pooled);
}

ClassAfd CombineEnsemble(const std::vector<FoldResult>& folds, bool clean, bool pooled) {
  return CombineFolds(folds, clean ? &FoldResult::ensemble_clean : &FoldResult::ensemble, pooled);
}

Json SummaryJson(const Summary& s) {
  Json j = Json::Object();
  Json a = Json::Array();
  for (const MeanCi& m : s.afd) a.push_back(MeanCiJson(m));
  j.set("afd", std::move(a));
  j.set("mean", MeanCiJson(s.mean));
  j.set("seeds", IntVec(s.seeds));
  return j;
}

std::string Cell(const MeanCi& m) {
  if (!std::isfinite(m.mean)) return "-";
  if (!std::isfinite(m.half_width)) return absl::StrFormat("%.3f", m.mean);
  return absl::StrFormat("%.3f ± %.3f", m.mean, m.half_width);
}

std::string Header(const std::vector<std::string>& names, const std::string& first) {
  std::string s = "| " + first + " |";
  for (const std::string& n : names) s += " " + n + " |";
  s += " mean |\n|---|";
  for (size_t i = 0; i <= names.size(); ++i) s += "---|";
  return s + "\n";
}

// A row of a protocol's figures; the label names the seeds when not every seed asked for has
// all its folds (a run still going).
std::string Row(const std::string& label, const Summary& s) {
  std::string r = "| " + label;
  if (s.seeds.size() < s.asked) r += " (seeds " + absl::StrJoin(s.seeds, ",") + ")";
  r += " |";
  for (const MeanCi& m : s.afd) r += " " + Cell(m) + " |";
  return r + " " + Cell(s.mean) + " |\n";
}

std::string Row(const std::string& label, const std::vector<double>& v, double mean) {
  std::string r = "| " + label + " |";
  for (double x : v) r += std::isfinite(x) ? absl::StrFormat(" %.3f |", x) : " - |";
  return r + (std::isfinite(mean) ? absl::StrFormat(" %.3f |\n", mean) : " - |\n");
}

std::vector<double> Means(const Summary& s) {
  std::vector<double> v;
  for (const MeanCi& m : s.afd) v.push_back(m.mean);
  return v;
}

// The report's name of a variant key: "full", "online", with "-trained" for the trained weights
// beside a weight average.
std::string VariantLabel(const std::string& key) {
  const bool trained = absl::EndsWith(key, "-trained");
  const std::string v = trained ? key.substr(0, key.size() - 8) : key;
  return std::string(v == "full" ? "OURS (offline)" : "online (server)") +
         (trained ? ", no weight average" : "");
}

struct ProtocolReport {
  std::string command, commit;
  Settings st;
  std::map<std::string, std::vector<FoldResult>> folds;      // variant -> per fold
  std::vector<std::pair<std::string, std::string>> flagged;  // id, why
  std::vector<ProtocolStudy> studies;                        // --studies
  double wall_seconds = 0;
};

std::string ReportMarkdown(const ProtocolReport& rp) {
  const Settings& st = rp.st;
  const auto& names = st.class_names;
  const eval::paper::Row* ours = eval::paper::FindRow(eval::paper::Table1Afd(), "OURS");
  const eval::paper::Row* paper_nn = eval::paper::FindRow(eval::paper::Table1Afd(), "NN");
  std::vector<double> paper(ours->values.begin(), ours->values.end());
  std::string s =
      "# Test AFD on SBU: an honest protocol and the reference's, seeds with 95% CI\n\n";
  absl::StrAppendFormat(&s, "Command: `%s`\n\nCommit: %s\n\n", rp.command,
                        rp.commit.empty() ? "(not given)" : rp.commit);
  absl::StrAppendFormat(
      &s,
      "Setting: leave-one-subject-out folds %s, seeds %s, %d epochs per final run, the epoch "
      "budget chosen on a grid of %d epochs by %d-fold inner cross-validation inside the "
      "training subjects (%d epochs per inner run, scored every %d epochs), generator weight "
      "average %s; the epochs of the final runs took %s of wall time in all (the inner runs and "
      "the test scoring not counted).\n\n",
      absl::StrJoin(st.folds, ","), absl::StrJoin(st.seeds, ","), st.epochs, st.grid, st.inner,
      st.inner_epochs, st.inner_every,
      st.ema_decay > 0 ? absl::StrFormat("ema_decay %.4g (the reported model; the trained "
                                         "weights of the same runs are read beside it)",
                                         st.ema_decay)
                       : std::string("off"),
      Duration(rp.wall_seconds));
  absl::StrAppendFormat(
      &s, "Geometry: units %s, heading %s%s%s.", st.units, st.heading,
      st.origin == "follower_start"
          ? ", origin at the follower's start (the leader's root moved by the follower's start "
            "offset: the model is given the distance too)"
          : "",
      st.origin_lag_frames > 0
          ? absl::StrFormat(", the origin lagging behind the leader (time constant %g frames: "
                            "the model sees the leader's steps)",
                            st.origin_lag_frames)
          : "");
  if (const int shipped = gan::GeneratorConfig::Online().window; st.window != shipped) {
    absl::StrAppendFormat(&s,
                          " The online variant attends over the last %d encoder steps (the "
                          "shipped models: %d).",
                          st.window, shipped);
  }
  if (st.heading == "axis") {
    s += " **Given the follower's start position**: the model's frame faces the follower's root "
         "at frame 0, taken from the recorded test follower (its motion is not given). The "
         "paper's model does not get this input, so its figures are not the same task's. The "
         "server streams such a model when the client sends that position "
         "(SessionConfig.follower_start; models/sbu-online/3 on).";
  }
  s += "\n\n## Protocols\n\n";
  absl::StrAppendFormat(
      &s,
      "- **honest**: for test subject K, the inner cross-validation trains on the sequences "
      "without K and without one more training subject V, scores V, and repeats for the "
      "inner subjects; the epoch budget is the grid epoch with the lowest mean over those "
      "curves. The model is then trained on **every** sequence without K (nothing carved out) "
      "and its checkpoint at the budget is scored on K once. The training run also scores K "
      "after every epoch, but nothing in it depends on those scores (no early stopping, %s).\n",
      st.lr_halflife_epochs > 0
          ? absl::StrFormat("a learning rate fixed in advance: halved every %g epochs",
                            st.lr_halflife_epochs)
          : std::string("a constant learning rate"));
  absl::StrAppendFormat(
      &s,
      "- **test-selected** (the reference code's rule; it selects on the test data, for "
      "comparison with the paper only): the same run's single epoch with the lowest mean test "
      "AFD, per class the values at that epoch. The reference does this over 2000 epochs; here "
      "over the %d epochs of the run.\n",
      st.epochs);
  s += "- **ensemble**: the honest checkpoints of a fold's seeds as one model, the pose of "
       "every frame averaged over them (nothing chosen on the test subject; it costs one "
       "generator per seed at inference).\n";
  s += "- **mean**: everywhere (tables, early stopping, results.json) the mean of the six "
       "class AFDs. **pooled**: a class's AFD over the test sequences of all folds together; "
       "**mean over folds**: the folds' class AFDs averaged. **95% CI**: over the seeds, "
       "mean ± t(0.975, n-1) s/√n, of each seed's figure.\n";
  s += "- **AFD**: the reference's (squared distance of the 45-dim pose, summed over frames, "
       "divided by frames, averaged per class) in raw SBU units after the reference "
       "normalisation; the metric models' followers are mapped there first.\n\n";
  s += "## Table 1: AFD per class, pooled over the folds\n\n" + Header(names, "method");
  s += Row("paper OURS (its own selection)", paper, MeanOfClasses(paper));
  const std::string ensemble_label =
      absl::StrFormat(" [honest], ensemble of the %d seeds", static_cast<int>(st.seeds.size()));
  for (const auto& [v, folds] : rp.folds) {
    s += Row(VariantLabel(v) + " [honest]", Summarize(folds, st.seeds, Which::kHonest, true));
    s += Row(VariantLabel(v) + " [test-selected]",
             Summarize(folds, st.seeds, Which::kSelected, true));
    if (const ClassAfd e = CombineEnsemble(folds, false, true); e.valid()) {
      s += Row(VariantLabel(v) + ensemble_label, e.afd, e.mean);
    }
  }
  if (!rp.folds.empty()) {
    const ClassAfd nn = CombineNn(rp.folds.begin()->second, false, true);
    s += Row("nearest neighbour (ours)", nn.afd, nn.mean);
  }
  s += "\n## The same, mean over folds\n\n" + Header(names, "method");
  for (const auto& [v, folds] : rp.folds) {
    s += Row(VariantLabel(v) + " [honest]", Summarize(folds, st.seeds, Which::kHonest, false));
    s += Row(VariantLabel(v) + " [test-selected]",
             Summarize(folds, st.seeds, Which::kSelected, false));
    if (const ClassAfd e = CombineEnsemble(folds, false, false); e.valid()) {
      s += Row(VariantLabel(v) + ensemble_label, e.afd, e.mean);
    }
  }
  if (!rp.folds.empty()) {
    const ClassAfd nn = CombineNn(rp.folds.begin()->second, false, false);
    s += Row("nearest neighbour (ours)", nn.afd, nn.mean);
  }
  s += "\n## Per fold (mean of the class AFDs; honest and test-selected: mean over seeds)\n\n";
  s += "| variant | fold | test sequences | inner subjects | budget | honest | test-selected | "
       "selected epochs | ensemble | nearest neighbour |\n|---|---|---|---|---|---|---|---|---|---|"
       "\n";
  for (const auto& [v, folds] : rp.folds) {
    for (const FoldResult& fr : folds) {
      std::vector<double> h, t;
      std::vector<int> epochs;
      for (const FinalRun& r : fr.runs) {
        h.push_back(r.honest.mean);
        t.push_back(r.selected_mean);
        epochs.push_back(r.selected_epoch);
      }
      absl::StrAppendFormat(&s, "| %s | %d | %d | %s | %s | %s | %s | %s | %s | %.3f |\n", v,
                            fr.fold, fr.test_sequences, absl::StrJoin(fr.inner_subjects, ","),
                            fr.budget > 0 ? absl::StrCat(fr.budget) : "-", Cell(MeanWithCi(h)),
                            Cell(MeanWithCi(t)), absl::StrJoin(epochs, ","),
                            fr.ensemble.valid() ? absl::StrFormat("%.3f", fr.ensemble.mean) : "-",
                            fr.nn.mean);
    }
  }
  s += "\n## Without the flagged sequences (honest, pooled)\n\n";
  if (rp.flagged.empty()) {
    s += "The data layer flags no sequence in this setting.\n\n";
  } else {
    s += "The data layer flags these sequences; they stay in every other table:\n\n";
    for (const auto& [id, why] : rp.flagged) s += "- `" + id + "`: " + why + "\n";
    s += "\n" + Header(names, "method");
    for (const auto& [v, folds] : rp.folds) {
      s += Row(VariantLabel(v) + " [honest], all sequences",
               Summarize(folds, st.seeds, Which::kHonest, true));
      s += Row(VariantLabel(v) + " [honest], without the flagged",
               Summarize(folds, st.seeds, Which::kHonestClean, true));
      if (const ClassAfd e = CombineEnsemble(folds, true, true); e.valid()) {
        s += Row(VariantLabel(v) + ensemble_label + ", without the flagged", e.afd, e.mean);
      }
    }
    if (!rp.folds.empty()) {
      const ClassAfd nn = CombineNn(rp.folds.begin()->second, true, true);
      s += Row("nearest neighbour (ours), without the flagged", nn.afd, nn.mean);
    }
    s += "\n";
  }
  s += "## The nearest-neighbour baseline\n\n";
  s += "Ours: for every test leader, the follower of the training sequence of the same class "
       "(the class is the model's label input) whose leader is nearest (squared pose distance "
       "per frame), searched in the same pool the model trains on (every sequence without the "
       "test subject). ";
  std::vector<double> pnn(paper_nn->values.begin(), paper_nn->values.end());
  absl::StrAppendFormat(
      &s,
      "The paper's Table 1 also has an NN row (%s; mean %.3f) among the earlier methods; the "
      "reference code has no nearest-neighbour baseline and no definition we tried reproduces "
      "those figures (docs/reference.md), so it is not set beside ours as the same quantity.\n\n",
      absl::StrJoin(pnn, " ",
                    [](std::string* o, double x) { absl::StrAppendFormat(o, "%.2f", x); }),
      MeanOfClasses(pnn));
  s += "## Targets (honest, pooled, against the paper's OURS)\n\n";
  if (st.heading == "axis") {
    s += "This model is given the follower's start position, which the paper's is not (see "
         "Geometry above): a met target here is not the paper's task met.\n\n";
  }
  s += "| variant | class | honest | paper | met |\n|---|---|---|---|---|\n";
  for (const auto& [v, folds] : rp.folds) {
    const Summary h = Summarize(folds, st.seeds, Which::kHonest, true);
    for (int k = 0; k < kNumClasses; ++k) {
      absl::StrAppendFormat(&s, "| %s | %s | %s | %.3f | %s |\n", v, names[k], Cell(h.afd[k]),
                            paper[k],
                            !std::isfinite(h.afd[k].mean) ? "-"
                            : h.afd[k].mean <= paper[k]   ? "yes"
                                                          : "no");
    }
  }
  if (!rp.studies.empty()) s += "\n" + ProtocolStudyMarkdown(rp.studies, names);
  s += "\nPictures: `afd_per_class.svg` (Table 1), `budget.svg` (the inner cross-validation "
       "curves and the budgets), `test_curves.svg` (each fold's first seed: the test AFD after "
       "every epoch, which only the test-selected protocol looks at, and its best epoch).\n";
  return s;
}

absl::Status WriteReport(const ProtocolReport& rp) {
  const Settings& st = rp.st;
  Json j = Json::Object();
  j.set("command", rp.command);
  j.set("commit", rp.commit);
  Json setting = Json::Object();
  setting.set("folds", IntVec(st.folds));
  setting.set("seeds", IntVec(st.seeds));
  setting.set("epochs", st.epochs);
  setting.set("inner_epochs", st.inner_epochs);
  setting.set("inner_folds", st.inner);
  setting.set("inner_every", st.inner_every);
  setting.set("grid", st.grid);
  setting.set("mean", "the mean of the six class AFDs");
  setting.set("units", st.units);
  setting.set("heading", st.heading);
  if (st.origin != "leader") setting.set("origin", st.origin);
  if (st.origin_lag_frames > 0) setting.set("origin_lag_frames", st.origin_lag_frames);
  setting.set("online_window", st.window);
  j.set("setting", std::move(setting));
  Json cls = Json::Array();
  for (const std::string& c : st.class_names) cls.push_back(c);
  j.set("classes", std::move(cls));
  Json flagged = Json::Array();
  for (const auto& [id, why] : rp.flagged) {
    Json f = Json::Object();
    f.set("id", id);
    f.set("reason", why);
    flagged.push_back(std::move(f));
  }
  j.set("flagged", std::move(flagged));
  Json variants = Json::Object();
  for (const auto& [v, folds] : rp.folds) {
    Json var = Json::Object();
    for (const char* key : {"pooled", "mean_over_folds"}) {
      const bool pooled = std::string(key) == "pooled";
      Json p = Json::Object();
      p.set("honest", SummaryJson(Summarize(folds, st.seeds, Which::kHonest, pooled)));
      p.set("test_selected", SummaryJson(Summarize(folds, st.seeds, Which::kSelected, pooled)));
      p.set("honest_without_flagged",
            SummaryJson(Summarize(folds, st.seeds, Which::kHonestClean, pooled)));
      var.set(key, std::move(p));
    }
    if (const ClassAfd e = CombineEnsemble(folds, false, true); e.valid()) {
      Json en = Json::Object();
      en.set("definition",
             "the honest checkpoints of the seeds, the followers' poses averaged over them");
      en.set("pooled", e.ToJson());
      en.set("mean_over_folds", CombineEnsemble(folds, false, false).ToJson());
      en.set("pooled_without_flagged", CombineEnsemble(folds, true, true).ToJson());
      var.set("ensemble", std::move(en));
    }
    Json fa = Json::Array();
    for (const FoldResult& fr : folds) {
      Json f = Json::Object();
      f.set("fold", fr.fold);
      f.set("budget", fr.budget);
      if (fr.ensemble.valid()) f.set("ensemble", fr.ensemble.ToJson());
      Json inner = Json::Array();
      for (size_t i = 0; i < fr.inner_curves.size(); ++i) {
        Json in = Json::Object();
        in.set("subject", fr.inner_subjects[i]);
        Json curve = Json::Array();
        for (const auto& [e, a] : fr.inner_curves[i]) {
          Json pt = Json::Array();
          pt.push_back(e);
          pt.push_back(NumberOrNull(a));
          curve.push_back(std::move(pt));
        }
        in.set("curve", std::move(curve));
        inner.push_back(std::move(in));
      }
      f.set("inner", std::move(inner));
      Json runs = Json::Array();
      for (const FinalRun& r : fr.runs) runs.push_back(r.ToJson());
      f.set("runs", std::move(runs));
      fa.push_back(std::move(f));
    }
    var.set("folds", std::move(fa));
    variants.set(v, std::move(var));
  }
  j.set("variants", std::move(variants));
  if (!rp.folds.empty()) {
    const auto& folds = rp.folds.begin()->second;
    Json nn = Json::Object();
    nn.set("definition", "within the class, the model's training pool");
    nn.set("pooled", CombineNn(folds, false, true).ToJson());
    nn.set("mean_over_folds", CombineNn(folds, false, false).ToJson());
    nn.set("pooled_without_flagged", CombineNn(folds, true, true).ToJson());
    Json per = Json::Array();
    for (const FoldResult& fr : folds) {
      Json f = fr.nn.ToJson();
      f.set("fold", fr.fold);
      per.push_back(std::move(f));
    }
    nn.set("folds", std::move(per));
    j.set("nearest_neighbour", std::move(nn));
  }
  if (!rp.studies.empty()) {
    Json studies = Json::Array();
    for (const ProtocolStudy& p : rp.studies)
      studies.push_back(ProtocolStudyJson(p, st.class_names));
    j.set("studies", std::move(studies));
  }
  if (auto s = WriteFileAtomic(st.out + "/results.json", j.Dump(2) + "\n"); !s.ok()) return s;
  if (auto s = WriteFileAtomic(st.out + "/report.md", ReportMarkdown(rp)); !s.ok()) return s;
  // Pictures.
  const eval::paper::Row* ours = eval::paper::FindRow(eval::paper::Table1Afd(), "OURS");
  std::vector<eval::BarSeries> bars = {
      {"paper OURS", std::vector<double>(ours->values.begin(), ours->values.end())}};
  for (const auto& [v, folds] : rp.folds) {
    bars.push_back(
        {VariantLabel(v) + " honest", Means(Summarize(folds, st.seeds, Which::kHonest, true))});
    bars.push_back({VariantLabel(v) + " test-selected",
                    Means(Summarize(folds, st.seeds, Which::kSelected, true))});
  }
  if (!rp.folds.empty()) {
    bars.push_back({"nearest neighbour", CombineNn(rp.folds.begin()->second, false, true).afd});
  }
  if (auto s = WriteFileAtomic(
          st.out + "/afd_per_class.svg",
          eval::GroupedBarChartSvg("Test AFD per class, pooled over the folds (lower is better)",
                                   "AFD (raw SBU units)", st.class_names, bars));
      !s.ok()) {
    return s;
  }
  std::vector<eval::LineSeries> lines;
  for (const auto& [v, folds] : rp.folds) {
    for (const FoldResult& fr : folds) {
      if (fr.inner_curves.empty()) continue;
      eval::LineSeries l{absl::StrFormat("%s fold %d (budget %d)", v, fr.fold, fr.budget), {}, {}};
      for (const auto& [e, a] : fr.inner_curves.front()) {
        double sum = 0;
        int n = 0;
        for (const auto& c : fr.inner_curves) {
          if (auto it = c.find(e); it != c.end() && std::isfinite(it->second))
            sum += it->second, ++n;
        }
        if (n != static_cast<int>(fr.inner_curves.size())) continue;
        l.x.push_back(e);
        l.y.push_back(sum / n);
      }
      lines.push_back(std::move(l));
    }
  }
  if (auto s = WriteFileAtomic(
          st.out + "/budget.svg",
          eval::LineChartSvg("Inner cross-validation: mean validation AFD (training subjects only)",
                             "epoch", "mean AFD of the inner validation subjects", lines));
      !s.ok()) {
    return s;
  }
  // The scan the test-selected protocol makes: each fold's first seed, the reported weights.
  std::vector<eval::LineSeries> test_lines;
  for (const auto& [v, folds] : rp.folds) {
    if (absl::EndsWith(v, "-trained")) continue;
    for (const FoldResult& fr : folds) {
      if (fr.runs.empty()) continue;
      const FinalRun& r = fr.runs.front();
      const RunLog log = ReadRunLog(
          RunDir(st, v, fr.fold, absl::StrCat("seed", r.seed)) + "/log.jsonl", st.class_names);
      auto it = log.scores.find("validation_afd");
      if (it == log.scores.end()) continue;
      eval::LineSeries l{
          absl::StrFormat("%s fold %d: best %d", v, fr.fold, r.selected_epoch), {}, {}};
      for (const auto& [e, afd] : it->second) {
        l.x.push_back(e);
        l.y.push_back(MeanOfClasses(afd));
      }
      test_lines.push_back(std::move(l));
    }
  }
  return WriteFileAtomic(
      st.out + "/test_curves.svg",
      eval::LineChartSvg("Final runs: mean test AFD after every epoch (the test-selected scan)",
                         "epoch", "mean test AFD of the six classes (raw SBU units)", test_lines));
}

}  // namespace

MeanCi MeanWithCi(const std::vector<double>& v) {
  // t(0.975, df) for df = 1..30; beyond, the normal quantile's approach to 1.96.
  static constexpr double kT[30] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                    2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
                                    2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
                                    2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  MeanCi m;
  double sum = 0;
  for (double x : v) {
    if (std::isfinite(x)) sum += x, ++m.n;
  }
  if (m.n == 0) return {kNaN, kNaN, 0};
  m.mean = sum / m.n;
  if (m.n < 2) {
    m.half_width = kNaN;
    return m;
  }
  double ss = 0;
  for (double x : v) {
    if (std::isfinite(x)) ss += (x - m.mean) * (x - m.mean);
  }
  const int df = m.n - 1;
  const double t = df <= 30 ? kT[df - 1] : 1.96 + (kT[29] - 1.96) * 30.0 / df;
  m.half_width = t * std::sqrt(ss / df) / std::sqrt(static_cast<double>(m.n));
  return m;
}

Json MeanCiJson(const MeanCi& m) {
  Json j = Json::Object();
  j.set("mean", NumberOrNull(m.mean));
  j.set("ci95", NumberOrNull(m.half_width));
  j.set("n", m.n);
  return j;
}

int ChooseBudget(const std::vector<std::map<int, double>>& curves, int grid) {
  if (curves.empty() || grid < 1) return 0;
  int best = 0;
  double best_value = std::numeric_limits<double>::infinity();
  for (const auto& [e, unused] : curves.front()) {
    if (e <= 0 || e % grid != 0) continue;
    double sum = 0;
    bool all = true;
    for (const auto& c : curves) {
      auto it = c.find(e);
      if (it == c.end() || !std::isfinite(it->second)) {
        all = false;
        break;
      }
      sum += it->second;
    }
    if (all && sum / curves.size() < best_value) {  // ascending epochs: ties keep the smaller
      best_value = sum / curves.size();
      best = e;
    }
  }
  return best;
}

int RunProtocolCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(
      argv,
      {"sbu", "out", "variants", "folds", "seeds", "epochs", "inner-epochs", "inner", "inner-every",
       "grid", "ema-decay", "window", "config", "sizes", "commit"},
      {"no-train", "studies", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  if (!args->Has("sbu") || !args->Has("out")) {
    err << "error: --sbu and --out are required\n" << kUsage;
    return 2;
  }
  Settings st;
  st.sbu = args->Get("sbu");
  st.out = args->Get("out");
  st.train = !args->Has("no-train");
  auto folds = ParseIntList(args->Get("folds", "1,2,3,4,5,6,7"));
  auto seeds = ParseIntList(args->Get("seeds", "1,2,3"));
  if (!folds.ok() || folds->empty() ||
      std::any_of(folds->begin(), folds->end(), [](int f) { return f < 1 || f > kSbuSubjects; })) {
    err << "error: --folds: a comma-separated list of subjects 1..7\n";
    return 2;
  }
  if (!seeds.ok() || seeds->empty() ||
      std::set<int>(seeds->begin(), seeds->end()).size() != seeds->size()) {
    err << "error: --seeds: a comma-separated list of distinct integers\n";
    return 2;
  }
  st.folds = *folds;
  st.seeds = *seeds;
  std::vector<std::string> variants =
      absl::StrSplit(args->Get("variants", "full,online"), ',', absl::SkipEmpty());
  for (const std::string& v : variants) {
    if (v != "full" && v != "online") {
      err << "error: --variants: full or online, not '" << v << "'\n" << kUsage;
      return 2;
    }
  }
  for (const auto& [name, def, field] :
       {std::tuple{"epochs", 100, &st.epochs}, std::tuple{"inner", 2, &st.inner},
        std::tuple{"inner-every", 5, &st.inner_every}, std::tuple{"grid", 10, &st.grid},
        std::tuple{"window", st.window, &st.window}}) {
    auto v = args->GetInt(name, def);
    if (!v.ok() || *v < 1) {
      err << "error: --" << name << " must be a positive integer\n";
      return 2;
    }
    *field = *v;
  }
  auto inner_epochs = args->GetInt("inner-epochs", st.epochs);
  if (!inner_epochs.ok() || *inner_epochs < 1 || *inner_epochs > st.epochs) {
    err << "error: --inner-epochs must be a positive integer, at most --epochs\n";
    return 2;
  }
  st.inner_epochs = *inner_epochs;
  if (st.inner > kSbuSubjects - 1 || st.grid > st.inner_epochs) {
    err << "error: --inner is at most 6 and --grid at most --inner-epochs\n";
    return 2;
  }
  const std::string sizes = args->Get("sizes", "reference");
  auto base = TrainConfigFromArgs(*args, /*synthetic=*/false);
  if (!base.ok()) return Fail(err, base.status());
  if (auto s = ApplySizes(sizes, &*base); !s.ok()) {
    err << "error: " << s.message() << "\n";
    return 2;
  }
  if (!args->Has("config")) {  // the geometry every shipped model uses
    base->units = "metres";
    base->heading = "robust";
    base->exact_bones = true;
  }
  base->threads = 1;
  if (args->Has("ema-decay") && (!absl::SimpleAtod(args->Get("ema-decay"), &st.ema_decay) ||
                                 st.ema_decay < 0 || st.ema_decay >= 1)) {
    err << "error: --ema-decay must be a number in [0, 1)\n";
    return 2;
  }
  base->ema_decay = st.ema_decay;
  st.lr_halflife_epochs = base->lr_halflife_epochs;
  st.units = base->units;
  st.heading = base->heading;
  st.origin = base->origin;
  st.origin_lag_frames = base->origin_lag_frames;
  for (int id : base->class_ids) {
    st.class_names.push_back(id >= 1 && id <= 8 ? SbuClassNames()[id - 1] : absl::StrCat(id));
  }
  if (st.class_names.size() != kNumClasses) {
    return Fail(err, absl::InvalidArgumentError("protocol needs the paper's six SBU classes"));
  }
  ProtocolReport rp;
  rp.st = st;
  rp.command = "mixmatch-train protocol " + absl::StrJoin(argv, " ");
  rp.commit = args->Get("commit");
  Progress progress(&out,
                    static_cast<int64_t>(variants.size()) * st.folds.size() *
                        (st.inner * st.inner_epochs + st.seeds.size() * st.epochs),
                    &out == &std::cout && isatty(STDOUT_FILENO));
  std::set<std::string> flagged_ids;
  StudyOptions study_options;
  if (sizes == "tiny") {
    study_options.repetitions = 3;
    study_options.recognizer_epochs = {2, 3};
    study_options.recognizer_hidden = {4};
    study_options.feature_dim = 4;
  }
  for (const std::string& v : variants) {
    gan::TrainConfig config = *base;
    if (v == "online") {
      auto c = VariantConfig(*base, "online", st.window, /*lookahead=*/0);
      if (!c.ok()) return Fail(err, c.status());
      config = *c;
      config.generator.preroll = 2;  // as the shipped sbu-online/2
    }
    auto geo = LoadModelData(st.sbu, config);
    if (!geo.ok()) return Fail(err, geo.status());
    std::map<std::string, std::string> why;
    for (const std::string& id : geo->mirrored) {
      why[id] = "left/right labels mirrored at the start (the facing check turned the heading)";
    }
    for (const std::string& u : geo->unnormalised) {
      why[u.substr(0, u.find(':'))] = u.substr(std::min(u.size(), u.find(':') + 2));
    }
    for (const auto& [id, reason] : why) {
      if (flagged_ids.insert(id).second) rp.flagged.emplace_back(id, reason);
    }
    for (int fold : st.folds) {
      auto split = LeaveOneSubjectOut(geo->seqs, fold, /*validation_subject=*/-1);
      if (!split.ok()) return Fail(err, split.status());
      std::vector<int> clean;
      for (int i : split->test) {
        if (!why.count(geo->seqs[i].id)) clean.push_back(i);
      }
      FoldResult fr;
      fr.fold = fold;
      fr.test_sequences = static_cast<int>(split->test.size());
      auto nn = gan::NeighbourFollowers(geo->seqs, split->train, split->test);
      if (!nn.ok()) return Fail(err, nn.status());
      fr.nn = FromEvaluation(PaperAfdOfFollowers(config, *geo, split->test, *nn));
      auto nn_clean = gan::NeighbourFollowers(geo->seqs, split->train, clean);
      if (!nn_clean.ok()) return Fail(err, nn_clean.status());
      fr.nn_clean = FromEvaluation(PaperAfdOfFollowers(config, *geo, clean, *nn_clean));
      const std::vector<Reading> readings = ReadingsOf(config);
      std::vector<FoldResult> frs(readings.size(), fr);
      if (auto s = InnerCrossValidation(st, v, config, readings, &frs, &progress); !s.ok()) {
        return Fail(err, s);
      }
      for (int seed : st.seeds) {
        for (size_t k = 0; k < readings.size(); ++k) {
          auto r =
              FinalRunOf(st, v, config, readings[k], *geo, *split, clean, frs[k], seed, &progress);
          if (!r.ok()) return Fail(err, r.status());
          if (r->has_value()) {
            if (k == 0) rp.wall_seconds += (*r)->wall_seconds;
            frs[k].runs.push_back(**r);
          } else if (k == 0) {
            progress.Line(
                absl::StrFormat("%s fold %d seed %d: not finished, left out", v, fold, seed));
          }
        }
      }
      if (auto s = ScoreEnsemble(st, v, *geo, *split, clean, &frs[0]); !s.ok()) {
        return Fail(err, s);
      }
      for (size_t k = 0; k < readings.size(); ++k) {
        rp.folds[v + readings[k].suffix].push_back(std::move(frs[k]));
      }
    }
    // The studies: the honest models of the first seed, once every fold has one.
    if (args->Has("studies")) {
      std::map<int, std::string> checkpoints;
      for (const FoldResult& fr : rp.folds[v]) {
        for (const FinalRun& r : fr.runs) {
          if (r.seed != st.seeds.front()) continue;
          checkpoints[fr.fold] = CheckpointAt(RunDir(st, v, fr.fold, absl::StrCat("seed", r.seed)),
                                              r.budget, r.epochs);
        }
      }
      if (checkpoints.size() != st.folds.size()) {
        progress.Line(v + ": studies need every fold's first seed; skipped");
      } else {
        progress.Line(v + ": studies (FID, diversity, recognition, mix labels)");
        auto study = RunProtocolStudy(VariantLabel(v), config, *geo, checkpoints, study_options);
        if (!study.ok()) return Fail(err, study.status());
        progress.Line(absl::StrFormat(
            "%s: test accuracy %.3f (interaction network) and %.3f (follower), FID %.3f (real "
            "%.3f), mix top-two %.0f%%",
            v, study->interaction.test_accuracy, study->follower.test_accuracy,
            study->interaction.fid.mean, study->interaction.real_fid.mean,
            100 * study->mean_top_two_share));
        rp.studies.push_back(*std::move(study));
      }
    }
  }
  if (auto s = WriteReport(rp); !s.ok()) return Fail(err, s);
  out << "wrote " << st.out << "/report.md, results.json, afd_per_class.svg, budget.svg\n";
  return 0;
}

}  // namespace mixmatch::tools
