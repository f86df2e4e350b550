// `mixmatch-train export ...`: a training checkpoint to a shipped model folder.
//
//   mixmatch-train export --checkpoint TRAIN.safetensors --sbu DIR --holdout K --out DIR
//                         [--name NAME] [--version V] [--recreate "COMMAND"]
//
// Writes to --out (the `<name>/<version>/` folder that server/model_registry.h loads):
//   model.safetensors  the generator only, float16, metadata "config", "units", "epoch"
//   card.json          name, version, class_names, fps, the config, the data (split, the ids of
//                      the validation sequences), the validation AFD per class measured with
//                      the float16 weights (and the nearest-neighbour baseline's), one mix and
//                      one negative-label example summarised, and the command that recreates it
//   README.md          the same as a readable model card
// The validation sequences are those with subject K (the split of `train --holdout K`).
#ifndef MIXMATCH_TOOLS_TRAIN_EXPORT_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_EXPORT_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "export". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunExportCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_EXPORT_COMMAND_H_
