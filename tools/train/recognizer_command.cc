#include "tools/train/recognizer_command.h"

#include <numeric>

#include "absl/strings/str_format.h"
#include "model/eval/recognizer.h"
#include "model/nn/checkpoint.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tools/train/command.h"
#include "tools/train/evaluate_command.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train recognizer (--sbu DIR | --synthetic) --out FILE [--fold K]\n"
    "                                 [--config FILE] [--epochs N] [--json]\n";

absl::StatusOr<eval::ClassMeans> Accuracy(const eval::Recognizer& r, const EvalData& d,
                                          const std::vector<int>& idx) {
  std::vector<Frames> motions;
  std::vector<int> classes;
  for (int i : idx) {
    motions.push_back(d.seqs[i].follower_frames());
    classes.push_back(d.seqs[i].class_id);
  }
  return eval::RecognitionAccuracy(r, motions, classes);
}

}  // namespace

int RunRecognizerCommand(const std::vector<std::string>& argv, std::ostream& out,
                         std::ostream& err) {
  auto cl = ParseCommandLine(argv, {"sbu", "out", "fold", "config", "epochs"},
                             {"synthetic", "json", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  const bool synthetic = args->Has("synthetic");
  if (args->Get("out").empty() || (!synthetic && args->Get("sbu").empty())) {
    err << kUsage;
    return 2;
  }
  eval::RecognizerConfig config;
  if (synthetic) config.class_ids = {1, 2};
  if (args->Has("config")) {
    auto text = ReadFileToString(args->Get("config"));
    if (!text.ok()) return Fail(err, text.status());
    auto j = Json::Parse(*text);
    if (!j.ok()) return Fail(err, j.status());
    auto c = eval::RecognizerConfig::FromJson(*j);
    if (!c.ok()) return Fail(err, c.status());
    config = *c;
  }
  auto epochs = args->GetInt("epochs", config.epochs);
  if (!epochs.ok() || *epochs < 0) {
    err << "error: --epochs must be a non-negative integer\n";
    return 2;
  }
  config.epochs = *epochs;
  auto fold = args->GetInt("fold", 0);
  if (!fold.ok() || (!synthetic && (*fold < 0 || *fold > kSbuSubjects))) {
    err << "error: --fold must be 1.." << kSbuSubjects << "\n" << kUsage;
    return 2;
  }
  const bool held_out = *fold > 0;
  auto data = LoadEvalData(args->Get("sbu"), synthetic, held_out ? *fold : 1, config.class_ids);
  if (!data.ok()) return Fail(err, data.status());
  std::vector<int> train = data->split.train;
  if (!held_out) {
    train.resize(data->seqs.size());
    std::iota(train.begin(), train.end(), 0);
  }
  eval::RecognizerTrainStats stats;
  auto r = eval::Recognizer::Train(config, data->seqs, train, &stats);
  if (!r.ok()) return Fail(err, r.status());
  nn::Checkpoint ckpt = r->ToCheckpoint();
  ckpt.metadata["units"] = data->raw_units ? "sbu_raw" : "metres";
  ckpt.metadata["trained_on"] = held_out ? data->split.name + " train" : "all sequences";
  if (auto s = nn::WriteCheckpoint(args->Get("out"), ckpt, nn::DType::kF32); !s.ok()) {
    return Fail(err, s);
  }
  Json report = Json::Object();
  report.set("config", config.ToJson());
  report.set("trained_on", ckpt.metadata["trained_on"]);
  report.set("train_sequences", static_cast<int>(train.size()));
  report.set("final_loss", stats.epoch_loss.empty() ? 0.0 : stats.epoch_loss.back());
  report.set("train_accuracy", stats.train_accuracy);
  report.set("seconds", stats.seconds);
  std::string text = absl::StrFormat(
      "recognizer: %d sequences (%s), %d epochs, final loss %.4f, train accuracy %.3f, %.1f s\n",
      train.size(), ckpt.metadata["trained_on"], config.epochs,
      stats.epoch_loss.empty() ? 0.0 : stats.epoch_loss.back(), stats.train_accuracy,
      stats.seconds);
  if (held_out) {
    for (const auto& [name, idx] :
         {std::pair<const char*, const std::vector<int>*>{"validation", &data->split.validation},
          {"test", &data->split.test}}) {
      if (idx->empty()) continue;
      auto acc = Accuracy(*r, *data, *idx);
      if (!acc.ok()) return Fail(err, acc.status());
      report.set(std::string(name) + "_accuracy", acc->mean_all);
      absl::StrAppendFormat(&text, "%s accuracy (real motion, %d sequences): %.3f\n", name,
                            idx->size(), acc->mean_all);
    }
  }
  absl::StrAppend(&text, "wrote ", args->Get("out"), "\n");
  if (args->Has("json")) {
    out << report.Dump(2) << "\n";
  } else {
    out << text;
  }
  return 0;
}

}  // namespace mixmatch::tools
