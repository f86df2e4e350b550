// Augmentation jobs across a crash: a mixmatch-server subprocess is killed with SIGKILL in the
// middle of a job and started again on the same --jobs-db; the job completes once, and its
// result equals an uninterrupted run with the same spec and seed.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "gtest/gtest.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

std::string ReadLog(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// A server subprocess; killed (SIGKILL) on destruction if still running.
class ServerProcess {
 public:
  ServerProcess(const std::string& root, const std::string& log,
                const std::vector<std::string>& extra)
      : log_(log) {
    std::vector<std::string> args = {MIXMATCH_SERVER_BIN,
                                     "--port=0",
                                     "--host=127.0.0.1",
                                     "--metrics-port=-1",
                                     "--models=" + root + "/models",
                                     "--jobs-db=" + root + "/jobs.db",
                                     "--job-lease=1s",
                                     "--log-level=info"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      execv(MIXMATCH_SERVER_BIN, argv.data());
      _exit(127);
    }
  }
  ~ServerProcess() { Kill(); }

  // The port once the log says the server listens and serves its model (0 on timeout).
  int WaitForPort(size_t log_from) {
    std::smatch m;
    for (int i = 0; i < 1000; ++i) {
      const std::string text = ReadLog(log_).substr(log_from);
      if (std::regex_search(text, m, std::regex("listening on 127.0.0.1:([0-9]+)")) &&
          text.find("models serving: 1") != std::string::npos) {
        return std::stoi(m[1]);
      }
      absl::SleepFor(absl::Milliseconds(10));
    }
    return 0;
  }
  void Kill() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
  }

 private:
  std::string log_;
  pid_t pid_ = -1;
};

std::unique_ptr<pb::Augmentation::Stub> Stub(int port) {
  return pb::Augmentation::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
}

pb::AugmentationSpec Spec() {
  pb::AugmentationSpec spec;
  spec.mutable_model()->set_name("tiny");
  spec.set_sequences_per_class(16);  // 96 samples, 6 batches
  pb::LeaderMotion* m = spec.mutable_uploaded()->add_motions();
  const Frames f = SyntheticLeader(20);
  for (int t = 0; t < f.rows(); ++t) *m->add_frames() = ToPose(f, t);
  spec.mutable_perturbations()->set_label_scale_jitter(0.3f);
  spec.mutable_perturbations()->set_mirror_probability(0.5f);
  spec.mutable_perturbations()->set_time_warp(0.25f);
  spec.mutable_perturbations()->set_joint_noise_metres(0.01f);
  spec.set_seed(2024);
  return spec;
}

pb::Job Submit(pb::Augmentation::Stub* stub, const std::string& request_id) {
  grpc::ClientContext ctx;
  pb::GenerateAugmentedSetRequest req;
  req.set_request_id(request_id);
  *req.mutable_spec() = Spec();
  pb::GenerateAugmentedSetResponse resp;
  const grpc::Status s = stub->GenerateAugmentedSet(&ctx, req, &resp);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return resp.job();
}

pb::Job Get(pb::Augmentation::Stub* stub, const std::string& id) {
  grpc::ClientContext ctx;
  pb::GetJobRequest req;
  req.set_id(id);
  pb::Job j;
  EXPECT_TRUE(stub->GetJob(&ctx, req, &j).ok());
  return j;
}

pb::Job WatchToEnd(pb::Augmentation::Stub* stub, const std::string& id) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  pb::WatchJobRequest req;
  req.set_id(id);
  auto reader = stub->WatchJob(&ctx, req);
  pb::Job j, last;
  while (reader->Read(&j)) last = j;
  EXPECT_TRUE(reader->Finish().ok());
  return last;
}

std::vector<pb::AugmentedSample> ReadAll(pb::Augmentation::Stub* stub, const std::string& id) {
  grpc::ClientContext ctx;
  pb::ReadResultsRequest req;
  req.set_id(id);
  auto reader = stub->ReadResults(&ctx, req);
  std::vector<pb::AugmentedSample> out;
  pb::AugmentedSample s;
  while (reader->Read(&s)) out.push_back(s);
  const grpc::Status st = reader->Finish();
  EXPECT_TRUE(st.ok()) << st.error_message();
  return out;
}

TEST(JobsBinary, KilledMidJobCompletesOnceAfterRestartWithTheSameResult) {
  const std::string root = TempDir("jobs_binary");
  WriteTinyModel(root + "/models", "tiny", "1", 3, /*online=*/false);
  const std::string log = root + "/server.log";

  std::string id;
  {
    // A slow first server: 150 ms after each batch, so the kill lands mid-job.
    ServerProcess first(root, log, {"--job-batch-delay=150ms"});
    const int port = first.WaitForPort(0);
    ASSERT_GT(port, 0) << ReadLog(log);
    auto stub = Stub(port);
    const pb::Job job = Submit(stub.get(), "crash-test");
    id = job.id();
    ASSERT_EQ(job.total_sequences(), 96);
    pb::Job now;
    for (int i = 0; i < 1000; ++i) {
      now = Get(stub.get(), id);
      if (now.done_sequences() >= 16) break;
      absl::SleepFor(absl::Milliseconds(5));
    }
    ASSERT_GE(now.done_sequences(), 16);
    ASSERT_LT(now.done_sequences(), 96) << "the job ended before the kill";
    EXPECT_EQ(now.state(), pb::JOB_STATE_RUNNING);
    first.Kill();  // SIGKILL: no drain, no clean-up
  }

  const size_t log_from = ReadLog(log).size();
  ServerProcess second(root, log, {});
  const int port = second.WaitForPort(log_from);
  ASSERT_GT(port, 0) << ReadLog(log);
  auto stub = Stub(port);
  // The resubmission from a retrying client finds the same job.
  const pb::Job again = Submit(stub.get(), "crash-test");
  EXPECT_EQ(again.id(), id);
  const pb::Job done = WatchToEnd(stub.get(), id);
  ASSERT_EQ(done.state(), pb::JOB_STATE_SUCCEEDED) << done.error() << ReadLog(log);
  EXPECT_EQ(done.attempts(), 2);  // once before the kill, once after
  EXPECT_EQ(done.done_sequences(), 96);
  const std::vector<pb::AugmentedSample> resumed = ReadAll(stub.get(), id);
  ASSERT_EQ(resumed.size(), 96u);
  for (int i = 0; i < 96; ++i) EXPECT_EQ(resumed[i].index(), i);

  // An uninterrupted run of the same spec and seed gives byte-identical samples.
  const pb::Job twin = Submit(stub.get(), "uninterrupted");
  ASSERT_NE(twin.id(), id);
  const pb::Job twin_done = WatchToEnd(stub.get(), twin.id());
  ASSERT_EQ(twin_done.state(), pb::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(twin_done.attempts(), 1);
  const std::vector<pb::AugmentedSample> clean = ReadAll(stub.get(), twin.id());
  ASSERT_EQ(clean.size(), resumed.size());
  for (size_t i = 0; i < clean.size(); ++i) {
    EXPECT_EQ(clean[i].SerializeAsString(), resumed[i].SerializeAsString()) << i;
  }
  // Completed once: the log has one success for the job.
  const std::string text = ReadLog(log);
  size_t n = 0;
  for (size_t at = text.find("job " + id + " succeeded"); at != std::string::npos;
       at = text.find("job " + id + " succeeded", at + 1)) {
    ++n;
  }
  EXPECT_EQ(n, 1u) << text;
  second.Kill();
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace mixmatch::testing
