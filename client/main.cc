// mixmatch: the command-line client (see cli.h).
#include <iostream>
#include <string>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "client/cli.h"

int main(int argc, char** argv) {
  // Debian's abseil is built with the mutex deadlock graph on; the binary turns it off (the
  // load generator's own CPU competes with the server it measures).
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  return mixmatch::client::RunCli(std::vector<std::string>(argv + 1, argv + argc), std::cout,
                                  std::cerr);
}
