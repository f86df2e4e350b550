#include "tools/train/bench_command.h"

#include "absl/strings/str_format.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/data/synthetic.h"
#include "model/gan/trainer.h"
#include "model/nn/allocator.h"
#include "model/util/file.h"
#include "tools/train/command.h"
#include "tools/train/train_command.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train bench (--sbu DIR [--fold K] | --synthetic) [--config FILE]\n"
    "                            [--epochs N] [--threads T] [--default-malloc]\n";

std::string Profile(const gan::EpochStats& s) {
  const double t = s.seconds > 0 ? s.seconds : 1;
  return absl::StrFormat(
      "%.1f seq/s  %.1f seq per CPU s  (G fwd %.0f%%  D step %.0f%%  G adv %.0f%%  G bwd %.0f%%)",
      s.sequences / t, s.cpu_seconds > 0 ? s.sequences / s.cpu_seconds : 0,
      100 * s.g_forward_seconds / t, 100 * s.d_step_seconds / t, 100 * s.g_adv_seconds / t,
      100 * s.g_backward_seconds / t);
}

}  // namespace

int RunBenchCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv, {"sbu", "fold", "config", "epochs", "threads"},
                             {"synthetic", "help", "default-malloc"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  // As train does, unless --default-malloc (to measure what the tuning buys).
  const bool tuned = !args->Has("default-malloc") && nn::TuneAllocatorForTraining();
  const bool synthetic = args->Has("synthetic");
  if (!synthetic && args->Get("sbu").empty()) {
    err << kUsage;
    return 2;
  }
  auto loaded = TrainConfigFromArgs(*args, synthetic);
  if (!loaded.ok()) return Fail(err, loaded.status());
  gan::TrainConfig config = *std::move(loaded);
  auto epochs = args->GetInt("epochs", 3);
  auto threads = args->GetInt("threads", config.threads);
  auto fold = args->GetInt("fold", 1);
  if (!epochs.ok() || *epochs < 2 || !threads.ok() || !fold.ok()) {
    err << "error: --epochs must be >= 2, --threads and --fold integers\n" << kUsage;
    return 2;
  }
  config.threads = *threads;
  if (auto s = config.Validate(); !s.ok()) return Fail(err, s);

  std::vector<MotionSequence> raw;
  if (synthetic) {
    SyntheticOptions o;
    o.sequences_per_class = 12;
    raw = GenerateSyntheticInteractions(o);
  } else {
    SbuOptions o;
    o.units = Units::kSbuRaw;
    o.classes = config.class_ids;
    auto ds = ReadSbuDataset(args->Get("sbu"), o);
    if (!ds.ok()) return Fail(err, ds.status());
    raw = std::move(ds->sequences);
  }
  if (raw.empty()) return Fail(err, absl::NotFoundError("no sequences"));
  auto spec = SpecForSkeleton(*raw[0].skeleton);
  if (!spec.ok()) return Fail(err, spec.status());
  std::vector<MotionSequence> seqs;
  for (const MotionSequence& s : raw) seqs.push_back(Normalize(s, *spec).motion);
  std::vector<int> train;
  if (synthetic) {
    for (int i = 0; i < static_cast<int>(seqs.size()); ++i) train.push_back(i);
  } else {
    auto split = LeaveOneSubjectOut(seqs, *fold);
    if (!split.ok()) return Fail(err, split.status());
    train = split->train;
  }
  auto trainer = gan::Trainer::Create(config);
  if (!trainer.ok()) return Fail(err, trainer.status());
  out << absl::StrFormat(
      "bench: %d training sequences, threads %d, %d epochs (first = warm-up), malloc %s\n",
      train.size(), config.threads, *epochs, tuned ? "tuned" : "default");
  gan::EpochStats sum;
  for (int e = 0; e < *epochs; ++e) {
    auto st = (*trainer)->TrainEpoch(seqs, train);
    if (!st.ok()) return Fail(err, st.status());
    out << absl::StrFormat("epoch %d: %s\n", st->epoch, Profile(*st)) << std::flush;
    if (e == 0) continue;
    sum.sequences += st->sequences;
    sum.seconds += st->seconds;
    sum.cpu_seconds += st->cpu_seconds;
    sum.g_forward_seconds += st->g_forward_seconds;
    sum.d_step_seconds += st->d_step_seconds;
    sum.g_adv_seconds += st->g_adv_seconds;
    sum.g_backward_seconds += st->g_backward_seconds;
  }
  out << "total: " << Profile(sum) << "\n";
  return 0;
}

}  // namespace mixmatch::tools
