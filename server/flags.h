// Command-line flags of mixmatch-server: every ServerOptions field is a flag with its default
// shown by --help. Accepted forms: --name=value and --name value.
#ifndef MIXMATCH_SERVER_FLAGS_H_
#define MIXMATCH_SERVER_FLAGS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/server.h"

namespace mixmatch::server {

struct ServerFlags {
  ServerOptions options;
  std::string log_level = "info";  // default info: trace, debug, info, warn, error, off
  bool help = false;               // --help was given
};

// InvalidArgument naming the flag for an unknown flag, a missing or malformed value.
absl::StatusOr<ServerFlags> ParseServerFlags(const std::vector<std::string>& args);
// The --help text: usage and every flag with its default.
std::string ServerFlagsHelp();

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_FLAGS_H_
