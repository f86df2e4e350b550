// `mixmatch-train train ...`: trains the GAN on one SBU fold (or on synthetic data).
//
//   mixmatch-train train --sbu DIR --fold K --out DIR [--config FILE] [--epochs N]
//                        [--resume CHECKPOINT] [--synthetic] [--quiet]
//
// The config file is JSON (gan::TrainConfig; every missing field keeps its documented default);
// the effective config is printed and stored in every checkpoint. Data: the paper's six SBU
// classes (config class_ids) in raw SBU units after the reference normalisation, split
// leave-one-subject-out (fold K = test subject, validation = the next subject). --synthetic
// replaces SBU with the seeded two-class synthetic set (metres; class_ids must be 1, 2).
//
// Writes to --out: log.jsonl (one JSON object per epoch: losses, sequences/s; validation AFD
// per class every validate_every epochs; a final "test" record), ckpt-EEEEEE.safetensors every
// checkpoint_every epochs and last.safetensors at the end (F32, with optimiser state; --resume
// continues from one bit-identically).
#ifndef MIXMATCH_TOOLS_TRAIN_TRAIN_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_TRAIN_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/gan/trainer.h"
#include "tools/train/command.h"

namespace mixmatch::tools {

// The training config of a command: the JSON file of --config (missing fields keep their
// defaults), else the defaults, adapted to the two synthetic classes when `synthetic`.
absl::StatusOr<gan::TrainConfig> TrainConfigFromArgs(const Args& args, bool synthetic);

// argv excludes "train". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunTrainCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_TRAIN_COMMAND_H_
