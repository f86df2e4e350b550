// mixmatch-server: parses flags, wires the server, handles signals (SIGHUP reloads the models
// in the background, SIGTERM / SIGINT drain and stop within --drain-timeout plus
// kShutdownGrace, whatever is still loading or generating).
#include <csignal>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "server/flags.h"
#include "server/server.h"
#include "spdlog/spdlog.h"

// After the drain, how long Shutdown may wait for a running reload or Generate before the
// process exits without it (the jobs database is safe against that, as against kill -9).
constexpr absl::Duration kShutdownGrace = absl::Seconds(3);

int main(int argc, char** argv) {
  using mixmatch::server::ParseServerFlags;
  auto flags = ParseServerFlags(std::vector<std::string>(argv + 1, argv + argc));
  if (!flags.ok()) {
    std::cerr << "error: " << flags.status().message() << "\n(see --help)\n";
    return 2;
  }
  if (flags->help) {
    std::cout << mixmatch::server::ServerFlagsHelp();
    return 0;
  }
  spdlog::set_level(spdlog::level::from_str(flags->log_level));
  // Debian's abseil is built with the mutex deadlock graph on (it costs ~5% of the server's
  // CPU under streaming load); the tests keep it, the binary turns it off.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  // Signals go to one thread that waits for them; block them before any thread starts.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGHUP);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  auto server = mixmatch::server::ReactionServer::Start(flags->options);
  if (!server.ok()) {
    spdlog::critical("{}", server.status().ToString());
    return 1;
  }
  mixmatch::server::ReactionServer* s = server->get();
  const absl::Duration drain = flags->options.streams.drain_timeout;
  std::thread signals([s, set, drain] {
    for (;;) {
      int sig = 0;
      if (sigwait(&set, &sig) != 0) continue;
      if (sig == SIGHUP) {
        spdlog::info("SIGHUP: reloading models");
        s->ReloadInBackground();
        continue;
      }
      spdlog::info("{}: draining", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      auto stopped = std::make_shared<absl::Notification>();
      std::thread([stopped, drain] {
        if (stopped->WaitForNotificationWithTimeout(drain + kShutdownGrace)) return;
        spdlog::error(
            "shutdown: still waiting {} after the signal (a model load or Generate is "
            "running); exiting without it",
            absl::FormatDuration(drain + kShutdownGrace));
        spdlog::shutdown();
        std::_Exit(1);
      }).detach();
      s->Drain(drain);
      s->Shutdown();
      stopped->Notify();
      return;
    }
  });
  s->Wait();
  signals.join();
  return 0;
}
