// Augmentation jobs across a crash: a mixmatch-server subprocess is killed with SIGKILL in the
// middle of a job and started again on the same --jobs-db; the job completes once, and its
// result equals an uninterrupted run with the same spec and seed. With PostgreSQL
// (tests/server/test_postgres.h): several servers on one queue run each job once, another
// replica finishes a killed one's job, and a database restart under load loses nothing.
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
#include "tests/server/test_postgres.h"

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
  // db: the --jobs-db (default: root/jobs.db, SQLite).
  ServerProcess(const std::string& root, const std::string& log,
                const std::vector<std::string>& extra, const std::string& db = "")
      : log_(log) {
    std::vector<std::string> args = {MIXMATCH_SERVER_BIN,
                                     "--port=0",
                                     "--host=127.0.0.1",
                                     "--metrics-port=-1",
                                     "--models=" + root + "/models",
                                     "--jobs-db=" + (db.empty() ? root + "/jobs.db" : db),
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

// per_class samples of each of the 6 classes (16 per batch).
pb::AugmentationSpec Spec(int per_class = 16) {
  pb::AugmentationSpec spec;
  spec.mutable_model()->set_name("tiny");
  spec.set_sequences_per_class(per_class);  // default 96 samples, 6 batches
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

pb::Job Submit(pb::Augmentation::Stub* stub, const std::string& request_id,
               const pb::AugmentationSpec& spec = Spec()) {
  grpc::ClientContext ctx;
  pb::GenerateAugmentedSetRequest req;
  req.set_request_id(request_id);
  *req.mutable_spec() = spec;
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

// How often `needle` occurs in `text`.
size_t Count(const std::string& text, const std::string& needle) {
  size_t n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

// N servers on one PostgreSQL queue, each with its own log.
struct Replicas {
  std::string root, url;
  std::vector<std::string> logs;
  std::vector<std::unique_ptr<ServerProcess>> servers;
  std::vector<std::unique_ptr<pb::Augmentation::Stub>> stubs;

  // Starts replica i (appending to its log); false when it does not come up.
  bool Start(size_t i, const std::vector<std::string>& extra) {
    if (logs.size() <= i) logs.resize(i + 1), servers.resize(i + 1), stubs.resize(i + 1);
    logs[i] = root + "/server" + std::to_string(i) + ".log";
    const size_t from = ReadLog(logs[i]).size();
    servers[i] = std::make_unique<ServerProcess>(root, logs[i], extra, url);
    const int port = servers[i]->WaitForPort(from);
    if (port == 0) return false;
    stubs[i] = Stub(port);
    return true;
  }
  // A folder with the tiny model and a fresh database `name` on the test PostgreSQL.
  bool Prepare(TestPostgres* pg, const std::string& name) {
    root = TempDir(name);
    WriteTinyModel(root + "/models", "tiny", "1", 3, /*online=*/false);
    auto created = pg->CreateDatabase(name);
    if (!created.ok()) {
      ADD_FAILURE() << created.status();
      return false;
    }
    url = *created;
    return true;
  }
  std::string AllLogs() const {
    std::string all;
    for (const std::string& l : logs) all += ReadLog(l);
    return all;
  }
};

TEST(JobsBinaryPostgres, ThreeServersSplitTwentyJobsAndRunEachOnce) {
  MIXMATCH_REQUIRE_POSTGRES(pg);
  Replicas r;
  ASSERT_TRUE(r.Prepare(pg, "jobs_pg_split"));
  // 50 ms after each batch: a job lasts long enough for all three to be busy at once.
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_TRUE(r.Start(i, {"--job-batch-delay=50ms", "--job-lease=2s"})) << r.AllLogs();
  }
  // Submitted round robin; each watched on the next replica and read on the one after.
  std::vector<std::string> ids;
  for (int j = 0; j < 20; ++j) {
    const pb::Job job =
        Submit(r.stubs[j % 3].get(), "split-" + std::to_string(j), Spec(/*per_class=*/4));
    ASSERT_FALSE(job.id().empty());
    ASSERT_EQ(job.total_sequences(), 24);
    ids.push_back(job.id());
  }
  // A retried submit on another replica finds the same job (idempotent across replicas).
  EXPECT_EQ(Submit(r.stubs[1].get(), "split-0", Spec(4)).id(), ids[0]);
  for (int j = 0; j < 20; ++j) {
    const pb::Job done = WatchToEnd(r.stubs[(j + 1) % 3].get(), ids[j]);
    ASSERT_EQ(done.state(), pb::JOB_STATE_SUCCEEDED) << done.error() << r.AllLogs();
    EXPECT_EQ(done.attempts(), 1);
    const std::vector<pb::AugmentedSample> out = ReadAll(r.stubs[(j + 2) % 3].get(), ids[j]);
    ASSERT_EQ(out.size(), 24u);
    for (int i = 0; i < 24; ++i) EXPECT_EQ(out[i].index(), i);
  }
  const std::string all = r.AllLogs();
  for (const std::string& id : ids) {
    EXPECT_EQ(Count(all, "job " + id + " started"), 1u) << id;  // never run twice
    EXPECT_EQ(Count(all, "job " + id + " succeeded"), 1u) << id;
  }
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_GT(Count(ReadLog(r.logs[i]), " succeeded: "), 0u) << "replica " << i << " ran nothing";
  }
  std::filesystem::remove_all(r.root);
}

TEST(JobsBinaryPostgres, AnotherReplicaFinishesAKilledReplicasJobWithTheSameResult) {
  MIXMATCH_REQUIRE_POSTGRES(pg);
  Replicas r;
  ASSERT_TRUE(r.Prepare(pg, "jobs_pg_kill"));
  // Replica 0 alone first, slow, so that it holds the job when it is killed.
  ASSERT_TRUE(r.Start(0, {"--job-batch-delay=150ms"})) << r.AllLogs();
  const pb::Job job = Submit(r.stubs[0].get(), "kill-test");
  ASSERT_EQ(job.total_sequences(), 96);
  pb::Job now;
  for (int i = 0; i < 1000; ++i) {
    now = Get(r.stubs[0].get(), job.id());
    if (now.done_sequences() >= 16) break;
    absl::SleepFor(absl::Milliseconds(5));
  }
  ASSERT_GE(now.done_sequences(), 16);
  ASSERT_LT(now.done_sequences(), 96) << "the job ended before the kill";
  ASSERT_TRUE(r.Start(1, {})) << r.AllLogs();  // up while replica 0 still holds the lease
  r.servers[0]->Kill();                        // SIGKILL
  const pb::Job done = WatchToEnd(r.stubs[1].get(), job.id());
  ASSERT_EQ(done.state(), pb::JOB_STATE_SUCCEEDED) << done.error() << r.AllLogs();
  EXPECT_EQ(done.attempts(), 2);  // replica 0's, then replica 1's after the lease expired
  const std::vector<pb::AugmentedSample> resumed = ReadAll(r.stubs[1].get(), job.id());
  ASSERT_EQ(resumed.size(), 96u);
  EXPECT_NE(ReadLog(r.logs[1]).find("job " + job.id() + " started: attempt 2"), std::string::npos)
      << r.AllLogs();
  // Byte-identical to an uninterrupted run of the same spec.
  const pb::Job twin = Submit(r.stubs[1].get(), "kill-test-twin");
  const pb::Job twin_done = WatchToEnd(r.stubs[1].get(), twin.id());
  ASSERT_EQ(twin_done.state(), pb::JOB_STATE_SUCCEEDED);
  const std::vector<pb::AugmentedSample> clean = ReadAll(r.stubs[1].get(), twin.id());
  ASSERT_EQ(clean.size(), resumed.size());
  for (size_t i = 0; i < clean.size(); ++i) {
    EXPECT_EQ(clean[i].SerializeAsString(), resumed[i].SerializeAsString()) << i;
  }
  EXPECT_EQ(Count(r.AllLogs(), "job " + job.id() + " succeeded"), 1u);
  std::filesystem::remove_all(r.root);
}

TEST(JobsBinaryPostgres, DatabaseRestartUnderLoadLosesNothing) {
  MIXMATCH_REQUIRE_POSTGRES(pg);
  Replicas r;
  ASSERT_TRUE(r.Prepare(pg, "jobs_pg_restart"));
  for (size_t i = 0; i < 2; ++i) {
    ASSERT_TRUE(r.Start(i, {"--job-batch-delay=100ms", "--job-lease=5s"})) << r.AllLogs();
  }
  std::vector<std::string> ids;
  for (int j = 0; j < 6; ++j) {
    ids.push_back(Submit(r.stubs[j % 2].get(), "restart-" + std::to_string(j), Spec(8)).id());
    ASSERT_FALSE(ids.back().empty());
  }
  for (int i = 0; i < 1000 && Get(r.stubs[0].get(), ids[0]).done_sequences() < 16; ++i) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  // The database goes away for two seconds in the middle of the work (fast shutdown: every
  // connection is cut), then comes back on the same data.
  ASSERT_TRUE(pg->Stop().ok());
  absl::SleepFor(absl::Seconds(2));
  ASSERT_TRUE(pg->Restart().ok());
  for (int j = 0; j < 6; ++j) {
    const pb::Job done = WatchToEnd(r.stubs[(j + 1) % 2].get(), ids[j]);
    ASSERT_EQ(done.state(), pb::JOB_STATE_SUCCEEDED) << done.error() << r.AllLogs();
    const std::vector<pb::AugmentedSample> out = ReadAll(r.stubs[j % 2].get(), ids[j]);
    ASSERT_EQ(out.size(), 48u);
    for (int i = 0; i < 48; ++i) EXPECT_EQ(out[i].index(), i);
  }
  const std::string all = r.AllLogs();
  EXPECT_NE(all.find("retrying"), std::string::npos) << "the restart went unnoticed";
  for (const std::string& id : ids) EXPECT_EQ(Count(all, "job " + id + " succeeded"), 1u) << id;
  std::filesystem::remove_all(r.root);
}

}  // namespace
}  // namespace mixmatch::testing
