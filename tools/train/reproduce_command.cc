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
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "model/data/sbu_reader.h"
#include "model/gan/nearest_neighbour.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/command.h"
#include "tools/train/evaluate_command.h"
#include "tools/train/reproduce_report.h"
#include "tools/train/reproduce_studies.h"
#include "tools/train/strips.h"
#include "tools/train/train_command.h"
#include "tools/train/train_runs.h"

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
  // Test-selected (the reference's rule): every checkpoint of the run against the test fold,
  // the single one with the lowest mean of the class AFDs.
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
  double lowest = std::numeric_limits<double>::infinity();
  for (const auto& [epoch, path] : ckpts) {
    auto ev = TestAfdOf(path, data);
    if (!ev.ok()) return ev.status();
    if (ev->mean_afd < lowest) {
      lowest = ev->mean_afd;
      r.paper_afd = ev->afd;
      r.paper_epoch.assign(kNumClasses, epoch);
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

}  // namespace

const std::vector<std::string>& ReproduceVariants() {
  static const auto* v = [] {
    auto* names = new std::vector<std::string>;
    for (const VariantInfo& i : Infos()) names->push_back(i.name);
    return names;
  }();
  return *v;
}

absl::Status ApplySizes(const std::string& sizes, gan::TrainConfig* config) {
  if (sizes == "tiny") {
    config->generator.stream_hidden = 4;
    config->generator.stream_dense_extra = 4;
    config->discriminator.hidden = 4;
    config->discriminator.layers = 1;
  } else if (sizes != "reference") {
    return absl::InvalidArgumentError("--sizes: reference or tiny, not '" + sizes + "'");
  }
  return absl::OkStatus();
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
      auto followers = gan::NeighbourFollowers(data.seqs, data.split.train, data.split.test);
      if (!followers.ok()) return followers.status();
      ev = gan::AfdOfFollowers(rs.base, data.seqs, data.split.test, *followers);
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
    if (auto s = TrainInDir(dir, std::move(targv), name, rs.epochs, progress); !s.ok()) return s;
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
  auto folds = ParseIntList(args->Get("folds", "1,2,3,4,5,6,7"));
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
  auto base = TrainConfigFromArgs(*args, /*synthetic=*/false);
  if (!base.ok()) return Fail(err, base.status());
  if (auto s = ApplySizes(sizes, &*base); !s.ok()) {
    err << "error: " << s.message() << "\n";
    return 2;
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
