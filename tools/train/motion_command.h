// `mixmatch-train motion`: the geometry and motion-quality figures of a model on one SBU
// validation subject (what `export` writes into a model card), and `--headings`, a model-free
// diagnostic of the normalisation: the nearest-neighbour baseline under each heading.
#ifndef MIXMATCH_TOOLS_TRAIN_MOTION_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_MOTION_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "motion". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunMotionCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_MOTION_COMMAND_H_
