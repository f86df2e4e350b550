// The `mixmatch` command line (minimal; the full client is issue 8):
//
//   mixmatch [--server HOST:PORT] [--timeout SECONDS] COMMAND [flags]
//     health [--service NAME]     prints the serving status; exit 0 only when SERVING
//     models                      one line per model version
//     stream --in FILE --model M [--version V] --label L --out FILE [--fps F] [--realtime]
//                                 replays the leader of FILE through StreamReaction, writes the
//                                 follower and prints frames, drops and latency percentiles
//
// --label: class names ("pushing", "shaking_hands=1,hugging=1") or N numbers ("0,1,0,0,0,0").
// Common flags: --token T (bearer token), --tls-ca FILE (TLS trusting this CA).
// Exit codes: 0 ok, 1 failure (RPC, file), 2 usage, 3 not serving (health).
#ifndef MIXMATCH_CLIENT_CLI_H_
#define MIXMATCH_CLIENT_CLI_H_

#include <ostream>
#include <string>
#include <vector>

namespace mixmatch::client {

// args excludes the program name. Returns the exit code.
int RunCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::client

#endif  // MIXMATCH_CLIENT_CLI_H_
