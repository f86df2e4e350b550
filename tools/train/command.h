// What every mixmatch-train command shares: the command line preamble (parse, --help, usage
// errors), the failure exit, and the command table main.cc dispatches with.
//
// Exit codes: 0 ok, 1 failure ("error: MESSAGE" on stderr), 2 usage error.
#ifndef MIXMATCH_TOOLS_TRAIN_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_COMMAND_H_

#include <optional>
#include <ostream>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/util/command_line.h"

namespace mixmatch::tools {

// A command's parsed arguments (model/util/command_line.h: the grammar all programs share).
using Args = ParsedArgs;

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

// "error: MESSAGE" on `err`; returns kExitFailure.
int Fail(std::ostream& err, const absl::Status& s);

// "1,2,3" -> {1, 2, 3} (empty entries skipped); InvalidArgument naming a non-integer entry.
absl::StatusOr<std::vector<int>> ParseIntList(const std::string& s);

// A wall time for progress lines: "1h05m" or "3m20s".
std::string Duration(double seconds);

struct CommandLine {
  std::optional<Args> args;  // absent: return exit_code at once
  int exit_code = kExitOk;
};

// Parses a command's argv (ParsedArgs::Parse; "help" is always a switch). --help prints `usage` on
// `out` (exit 0); a bad command line prints "error: ..." and `usage` on `err` (exit 2).
CommandLine ParseCommandLine(const std::vector<std::string>& argv,
                             std::set<std::string> value_options, std::set<std::string> flags,
                             const char* usage, std::ostream& out, std::ostream& err);

// One command of mixmatch-train: `run` gets the words after the command's name.
struct Command {
  const char* name;
  const char* synopsis;  // how the usage lists it, e.g. "data stats|export"
  const char* summary;
  int (*run)(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);
};

// Every command, in the order the usage lists them.
const std::vector<Command>& Commands();

// mixmatch-train itself: argv[0] names the command ("help" or --help prints the usage).
int RunMixmatchTrain(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_COMMAND_H_
