// The mixmatch-server binary as a subprocess: --help, --port 0, SIGHUP and SIGTERM.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>
#include <vector>

#include "gtest/gtest.h"
#include "model/util/file.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// Starts the server binary with `flags` (its output to `log`) and returns its pid; *port gets
// the gRPC port once the log says it listens and serves its models (0 if it did not within
// 4 s).
pid_t StartServerBinary(const std::string& log, const std::vector<std::string>& flags, int* port) {
  // Everything the child needs is prepared before fork (only exec-safe calls after it).
  std::vector<const char*> argv = {MIXMATCH_SERVER_BIN};
  for (const std::string& f : flags) argv.push_back(f.c_str());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    execv(MIXMATCH_SERVER_BIN, const_cast<char* const*>(argv.data()));
    _exit(127);
  }
  *port = 0;
  std::smatch m;
  for (int i = 0; i < 400 && *port == 0 && pid > 0; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
    const std::string text = Slurp(log);
    if (std::regex_search(text, m, std::regex("listening on 127.0.0.1:([0-9]+)")) &&
        text.find("models serving: 1") != std::string::npos) {
      *port = std::stoi(m[1]);
    }
  }
  return pid;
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
  int port = 0;
  const pid_t pid = StartServerBinary(log,
                                      {"--port=0", "--host=127.0.0.1", "--metrics-port=-1",
                                       "--models=" + root, "--drain-timeout=2s"},
                                      &port);
  ASSERT_GT(pid, 0);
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

// The resident set of process `pid` in bytes (VmRSS).
int64_t RssBytes(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return -1;
}

// Oversized messages are refused without keeping their memory: ten rejected 100 MiB requests
// leave the server within a few MB of its size before them (it used to keep 35-76 MB per
// message).
TEST(ServerBinary, RejectedHugeMessagesDoNotKeepTheirMemory) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  // The sanitizers' allocators keep freed memory (ASan's quarantine, TSan's shadow): the
  // server's RSS measures them, not glibc's heap, in this flavour.
  GTEST_SKIP() << "RSS is not the server's own under a sanitizer";
#endif
  const std::string root = TempDir("binary_rss");
  WriteTinyModel(root, "tiny", "1", 1);
  const std::string log = root + "/server.log";
  int port = 0;
  const pid_t pid =
      StartServerBinary(log, {"--port=0", "--metrics-port=-1", "--models=" + root}, &port);
  ASSERT_GT(pid, 0);
  ASSERT_GT(port, 0) << Slurp(log);
  auto stub = pb::Reaction::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  auto generate = [&](int floats) {
    pb::GenerateRequest req;
    req.mutable_model()->set_name("tiny");
    req.mutable_label()->add_class_names("pushing");
    req.add_leader()->mutable_positions()->Resize(floats, 0.5f);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    pb::GenerateResponse resp;
    return stub->Generate(&ctx, req, &resp);
  };
  // Warm up: the first calls allocate the server's steady buffers.
  for (int i = 0; i < 3; ++i) EXPECT_EQ(generate(45).error_code(), grpc::StatusCode::OK);
  EXPECT_EQ(generate(2 << 20).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);  // 8 MiB
  absl::SleepFor(absl::Milliseconds(200));
  const int64_t before = RssBytes(pid);
  for (int i = 0; i < 10; ++i) {
    const grpc::Status s = generate(25 << 20);  // 100 MiB
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  }
  EXPECT_EQ(generate(45).error_code(), grpc::StatusCode::OK);
  // The server trims its free heap once a second: wait for a trim (up to 10 s on a busy
  // machine; the bug kept 350 MB or more for good).
  int64_t after = RssBytes(pid);
  for (int i = 0; i < 40 && after - before >= (8 << 20); ++i) {
    absl::SleepFor(absl::Milliseconds(250));
    after = RssBytes(pid);
  }

  ASSERT_GT(before, 0);
  EXPECT_LT(after - before, 8 << 20) << "RSS before " << before << " after " << after;
  std::cout << "server RSS before " << before / 1024 << " KiB, after ten rejected 100 MiB "
            << "messages " << after / 1024 << " KiB\n";
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  std::filesystem::remove_all(root);
}

// SIGHUP's reload runs off the signal thread, and SIGTERM ends the process within
// --drain-timeout plus a small constant even while that reload hangs: here on a tokens file
// that became a FIFO nobody writes to (the same as a stalled network file system).
TEST(ServerBinary, SigtermIsBoundedWhileAReloadHangs) {
  const std::string root = TempDir("binary_hang");
  WriteTinyModel(root, "tiny", "1", 1);
  const std::string log = root + "/server.log";
  const std::string tokens = root + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "t0\n").ok());
  int port = 0;
  const pid_t pid = StartServerBinary(log,
                                      {"--port=0", "--metrics-port=-1", "--models=" + root,
                                       "--tokens-file=" + tokens, "--drain-timeout=1s"},
                                      &port);
  ASSERT_GT(pid, 0);
  ASSERT_GT(port, 0) << Slurp(log);
  ASSERT_EQ(unlink(tokens.c_str()), 0);
  ASSERT_EQ(mkfifo(tokens.c_str(), 0600), 0);
  ASSERT_EQ(kill(pid, SIGHUP), 0);  // the reload blocks opening the FIFO
  for (int i = 0; i < 200 && Slurp(log).find("SIGHUP") == std::string::npos; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_EQ(kill(pid, SIGHUP), 0);  // the signal thread is free: a second one is logged too
  for (int i = 0; i < 200; ++i) {
    const std::string text = Slurp(log);
    if (text.find("SIGHUP") != text.rfind("SIGHUP")) break;
    absl::SleepFor(absl::Milliseconds(10));
  }
  const std::string text = Slurp(log);
  EXPECT_NE(text.find("SIGHUP"), text.rfind("SIGHUP")) << text;
  // The reload runs on a work thread: wait until it has the FIFO open for reading (a writer's
  // non-blocking open succeeds only then), and hold that writer open without writing, so the
  // reload's read blocks until the end of the test.
  int writer = -1;
  for (int i = 0; i < 1000 && writer < 0; ++i) {
    writer = ::open(tokens.c_str(), O_WRONLY | O_NONBLOCK);
    if (writer < 0) absl::SleepFor(absl::Milliseconds(10));
  }
  ASSERT_GE(writer, 0) << "the reload never opened the tokens FIFO\n" << Slurp(log);
  const absl::Time sent = absl::Now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  pid_t done = 0;
  while ((done = waitpid(pid, &status, WNOHANG)) == 0 && absl::Now() - sent < absl::Seconds(20)) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  const absl::Duration took = absl::Now() - sent;
  if (done == 0) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
  }
  ASSERT_EQ(done, pid) << "still running 20 s after SIGTERM\n" << Slurp(log);
  // Drain 1 s (nothing running) + the 3 s grace of server/main.cc, with room for a slow machine.
  EXPECT_LT(took, absl::Seconds(7)) << Slurp(log);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_NE(Slurp(log).find("exiting without it"), std::string::npos) << Slurp(log);
  close(writer);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace mixmatch::testing
