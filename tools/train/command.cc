#include "tools/train/command.h"

#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "tools/train/bench_command.h"
#include "tools/train/data_command.h"
#include "tools/train/evaluate_command.h"
#include "tools/train/export_command.h"
#include "tools/train/gallery_command.h"
#include "tools/train/generate_command.h"
#include "tools/train/motion_command.h"
#include "tools/train/protocol_command.h"
#include "tools/train/recognizer_command.h"
#include "tools/train/reproduce_command.h"
#include "tools/train/train_command.h"

namespace mixmatch::tools {

int Fail(std::ostream& err, const absl::Status& s) {
  err << "error: " << s.message() << "\n";
  return kExitFailure;
}

absl::StatusOr<std::vector<int>> ParseIntList(const std::string& s) {
  std::vector<int> v;
  for (absl::string_view p : absl::StrSplit(s, ',', absl::SkipEmpty())) {
    int x = 0;
    if (!absl::SimpleAtoi(p, &x)) return absl::InvalidArgumentError(absl::StrCat("'", p, "'"));
    v.push_back(x);
  }
  return v;
}

std::string Duration(double s) {
  const int64_t t = static_cast<int64_t>(s + 0.5);
  if (t >= 3600) return absl::StrFormat("%dh%02dm", t / 3600, (t / 60) % 60);
  return absl::StrFormat("%dm%02ds", t / 60, t % 60);
}

CommandLine ParseCommandLine(const std::vector<std::string>& argv,
                             std::set<std::string> value_options, std::set<std::string> flags,
                             const char* usage, std::ostream& out, std::ostream& err) {
  flags.insert("help");
  CommandLine cl;
  FlagSpec spec;
  spec.values = std::move(value_options);
  spec.switches = std::move(flags);
  auto args = ParsedArgs::Parse(argv, spec);
  if (!args.ok()) {
    err << "error: " << args.status().message() << "\n" << usage;
    cl.exit_code = kExitUsage;
    return cl;
  }
  if (args->Has("help")) {
    out << usage;
    return cl;
  }
  cl.args = *std::move(args);
  return cl;
}

const std::vector<Command>& Commands() {
  static const std::vector<Command> kCommands = {
      {"data", "data stats|export",
       "inspect and export the SBU data set (mixmatch-train data --help)", RunDataCommand},
      {"train", "train", "train the GAN on one SBU fold (mixmatch-train train --help)",
       RunTrainCommand},
      {"generate", "generate", "a follower's reaction from a checkpoint (generate --help)",
       RunGenerateCommand},
      {"bench", "bench", "training throughput and phase profile (bench --help)", RunBenchCommand},
      {"export", "export", "a training checkpoint to a shipped model folder (export --help)",
       RunExportCommand},
      {"evaluate", "evaluate", "metrics of a generator on a fold (evaluate --help)",
       RunEvaluateCommand},
      {"motion", "motion", "geometry and motion quality of a model; --headings (motion --help)",
       RunMotionCommand},
      {"gallery", "gallery", "GIFs and strips of a model's followers on validation leaders",
       RunGalleryCommand},
      {"recognizer", "recognizer", "train the FID feature network (recognizer --help)",
       RunRecognizerCommand},
      {"reproduce", "reproduce",
       "the paper's SBU tables over the folds, resumable (reproduce --help)", RunReproduceCommand},
      {"protocol", "protocol",
       "honest and test-selected test AFD, 7 folds x seeds, 95% CI (protocol --help)",
       RunProtocolCommand},
  };
  return kCommands;
}

namespace {

std::string Usage() {
  std::string s = "usage: mixmatch-train COMMAND ...\ncommands:\n";
  for (const Command& c : Commands()) s += absl::StrFormat("  %-20s%s\n", c.synopsis, c.summary);
  return s + "exit codes: 0 ok, 1 failure, 2 usage error\n";
}

}  // namespace

int RunMixmatchTrain(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  if (argv.empty()) {
    err << Usage();
    return kExitUsage;
  }
  const std::string& name = argv[0];
  for (const Command& c : Commands()) {
    if (name == c.name) return c.run({argv.begin() + 1, argv.end()}, out, err);
  }
  if (name == "--help" || name == "help") {
    out << Usage();
    return kExitOk;
  }
  err << "error: unknown command '" << name << "'\n" << Usage();
  return kExitUsage;
}

}  // namespace mixmatch::tools
