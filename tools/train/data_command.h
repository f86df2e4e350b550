// `mixmatch-train data ...`: data set statistics and export.
#ifndef MIXMATCH_TOOLS_TRAIN_DATA_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_DATA_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::tools {

// argv excludes "data". Returns the process exit code (0 ok, 1 failure, 2 usage); writes results
// to `out` and errors to `err`.
int RunDataCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_DATA_COMMAND_H_
