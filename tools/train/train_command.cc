#include "tools/train/train_command.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/data/synthetic.h"
#include "model/gan/nearest_neighbour.h"
#include "model/gan/trainer.h"
#include "model/nn/allocator.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train train --sbu DIR --fold K --out DIR [--config FILE] [--epochs N]\n"
    "                            [--patience P] [--resume CHECKPOINT] [--synthetic] [--quiet]\n"
    "                            [--validation-subject V]  (default: K mod 7 + 1)\n"
    "       mixmatch-train train --sbu DIR --holdout K --out DIR ...  (train on every sequence\n"
    "                            without subject K, validate on those with K; no test fold)\n";

struct Data {
  ModelData geo;  // normalised sequences in the model's units (geo.seqs, geo.units)
  Split split;
  std::vector<std::string> class_names;  // per label index
};

absl::StatusOr<Data> LoadData(const Args& args, const gan::TrainConfig& config, int fold,
                              int validation_subject) {
  Data d;
  std::vector<MotionSequence> raw;
  if (args.Has("synthetic")) {
    if (config.role_swap_copies) {
      return absl::InvalidArgumentError(
          "role_swap_copies needs SBU data (its symmetric classes); --synthetic has none");
    }
    SyntheticOptions o;
    o.sequences_per_class = 12;
    raw = GenerateSyntheticInteractions(o);
    for (int id : config.class_ids) {
      d.class_names.push_back(id >= 1 && id <= 2 ? SyntheticClassNames()[id - 1]
                                                 : absl::StrCat(id));
    }
  } else {
    SbuOptions o;  // the model's units (raw: the paper's AFD units, as read)
    o.units = config.units == "metres" ? Units::kMetres : Units::kSbuRaw;
    o.classes = config.class_ids;
    o.add_role_swapped = config.role_swap_copies;
    auto ds = ReadSbuDataset(args.Get("sbu"), o);
    if (!ds.ok()) return ds.status();
    raw = std::move(ds->sequences);
    for (int id : config.class_ids) {
      d.class_names.push_back(id >= 1 && id <= 8 ? SbuClassNames()[id - 1] : absl::StrCat(id));
    }
  }
  if (raw.empty()) return absl::NotFoundError("no sequences");
  // REQUIRES: config.units is "metres" for synthetic data (RunTrainCommand sets it).
  auto geo = NormalizeForModel(raw, config, /*sbu=*/!args.Has("synthetic"));
  if (!geo.ok()) return geo.status();
  d.geo = *std::move(geo);
  if (args.Has("synthetic")) {
    // Synthetic data has one subject pair: a fixed 70/15/15 interleaved split.
    d.split.name = "synthetic";
    for (int i = 0; i < static_cast<int>(d.geo.seqs.size()); ++i) {
      (i % 7 == 5 ? d.split.validation : i % 7 == 6 ? d.split.test : d.split.train).push_back(i);
    }
  } else if (args.Has("holdout")) {
    // The shipped model's split: subject K's sequences are the validation set, the rest train.
    auto split = LeaveOneSubjectOut(d.geo.seqs, fold, /*validation_subject=*/-1);
    if (!split.ok()) return split.status();
    d.split.name = absl::StrCat("holdout-", fold);
    d.split.train = split->train;
    d.split.validation = split->test;
  } else {
    auto split = LeaveOneSubjectOut(d.geo.seqs, fold, validation_subject);
    if (!split.ok()) return split.status();
    d.split = *split;
  }
  if (config.mirror_copies) {
    if (auto s = AddMirroredCopies(&d.geo, &d.split.train); !s.ok()) return s;
  }
  return d;
}

Json AfdJson(const gan::Evaluation& e, const std::vector<std::string>& names) {
  Json j = Json::Object();
  for (size_t k = 0; k < e.afd.size(); ++k) {
    j.set(names[k], std::isnan(e.afd[k]) ? Json() : Json(e.afd[k]));
  }
  j.set("mean", e.mean_afd);
  return j;
}

std::string AfdLine(const gan::Evaluation& e, const std::vector<std::string>& names) {
  std::string s;
  for (size_t k = 0; k < e.afd.size(); ++k) {
    absl::StrAppendFormat(&s, "%s %.3f  ", names[k], e.afd[k]);
  }
  absl::StrAppendFormat(&s, "mean %.3f", e.mean_afd);
  return s;
}

absl::Status Save(const gan::Trainer& t, const gan::EarlyStopping& es, const std::string& path,
                  const std::string& units) {
  nn::Checkpoint ckpt = t.ToCheckpoint();
  ckpt.metadata["units"] = units;
  es.ToMetadata(&ckpt.metadata);
  return nn::WriteCheckpoint(path, ckpt, nn::DType::kF32);
}

// Test AFD of a generator and its log record / printed line.
absl::StatusOr<gan::Evaluation> TestAfd(const gan::TrainConfig& config,
                                        const gan::GeneratorParams<float>& g, const Data& d) {
  return PaperAfd(config, g, d.geo, d.split.test);
}

}  // namespace

absl::StatusOr<gan::TrainConfig> TrainConfigFromArgs(const Args& args, bool synthetic) {
  gan::TrainConfig config;
  if (args.Has("config")) {
    absl::StatusOr<std::string> text = ReadFileToString(args.Get("config"));
    if (!text.ok()) return text.status();
    absl::StatusOr<Json> j = Json::Parse(*text);
    if (!j.ok()) return j.status();
    return gan::TrainConfig::FromJson(*j);
  }
  if (synthetic) {
    config.class_ids = {1, 2};
    config.generator.num_classes = 2;
    config.discriminator.num_classes = 2;
    config.discriminator.max_frames = 24;
  }
  return config;
}

namespace {

// What the epoch loop measured.
struct TrainTimes {
  int trained = 0;         // epochs trained by this run (after a resume: the new ones)
  double cpu_seconds = 0;  // CPU time in those epochs
};

// Trains until config.epochs or convergence: a log.jsonl record and a line per epoch (every
// epoch unless `quiet`), the validation AFD (of the weight average with ema_decay, and then also
// "validation_afd_trained" of the trained weights) and the best checkpoint every validate_every
// epochs, a checkpoint every checkpoint_every.
absl::Status TrainEpochs(const gan::TrainConfig& config, const Data& data, const std::string& dir,
                         bool quiet, gan::Trainer* t, gan::EarlyStopping* es, std::ostream& log,
                         std::ostream& out, TrainTimes* times) {
  const std::string best_path = dir + "/best.safetensors";
  double elapsed = 0;
  auto l1_maps = L1MapsFor(config, data.geo);
  if (!l1_maps.ok()) return l1_maps.status();
  while (t->epoch() < config.epochs && !es->Converged(config.patience)) {
    auto st = t->TrainEpoch(data.geo.seqs, data.split.train, *l1_maps);
    if (!st.ok()) return st.status();
    elapsed += st->seconds;
    times->cpu_seconds += st->cpu_seconds;
    ++times->trained;
    const double sps = st->seconds > 0 ? st->sequences / st->seconds : 0;
    const double cpu_sps = st->cpu_seconds > 0 ? st->sequences / st->cpu_seconds : 0;
    const double eta = elapsed / times->trained * (config.epochs - t->epoch());
    Json rec = Json::Object();
    rec.set("epoch", st->epoch);
    rec.set("d_loss", st->d_loss);
    rec.set("g_loss", st->g_loss);
    rec.set("adv", st->g_terms.adv);
    rec.set("l1", st->g_terms.l1);
    rec.set("bone", st->g_terms.bone);
    rec.set("continuity", st->g_terms.continuity);
    rec.set("sequences_per_second", sps);
    rec.set("seconds", st->seconds);
    rec.set("cpu_seconds", st->cpu_seconds);
    if (config.lr_halflife_epochs > 0) rec.set("learning_rate", st->learning_rate);
    if (config.mix_weight > 0) rec.set("mix", st->g_terms.mix);
    if (t->teacher_on()) rec.set("teacher_loss", st->teacher_loss);
    if (config.loss.lambda_2 > 0) rec.set("l2", st->g_terms.l2);
    std::string line = absl::StrFormat(
        "epoch %d/%d  D %.4f  G %.4f (adv %.3f l1 %.3f bone %.3f cont %.3f)  %.1f seq/s (%.1f per "
        "CPU s)  ETA %s",
        st->epoch, config.epochs, st->d_loss, st->g_loss, st->g_terms.adv, st->g_terms.l1,
        st->g_terms.bone, st->g_terms.continuity, sps, cpu_sps, Duration(eta));
    const bool validate = config.validate_every > 0 && !data.split.validation.empty() &&
                          (st->epoch % config.validate_every == 0 || st->epoch == config.epochs);
    if (validate) {
      auto ev = PaperAfd(config, t->generator(), data.geo, data.split.validation);
      if (!ev.ok()) return ev.status();
      rec.set("validation_afd", AfdJson(*ev, data.class_names));
      line += "\n  validation AFD: " + AfdLine(*ev, data.class_names);
      if (t->ema_on()) {  // the trained weights beside their average, for comparison
        auto trained = PaperAfd(config, t->trained_generator(), data.geo, data.split.validation);
        if (!trained.ok()) return trained.status();
        rec.set("validation_afd_trained", AfdJson(*trained, data.class_names));
      }
      if (es->Update(st->epoch, ev->mean_afd)) {
        if (auto s = Save(*t, *es, best_path, data.geo.units); !s.ok()) return s;
        line += "  (best)";
      } else {
        line += absl::StrFormat("  (best %.3f at epoch %d, %d without improvement)", es->best_afd,
                                es->best_epoch, es->stale);
      }
      if (es->Converged(config.patience)) {
        line += absl::StrFormat("\nconverged: %d validations (%d epochs) without improvement",
                                es->stale, es->stale * config.validate_every);
      }
    }
    log << rec.Dump() << "\n" << std::flush;
    if (!quiet || validate || st->epoch == config.epochs) out << line << "\n" << std::flush;
    if (config.checkpoint_every > 0 && st->epoch % config.checkpoint_every == 0) {
      const std::string path = absl::StrFormat("%s/ckpt-%06d.safetensors", dir, st->epoch);
      if (auto s = Save(*t, *es, path, data.geo.units); !s.ok()) return s;
    }
  }
  return absl::OkStatus();
}

// After training: the best-validation checkpoint's validation AFD, and on a fold with a test
// split the test AFD of the last and the best checkpoint (neither chosen on the test fold) and
// of the nearest-neighbour baseline; the final log record.
absl::Status ReportAfterTraining(const gan::TrainConfig& config, const Data& data,
                                 const gan::Trainer& t, const gan::EarlyStopping& es,
                                 const std::string& dir, double wall, const TrainTimes& times,
                                 std::ostream& log, std::ostream& out) {
  const std::string best_path = dir + "/best.safetensors";
  Json rec = Json::Object();
  rec.set("epoch", t.epoch());
  rec.set("converged", es.Converged(config.patience));
  rec.set("wall_seconds", wall);
  rec.set("cpu_seconds_in_epochs", times.cpu_seconds);
  // The best-validation checkpoint (selected on held-out training subjects only).
  gan::GeneratorParams<float> best_g;
  bool have_best = false;
  if (es.best_epoch > 0 && std::filesystem::exists(best_path)) {
    auto best = serving::ReadGenerator(best_path);
    if (!best.ok()) return best.status();
    best_g = std::move(best->params);
    have_best = true;
    auto ev = PaperAfd(config, best_g, data.geo, data.split.validation);
    if (!ev.ok()) return ev.status();
    rec.set("best_epoch", es.best_epoch);
    rec.set("best_validation_afd", AfdJson(*ev, data.class_names));
    out << "validation AFD (best checkpoint, epoch " << es.best_epoch
        << "): " << AfdLine(*ev, data.class_names) << "\n";
  }
  if (data.split.test.empty()) {
    log << rec.Dump() << "\n";
    out << "wrote " << dir << "/last.safetensors" << (have_best ? " and best.safetensors" : "")
        << "\n";
    return absl::OkStatus();
  }
  // The honest protocol: checkpoints chosen without looking at the test fold (the last one, and
  // the best on validation).
  auto test = TestAfd(config, t.generator(), data);
  if (!test.ok()) return test.status();
  rec.set("test_afd", AfdJson(*test, data.class_names));
  if (have_best) {
    auto best_test = TestAfd(config, best_g, data);
    if (!best_test.ok()) return best_test.status();
    rec.set("best_test_afd", AfdJson(*best_test, data.class_names));
    out << "test AFD (best-validation checkpoint, epoch " << es.best_epoch << ", "
        << data.split.name << "): " << AfdLine(*best_test, data.class_names) << "\n";
  }
  // The nearest-neighbour baseline (within the class, the training pool) on the same test
  // sequences.
  auto nn_followers = gan::NeighbourFollowers(data.geo.seqs, data.split.train, data.split.test);
  if (!nn_followers.ok()) return nn_followers.status();
  const gan::Evaluation nn_eval =
      PaperAfdOfFollowers(config, data.geo, data.split.test, *nn_followers);
  rec.set("nearest_neighbour_test_afd", AfdJson(nn_eval, data.class_names));
  log << rec.Dump() << "\n";
  out << "test AFD (last checkpoint, " << data.split.name
      << "): " << AfdLine(*test, data.class_names) << "\n"
      << "test AFD (nearest-neighbour baseline): " << AfdLine(nn_eval, data.class_names) << "\n"
      << "wrote " << dir << "/last.safetensors\n";
  return absl::OkStatus();
}

}  // namespace

int RunTrainCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv,
                             {"sbu", "fold", "holdout", "validation-subject", "out", "config",
                              "epochs", "patience", "resume"},
                             {"synthetic", "quiet", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  nn::TuneAllocatorForTraining();  // keeps freed matrices in the process (model/nn/allocator.h)
  const bool synthetic = args->Has("synthetic");
  if (args->Get("out").empty() || (!synthetic && args->Get("sbu").empty())) {
    err << kUsage;
    return 2;
  }
  auto fold =
      args->Has("holdout") ? args->GetInt("holdout", 0) : args->GetInt("fold", synthetic ? 1 : 0);
  if (!fold.ok() || (!synthetic && (*fold < 1 || *fold > kSbuSubjects))) {
    err << "error: --fold must be 1.." << kSbuSubjects << "\n" << kUsage;
    return 2;
  }
  auto validation_subject = args->GetInt("validation-subject", 0);
  if (!validation_subject.ok() || *validation_subject < 0 || *validation_subject > kSbuSubjects ||
      (*validation_subject > 0 && (*validation_subject == *fold || args->Has("holdout")))) {
    err << "error: --validation-subject must be a subject 1.." << kSbuSubjects
        << " other than --fold (and not with --holdout)\n"
        << kUsage;
    return 2;
  }
  // The config: from the checkpoint when resuming, else the file (or the defaults).
  gan::TrainConfig config;
  nn::Checkpoint resume;
  if (args->Has("resume")) {
    auto ckpt = nn::ReadCheckpoint(args->Get("resume"));
    if (!ckpt.ok()) return Fail(err, ckpt.status());
    auto c = gan::ConfigFromCheckpoint(*ckpt);
    if (!c.ok()) return Fail(err, c.status());
    config = *c;
    resume = *std::move(ckpt);
  } else {
    auto c = TrainConfigFromArgs(*args, synthetic);
    if (!c.ok()) return Fail(err, c.status());
    config = *std::move(c);
  }
  auto epochs = args->GetInt("epochs", config.epochs);
  if (!epochs.ok() || *epochs < 0) {
    err << "error: --epochs must be a non-negative integer\n";
    return 2;
  }
  config.epochs = *epochs;
  auto patience = args->GetInt("patience", config.patience);
  if (!patience.ok() || *patience < 0) {
    err << "error: --patience must be a non-negative integer\n";
    return 2;
  }
  config.patience = *patience;
  if (synthetic) config.units = "metres";  // synthetic data has no raw units
  if (auto s = config.Validate(); !s.ok()) return Fail(err, s);
  out << "config: " << config.ToJson().Dump(2) << "\n";

  auto data = LoadData(*args, config, *fold, *validation_subject);
  if (!data.ok()) return Fail(err, data.status());
  if (!args->Has("resume") && config.exact_bones) {
    SetDefaultBones(data->geo, data->split.train, &config);
    if (auto s = config.Validate(); !s.ok()) return Fail(err, s);
    out << "exact bones: rest lengths (m) of the training followers' median skeleton:";
    for (float v : config.generator.rest_bones) out << absl::StrFormat(" %.3f", v);
    out << "\n";
  }
  for (const std::string& u : data->geo.unnormalised) out << "cannot normalise: " << u << "\n";
  out << absl::StrFormat("data: %s, %d train / %d validation / %d test sequences (%s)\n",
                         data->split.name, data->split.train.size(), data->split.validation.size(),
                         data->split.test.size(), data->geo.units);
  auto trainer = gan::Trainer::Create(config);
  if (!trainer.ok()) return Fail(err, trainer.status());
  gan::Trainer& t = **trainer;
  gan::EarlyStopping es;
  const std::string dir = args->Get("out");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Fail(err, absl::InternalError("cannot create " + dir + ": " + ec.message()));
  const std::string best_path = dir + "/best.safetensors";
  if (args->Has("resume")) {
    if (auto s = t.Restore(resume); !s.ok()) return Fail(err, s);
    auto e = gan::EarlyStopping::FromMetadata(resume.metadata);
    if (!e.ok()) return Fail(err, e.status());
    es = *e;
    out << "resumed at epoch " << t.epoch() << "\n";
    // The best-validation checkpoint so far lives beside the resumed one.
    const std::filesystem::path from =
        std::filesystem::path(args->Get("resume")).parent_path() / "best.safetensors";
    if (es.best_epoch > 0 && std::filesystem::exists(from) && !std::filesystem::exists(best_path)) {
      std::filesystem::copy_file(from, best_path, ec);
      if (ec)
        return Fail(err, absl::InternalError("cannot copy " + from.string() + ": " + ec.message()));
    }
  }
  std::ofstream log(dir + "/log.jsonl", std::ios::app);
  if (!log) return Fail(err, absl::InternalError("cannot open " + dir + "/log.jsonl"));

  TrainTimes times;
  const auto wall_start = std::chrono::steady_clock::now();
  if (auto s = TrainEpochs(config, *data, dir, args->Has("quiet"), &t, &es, log, out, &times);
      !s.ok()) {
    return Fail(err, s);
  }
  if (auto s = Save(t, es, dir + "/last.safetensors", data->geo.units); !s.ok())
    return Fail(err, s);
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  out << absl::StrFormat(
      "trained %d epochs (to epoch %d, %s) in %.0f s wall, %.0f s CPU in the epochs\n",
      times.trained, t.epoch(),
      es.Converged(config.patience) ? "converged" : (config.patience > 0 ? "epoch limit" : "fixed"),
      wall, times.cpu_seconds);
  if (auto s = ReportAfterTraining(config, *data, t, es, dir, wall, times, log, out); !s.ok()) {
    return Fail(err, s);
  }
  return 0;
}

}  // namespace mixmatch::tools
