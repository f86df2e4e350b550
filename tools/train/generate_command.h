// `mixmatch-train generate ...`: the follower's reaction to a leader's motion from a checkpoint.
//
//   mixmatch-train generate --checkpoint FILE (--in LEADER.json | --sbu DIR --id sXXsYY/CC/NNN)
//                           [--label 1,0,-1,...] [--out FILE]
//
// --in reads a JSON object with "leader": [[3J numbers] per frame] (the format of
// `mixmatch-train data export --format json`), in the checkpoint's units (metadata "units":
// "sbu_raw" for SBU models, as `data export --units raw`). --sbu/--id takes the leader of a data
// set sequence instead (and defaults the label to its class). --label gives the N label values
// in class_ids order: one-hot to match, several ones to mix, negative values to avoid a class,
// floats to scale. The leader is normalised as in training, the follower generated and mapped
// back to the input's coordinates; the output is motion JSON with both persons (stdout by
// default).
#ifndef MIXMATCH_TOOLS_TRAIN_GENERATE_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_GENERATE_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "generate". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunGenerateCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_GENERATE_COMMAND_H_
