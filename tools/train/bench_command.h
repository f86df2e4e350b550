// `mixmatch-train bench ...`: training throughput at the configured sizes, with a phase profile.
//
//   mixmatch-train bench (--sbu DIR [--fold K] | --synthetic) [--config FILE] [--epochs N]
//                        [--threads T]
//
// Trains N epochs (default 3; the first is a warm-up and is not counted) on the training
// sequences of the split `train` uses (fold K, default 1) and prints, per epoch and for the
// timed epochs together: sequences per wall second and per CPU second, and the share of wall
// time in G forward, D step, G adversarial pass and G backward (EpochStats). --threads
// overrides the config's threads.
#ifndef MIXMATCH_TOOLS_TRAIN_BENCH_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_BENCH_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "bench". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunBenchCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_BENCH_COMMAND_H_
