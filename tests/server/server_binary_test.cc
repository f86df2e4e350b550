// The mixmatch-server binary as a subprocess: --help, --port 0, SIGHUP and SIGTERM.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <regex>
#include <sstream>

#include "gtest/gtest.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

TEST(ServerBinary, HelpListsEveryFlagWithItsDefault) {
  FILE* p = popen(MIXMATCH_SERVER_BIN " --help", "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof(buf), p)) > 0;) out.append(buf, n);
  EXPECT_EQ(pclose(p), 0);
  for (const char* flag :
       {"--port", "--models", "--metrics-port", "--max-batch", "--max-batch-wait", "--idle-timeout",
        "--max-sessions", "--stream-queue", "--drain-timeout", "--log-level", "--step-priority"}) {
    EXPECT_NE(out.find(flag), std::string::npos) << flag;
  }
  EXPECT_NE(out.find("(default: 50051)"), std::string::npos);
  EXPECT_NE(out.find("(default: 9464)"), std::string::npos);
}

TEST(ServerBinary, BadFlagIsAUsageError) {
  EXPECT_EQ(WEXITSTATUS(system(MIXMATCH_SERVER_BIN " --bogus=1 2>/dev/null")), 2);
  EXPECT_EQ(WEXITSTATUS(system(MIXMATCH_SERVER_BIN " --port=-5 2>/dev/null")), 2);
  EXPECT_EQ(WEXITSTATUS(system(MIXMATCH_SERVER_BIN " --step-priority=high 2>/dev/null")), 2);
}

TEST(ServerBinary, PortZeroIsLoggedAndSigtermDrains) {
  const std::string root = TempDir("binary");
  WriteTinyModel(root, "tiny", "1", 1);
  const std::string log = root + "/server.log";
  // Everything the child needs is prepared before fork (only exec-safe calls after it).
  const std::string models = "--models=" + root;
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    execl(MIXMATCH_SERVER_BIN, MIXMATCH_SERVER_BIN, "--port=0", "--host=127.0.0.1",
          "--metrics-port=-1", models.c_str(), "--drain-timeout=2s", static_cast<char*>(nullptr));
    _exit(127);
  }
  int port = 0;
  std::smatch m;
  for (int i = 0; i < 400 && port == 0; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
    const std::string text = Slurp(log);
    if (std::regex_search(text, m, std::regex("listening on 127.0.0.1:([0-9]+)")) &&
        text.find("models serving: 1") != std::string::npos) {
      port = std::stoi(m[1]);
    }
  }
  ASSERT_GT(port, 0) << Slurp(log);
  auto stub = pb::Reaction::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  const StreamResult r = StreamAll(stub.get(), Config("tiny", OneHot(6, 0)), SyntheticLeader(5));
  EXPECT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.frames.size(), 5u);
  ASSERT_EQ(kill(pid, SIGHUP), 0);  // reload
  for (int i = 0; i < 200 && Slurp(log).find("SIGHUP") == std::string::npos; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::string text = Slurp(log);
  EXPECT_NE(text.find("session start"), std::string::npos);
  EXPECT_NE(text.find("session end"), std::string::npos);
  EXPECT_NE(text.find("model load name=tiny version=1 ok"), std::string::npos);
  EXPECT_NE(text.find("SIGHUP: reloading"), std::string::npos);
  EXPECT_NE(text.find("SIGTERM: draining"), std::string::npos);
  EXPECT_NE(text.find("server stopped"), std::string::npos);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace mixmatch::testing
