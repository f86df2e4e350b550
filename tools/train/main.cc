// mixmatch-train: offline tools (data inspection; training and evaluation as they land).
#include <iostream>
#include <string>
#include <vector>

#include "tools/train/bench_command.h"
#include "tools/train/data_command.h"
#include "tools/train/evaluate_command.h"
#include "tools/train/export_command.h"
#include "tools/train/gallery_command.h"
#include "tools/train/generate_command.h"
#include "tools/train/motion_command.h"
#include "tools/train/recognizer_command.h"
#include "tools/train/reproduce_command.h"
#include "tools/train/train_command.h"

namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train COMMAND ...\n"
    "commands:\n"
    "  data stats|export   inspect and export the SBU data set (mixmatch-train data --help)\n"
    "  train               train the GAN on one SBU fold (mixmatch-train train --help)\n"
    "  generate            a follower's reaction from a checkpoint (generate --help)\n"
    "  bench               training throughput and phase profile (bench --help)\n"
    "  export              a training checkpoint to a shipped model folder (export --help)\n"
    "  evaluate            metrics of a generator on a fold (evaluate --help)\n"
    "  motion              geometry and motion quality of a model; --headings (motion --help)\n"
    "  gallery             GIFs and strips of a model's followers on validation leaders\n"
    "  recognizer          train the FID feature network (recognizer --help)\n"
    "  reproduce           the paper's SBU tables over the folds, resumable (reproduce --help)\n"
    "exit codes: 0 ok, 1 failure, 2 usage error\n";

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty()) {
    std::cerr << kUsage;
    return 2;
  }
  const std::string cmd = args[0];
  args.erase(args.begin());
  if (cmd == "data") return mixmatch::tools::RunDataCommand(args, std::cout, std::cerr);
  if (cmd == "train") return mixmatch::tools::RunTrainCommand(args, std::cout, std::cerr);
  if (cmd == "export") return mixmatch::tools::RunExportCommand(args, std::cout, std::cerr);
  if (cmd == "bench") return mixmatch::tools::RunBenchCommand(args, std::cout, std::cerr);
  if (cmd == "generate") return mixmatch::tools::RunGenerateCommand(args, std::cout, std::cerr);
  if (cmd == "motion") return mixmatch::tools::RunMotionCommand(args, std::cout, std::cerr);
  if (cmd == "gallery") return mixmatch::tools::RunGalleryCommand(args, std::cout, std::cerr);
  if (cmd == "evaluate") return mixmatch::tools::RunEvaluateCommand(args, std::cout, std::cerr);
  if (cmd == "recognizer") return mixmatch::tools::RunRecognizerCommand(args, std::cout, std::cerr);
  if (cmd == "reproduce") return mixmatch::tools::RunReproduceCommand(args, std::cout, std::cerr);
  if (cmd == "--help" || cmd == "help") {
    std::cout << kUsage;
    return 0;
  }
  std::cerr << "error: unknown command '" << cmd << "'\n" << kUsage;
  return 2;
}
