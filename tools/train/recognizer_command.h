// `mixmatch-train recognizer ...`: trains the recognition network of the FID features
// (model/eval/recognizer.h) on real follower motion and saves it.
//
//   mixmatch-train recognizer (--sbu DIR | --synthetic) --out FILE [--fold K] [--config FILE]
//                             [--epochs N] [--json]
//
// Without --fold it trains on every sequence of the classes (the convention of Action2Motion
// and ACTOR: one extractor trained on all real data). With --fold K it trains on the fold's
// training split only and reports accuracy on its validation and test splits (real motion), the
// recognizer's own held-out quality. The config file is JSON (eval::RecognizerConfig). Writes
// FILE (safetensors, F32, config in the metadata) and prints the training loss, accuracies and
// wall time.
#ifndef MIXMATCH_TOOLS_TRAIN_RECOGNIZER_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_RECOGNIZER_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "recognizer". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunRecognizerCommand(const std::vector<std::string>& argv, std::ostream& out,
                         std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_RECOGNIZER_COMMAND_H_
