// Augmentation jobs: the store (states, leases, idempotency, retention) on both backends
// (SQLite, and PostgreSQL when a server can be started: tests/server/test_postgres.h), spec
// validation, deterministic batched generation, and the Augmentation service end to end
// (submit, watch, read, resume, cancel) on an in-process gRPC server with a tiny model.
#include <sqlite3.h>

#include <array>
#include <atomic>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "model/util/json.h"
#include "server/jobs/augment_service.h"
#include "server/jobs/job_spec.h"
#include "server/jobs/job_store.h"
#include "tests/server/server_test_util.h"
#include "tests/server/test_postgres.h"

namespace mixmatch::testing {
namespace {

namespace jobs = ::mixmatch::server::jobs;

// Two synthetic leaders (metres) as an upload: no data set needed.
pb::AugmentationSpec UploadSpec(int per_class, uint64_t seed) {
  pb::AugmentationSpec spec;
  spec.mutable_model()->set_name("tiny");
  spec.set_sequences_per_class(per_class);
  for (int i = 0; i < 2; ++i) {
    pb::LeaderMotion* m = spec.mutable_uploaded()->add_motions();
    m->set_name("synthetic/" + std::to_string(i));
    const Frames f = SyntheticLeader(12 + 5 * i);
    for (int t = 0; t < f.rows(); ++t) *m->add_frames() = ToPose(f, t);
  }
  spec.mutable_perturbations()->set_label_scale_jitter(0.2f);
  spec.mutable_perturbations()->set_mirror_probability(0.5f);
  spec.mutable_perturbations()->set_time_warp(0.2f);
  spec.mutable_perturbations()->set_joint_noise_metres(0.005f);
  spec.set_seed(seed);
  return spec;
}

class JobsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = TempDir(std::string("jobs_") +
                    ::testing::UnitTest::GetInstance()->current_test_info()->name());
    WriteTinyModel(root_ + "/models", "tiny", "1", 7, /*online=*/false);
    registry_ = std::make_unique<server::ModelRegistry>(root_ + "/models");
    ASSERT_TRUE(registry_->Reload().ok());
    options_.db_path = root_ + "/jobs.db";
    options_.poll = absl::Milliseconds(20);
    options_.lease = absl::Seconds(2);
    options_.now_ms = [this] { return absl::ToUnixMillis(absl::Now()) + clock_offset_ms_.load(); };
  }
  void TearDown() override {
    Stop();
    std::filesystem::remove_all(root_);
  }
  void Start() {
    auto js = jobs::JobSystem::Create(options_, registry_.get(), &metrics_, nullptr, {});
    ASSERT_TRUE(js.ok()) << js.status();
    system_ = *std::move(js);
    grpc::ServerBuilder b;
    int port = 0;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    b.RegisterService(system_->service());
    server_ = b.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    system_->Start();
    stub_ = pb::Augmentation::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                                          grpc::InsecureChannelCredentials()));
  }
  void Stop() {
    if (system_ != nullptr) system_->Shutdown();
    if (server_ != nullptr) server_->Shutdown();
    server_.reset();
    system_.reset();
  }

  grpc::Status Submit(const pb::AugmentationSpec& spec, pb::GenerateAugmentedSetResponse* resp,
                      const std::string& request_id = "") {
    grpc::ClientContext ctx;
    pb::GenerateAugmentedSetRequest req;
    req.set_request_id(request_id);
    *req.mutable_spec() = spec;
    return stub_->GenerateAugmentedSet(&ctx, req, resp);
  }
  // Watches until the job finishes; returns every message.
  std::vector<pb::Job> Watch(const std::string& id) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    pb::WatchJobRequest req;
    req.set_id(id);
    auto reader = stub_->WatchJob(&ctx, req);
    std::vector<pb::Job> out;
    pb::Job j;
    while (reader->Read(&j)) out.push_back(j);
    const grpc::Status s = reader->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return out;
  }
  grpc::Status Read(const std::string& id, int64_t offset, int64_t limit,
                    std::vector<pb::AugmentedSample>* out) {
    grpc::ClientContext ctx;
    pb::ReadResultsRequest req;
    req.set_id(id);
    req.set_offset(offset);
    req.set_limit(limit);
    auto reader = stub_->ReadResults(&ctx, req);
    pb::AugmentedSample s;
    while (reader->Read(&s)) out->push_back(s);
    return reader->Finish();
  }

  std::string root_;
  std::unique_ptr<server::ModelRegistry> registry_;
  prometheus::Registry metrics_;
  jobs::JobsOptions options_;
  std::atomic<int64_t> clock_offset_ms_{0};
  std::unique_ptr<jobs::JobSystem> system_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<pb::Augmentation::Stub> stub_;
};

// The tests of the store's contract and of the service run on each backend: "sqlite" (a file
// in the test's folder) and "postgresql" (a fresh database on the shared test server).
class JobsBackendTest : public JobsTest, public ::testing::WithParamInterface<std::string> {
 protected:
  void SetUp() override {
    JobsTest::SetUp();
    if (GetParam() != "postgresql") return;
    MIXMATCH_REQUIRE_POSTGRES(pg);
    std::string name =
        absl::StrCat("jobs_", ::testing::UnitTest::GetInstance()->current_test_info()->name());
    for (char& c : name) c = std::isalnum(static_cast<unsigned char>(c)) ? std::tolower(c) : '_';
    auto url = pg->CreateDatabase(name);
    ASSERT_TRUE(url.ok()) << url.status();
    options_.db_path = *url;
  }
};
INSTANTIATE_TEST_SUITE_P(Backends, JobsBackendTest, ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

// ---------------------------------------------------------------------------------------------
// Store.

TEST_P(JobsBackendTest, StoreLeaseExpiryRequeuesWithAnotherAttempt) {
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  so.now_ms = options_.now_ms;
  so.max_attempts = 2;
  auto store = jobs::JobStore::Open(so);
  ASSERT_TRUE(store.ok()) << store.status();
  auto created = (*store)->Create("", "", UploadSpec(1, 1), 6, "1");
  ASSERT_TRUE(created.ok()) << created.status();
  const std::string id = created->first.id();
  EXPECT_EQ(created->first.state(), pb::JOB_STATE_QUEUED);

  auto a = (*store)->Claim("owner-a", absl::Seconds(10));
  ASSERT_TRUE(a.ok() && a->has_value());
  EXPECT_EQ((*a)->job.attempts(), 1);
  ASSERT_TRUE((*store)->AppendSamples(id, "owner-a", absl::Seconds(10), 0, {"x", "y"}).ok());
  // Nothing else to claim while the lease holds.
  auto none = (*store)->Claim("owner-b", absl::Seconds(10));
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  // Results are invisible while running.
  EXPECT_EQ((*store)->ReadSamples(id, 0, 0).status().code(), absl::StatusCode::kFailedPrecondition);

  clock_offset_ms_ = 11000;  // the lease expired: owner a is "dead"
  auto b = (*store)->Claim("owner-b", absl::Seconds(10));
  ASSERT_TRUE(b.ok() && b->has_value());
  EXPECT_EQ((*b)->job.attempts(), 2);
  EXPECT_EQ((*b)->done, 2);  // the stored batch survives
  // The old owner has lost the job.
  EXPECT_EQ((*store)->AppendSamples(id, "owner-a", absl::Seconds(10), 2, {"z"}).status().code(),
            absl::StatusCode::kAborted);
  EXPECT_EQ((*store)->Complete(id, "owner-a").code(), absl::StatusCode::kAborted);
  // Complete refuses an incomplete result.
  EXPECT_EQ((*store)->Complete(id, "owner-b").code(), absl::StatusCode::kFailedPrecondition);

  clock_offset_ms_ = 22000;  // lost again: attempts reached max_attempts = 2 -> FAILED
  auto c = (*store)->Claim("owner-c", absl::Seconds(10));
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE(c->has_value());
  auto j = (*store)->Get(id);
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->state(), pb::JOB_STATE_FAILED);
  EXPECT_NE(j->error().find("gave up after 2 attempts"), std::string::npos) << j->error();
}

TEST_P(JobsBackendTest, StoreIdempotentCreateAndCancelQueued) {
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  auto store = jobs::JobStore::Open(so);
  ASSERT_TRUE(store.ok());
  auto a = (*store)->Create("", "req-1", UploadSpec(1, 1), 6, "1");
  auto b = (*store)->Create("", "req-1", UploadSpec(1, 1), 6, "1");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->second);
  EXPECT_FALSE(b->second);
  EXPECT_EQ(a->first.id(), b->first.id());
  EXPECT_EQ((*store)->Create("", "req-1", UploadSpec(1, 2), 6, "1").status().code(),
            absl::StatusCode::kAlreadyExists);
  auto cancelled = (*store)->RequestCancel(a->first.id());
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->state(), pb::JOB_STATE_CANCELLED);
  auto list = (*store)->List(pb::JOB_STATE_CANCELLED, 10, "");
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 1u);
  EXPECT_TRUE((*list)[0].spec().uploaded().motions(0).frames().empty());  // stripped
  auto counts = (*store)->CountByState();
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ((*counts)[pb::JOB_STATE_CANCELLED], 1);
  EXPECT_EQ((*counts)[pb::JOB_STATE_QUEUED], 0);
}

// Idempotent submit under real concurrency: 8 threads over 4 stores (as 4 replicas) submit the
// same request id at once, 5 rounds with fresh ids; each round makes exactly one job, and every
// caller gets its id (one of them told it was created).
TEST_P(JobsBackendTest, StoreConcurrentSubmitsOfOneRequestIdMakeOneJob) {
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  std::vector<std::unique_ptr<jobs::JobStore>> stores;
  for (int k = 0; k < 4; ++k) {
    auto st = jobs::JobStore::Open(so);
    ASSERT_TRUE(st.ok()) << st.status();
    stores.push_back(*std::move(st));
  }
  for (int round = 0; round < 5; ++round) {
    const std::string request = absl::StrCat("same-", round);
    std::vector<absl::StatusOr<std::pair<pb::Job, bool>>> got(8, absl::UnknownError("unset"));
    std::atomic<int> ready{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < 8; ++t) {
      threads.emplace_back([&, t] {
        ++ready;
        while (ready.load() < 8) std::this_thread::yield();  // all at once
        got[t] = stores[t % 4]->Create("", request, UploadSpec(1, 1), 6, "1");
      });
    }
    for (auto& th : threads) th.join();
    int created = 0;
    for (int t = 0; t < 8; ++t) {
      ASSERT_TRUE(got[t].ok()) << "round " << round << " thread " << t << ": " << got[t].status();
      EXPECT_EQ(got[t]->first.id(), got[0]->first.id()) << "round " << round;
      created += got[t]->second;
    }
    EXPECT_EQ(created, 1) << "round " << round;
  }
  auto counts = stores[0]->CountByState();
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ((*counts)[pb::JOB_STATE_QUEUED], 5);
}

TEST_P(JobsBackendTest, StoreSurvivesReopen) {
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  std::string id;
  {
    auto store = jobs::JobStore::Open(so);
    ASSERT_TRUE(store.ok());
    auto a = (*store)->Create("", "", UploadSpec(1, 1), 6, "1");
    ASSERT_TRUE(a.ok());
    id = a->first.id();
  }
  auto store = jobs::JobStore::Open(so);
  ASSERT_TRUE(store.ok());
  auto j = (*store)->Get(id);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->spec().seed(), 1u);
  EXPECT_EQ(j->total_sequences(), 6);
}

TEST_P(JobsBackendTest, StoreJobsBelongToTheirSubmitter) {
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  auto store = jobs::JobStore::Open(so);
  ASSERT_TRUE(store.ok());
  const auto alice = jobs::Visibility::Of("alice"), bob = jobs::Visibility::Of("bob");
  auto a = (*store)->Create("alice", "req-1", UploadSpec(1, 1), 6, "1");
  // The same request id by another submitter is another job, even with another spec.
  auto b = (*store)->Create("bob", "req-1", UploadSpec(1, 2), 6, "1");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->second && b->second);
  EXPECT_NE(a->first.id(), b->first.id());
  EXPECT_EQ(a->first.submitted_by(), "alice");
  const std::string id = a->first.id();
  EXPECT_TRUE((*store)->Get(id, false, alice).ok());
  EXPECT_EQ((*store)->Get(id, false, bob).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ((*store)->RequestCancel(id, bob).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ((*store)->List(pb::JOB_STATE_UNSPECIFIED, 10, id, bob).status().code(),
            absl::StatusCode::kNotFound);  // not even as a page marker
  auto bobs = (*store)->List(pb::JOB_STATE_UNSPECIFIED, 10, "", bob);
  ASSERT_TRUE(bobs.ok());
  ASSERT_EQ(bobs->size(), 1u);
  EXPECT_EQ((*bobs)[0].id(), b->first.id());
  auto all = (*store)->List(pb::JOB_STATE_UNSPECIFIED, 10, "", jobs::Visibility::All());
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 2u);
  EXPECT_EQ((*store)->Get(id, false, alice)->state(),
            pb::JOB_STATE_QUEUED);  // bob cancelled nothing
}

// A database written by the version-1 schema (no submitter, request ids unique over all jobs)
// opens, migrated: its jobs are kept (submitter '') and request ids become per submitter.
TEST_F(JobsTest, StoreMigratesAVersion1Database) {
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(options_.db_path.c_str(), &db), SQLITE_OK);
    const char* v1 = R"sql(
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
INSERT INTO meta VALUES('schema_version', '1');
CREATE TABLE jobs(id TEXT PRIMARY KEY, request_id TEXT UNIQUE, spec BLOB NOT NULL,
  state INTEGER NOT NULL, total INTEGER NOT NULL, done INTEGER NOT NULL DEFAULT 0,
  attempts INTEGER NOT NULL DEFAULT 0, error TEXT NOT NULL DEFAULT '',
  created_ms INTEGER NOT NULL, started_ms INTEGER NOT NULL DEFAULT 0,
  finished_ms INTEGER NOT NULL DEFAULT 0, model_version TEXT NOT NULL,
  cancel_requested INTEGER NOT NULL DEFAULT 0, lease_owner TEXT NOT NULL DEFAULT '',
  lease_expires_ms INTEGER NOT NULL DEFAULT 0);
CREATE INDEX jobs_by_state ON jobs(state);
CREATE TABLE samples(job_id TEXT NOT NULL, idx INTEGER NOT NULL, sample BLOB NOT NULL,
  PRIMARY KEY(job_id, idx)) WITHOUT ROWID;
INSERT INTO jobs(id, request_id, spec, state, total, created_ms, model_version)
  VALUES('job-0000000000000001', 'old-req', x'', 1, 6, 1000, '1');
)sql";
    ASSERT_EQ(sqlite3_exec(db, v1, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
  }
  jobs::JobStoreOptions so;
  so.path = options_.db_path;
  auto store = jobs::JobStore::Open(so);
  ASSERT_TRUE(store.ok()) << store.status();
  auto old = (*store)->Get("job-0000000000000001", false, jobs::Visibility::Of(""));
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->request_id(), "old-req");
  EXPECT_EQ(old->state(), pb::JOB_STATE_QUEUED);
  EXPECT_EQ(old->submitted_by(), "");
  auto mine = (*store)->Create("carol", "old-req", UploadSpec(1, 1), 6, "1");
  ASSERT_TRUE(mine.ok()) << mine.status();
  EXPECT_TRUE(mine->second);
  // New jobs come after the old ones (rowids kept).
  auto list = (*store)->List(pb::JOB_STATE_UNSPECIFIED, 10, "");
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[1].id(), "job-0000000000000001");
  store->reset();
  EXPECT_TRUE(jobs::JobStore::Open(so).ok());  // version 2 now: opens again without migrating
}

TEST_F(JobsTest, StoreOpenFailsOnAnUnwritablePath) {
  jobs::JobStoreOptions so;
  so.path = root_ + "/no/such/dir/jobs.db";
  auto store = jobs::JobStore::Open(so);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(store.status().message().find(so.path), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Specs and generation.

// An unreachable PostgreSQL answers Unavailable after the retry window, naming the database
// without its password (no server needed).
TEST_F(JobsTest, StorePostgresUnreachableIsUnavailableWithoutThePassword) {
  jobs::JobStoreOptions so;
  so.path = "postgresql://alice:s3cret@/mixmatch?host=/nonexistent-mixmatch&port=1";
  so.unavailable_retry = absl::Milliseconds(300);
  const absl::Time start = absl::Now();
  auto store = jobs::JobStore::Open(so);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable) << store.status();
  EXPECT_EQ(std::string(store.status().message()).find("s3cret"), std::string::npos)
      << store.status();
  EXPECT_NE(std::string(store.status().message()).find("alice:***@"), std::string::npos)
      << store.status();
  EXPECT_GE(absl::Now() - start, absl::Milliseconds(300));  // it retried for the whole window
  EXPECT_EQ(jobs::JobStore::Redacted("postgres://u@h/db?sslmode=require&password=pw&x=1"),
            "postgres://u@h/db?sslmode=require&password=***&x=1");
  EXPECT_TRUE(jobs::JobStore::IsPostgresUrl("postgresql:///db"));
  EXPECT_FALSE(jobs::JobStore::IsPostgresUrl("/var/lib/mixmatch/postgresql.db"));
}

TEST_F(JobsTest, BadSpecsAreRejectedWithTheField) {
  jobs::SbuCache sbu;
  jobs::JobLimits limits;
  limits.max_sequences = 100;
  auto code = [&](const pb::AugmentationSpec& s) {
    return jobs::ResolveSpec(s, *registry_, limits, &sbu).status();
  };
  auto expect = [&](const pb::AugmentationSpec& s, absl::StatusCode c, const std::string& field) {
    const absl::Status st = code(s);
    EXPECT_EQ(st.code(), c) << st;
    EXPECT_NE(st.message().find(field), std::string::npos) << st;
  };
  pb::AugmentationSpec s = UploadSpec(1, 1);
  EXPECT_TRUE(code(s).ok()) << code(s);

  pb::AugmentationSpec bad = s;
  bad.mutable_model()->set_name("nope");
  expect(bad, absl::StatusCode::kNotFound, "spec.model");
  bad = s;
  bad.mutable_model()->set_version("9");
  expect(bad, absl::StatusCode::kNotFound, "spec.model");
  bad = s;
  bad.mutable_model()->clear_name();
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.model.name");
  bad = s;
  bad.set_sequences_per_class(0);  // empty
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.labels");
  bad = s;
  bad.add_labels()->mutable_label()->add_values(1);  // both forms
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.labels");
  bad = s;
  bad.set_sequences_per_class(0);
  bad.add_labels()->mutable_label()->add_values(1);  // 1 value for 6 classes
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.labels[0].label.values");
  bad = s;
  bad.set_sequences_per_class(0);
  for (int k = 0; k < 6; ++k) bad.add_labels()->mutable_label()->add_values(0);
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.labels[0].label");
  bad = s;
  bad.set_sequences_per_class(0);
  bad.add_labels()->mutable_label()->add_class_names("dancing");
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.labels[0].label.class_names[0]");
  bad = s;
  bad.set_sequences_per_class(50);  // 300 > 100
  expect(bad, absl::StatusCode::kResourceExhausted, "spec");
  bad = s;
  bad.clear_uploaded();
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.leaders");
  bad = s;
  bad.mutable_sbu()->set_path("missing");
  expect(bad, absl::StatusCode::kNotFound, "spec.sbu.path");
  bad = s;
  bad.mutable_uploaded()->mutable_motions(1)->mutable_frames(3)->set_positions(5, NAN);
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.uploaded.motions[1].frames[3].positions");
  bad = s;
  bad.mutable_uploaded()->mutable_motions(0)->clear_frames();
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.uploaded.motions[0].frames");
  bad = s;
  bad.mutable_perturbations()->set_time_warp(0.9f);
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.perturbations.time_warp");
  bad = s;
  bad.mutable_uploaded()->mutable_motions(0)->set_has_class(true);
  bad.mutable_uploaded()->mutable_motions(0)->set_class_index(6);
  expect(bad, absl::StatusCode::kInvalidArgument, "spec.uploaded.motions[0].class_index");
}

TEST_F(JobsTest, SamplesDependOnlyOnSeedAndIndex) {
  jobs::SbuCache sbu;
  auto r = jobs::ResolveSpec(UploadSpec(6, 42), *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->total, 36);
  auto all = jobs::GenerateSamples(*r, 16, 16);
  auto again = jobs::GenerateSamples(*r, 16, 16);
  ASSERT_TRUE(all.ok() && again.ok());
  for (int i = 0; i < 16; ++i) {
    EXPECT_EQ((*all)[i].SerializeAsString(), (*again)[i].SerializeAsString()) << i;
    EXPECT_EQ((*all)[i].index(), 16 + i);
  }
  // Plans are per index: the same whatever else is generated.
  const jobs::SamplePlan p = jobs::PlanSample(*r, 20);
  EXPECT_EQ((*all)[4].mirrored(), p.mirrored);
  EXPECT_FLOAT_EQ((*all)[4].time_scale(), p.time_scale);
  // Another seed changes the draws.
  auto r2 = jobs::ResolveSpec(UploadSpec(6, 43), *registry_, {}, &sbu);
  ASSERT_TRUE(r2.ok());
  bool differs = false;
  for (int i = 0; i < 36; ++i) {
    const auto a = jobs::PlanSample(*r, i), b = jobs::PlanSample(*r2, i);
    differs |= a.label != b.label || a.time_scale != b.time_scale;
  }
  EXPECT_TRUE(differs);
  // Class-major order: samples 0..5 are class 0, 6..11 class 1 (6 per class).
  EXPECT_EQ(jobs::PlanSample(*r, 5).class_index, 0);
  EXPECT_EQ(jobs::PlanSample(*r, 6).class_index, 1);
}

// The batched forward with padding gives each sample what it gets alone (float rounding:
// 1e-4 relative to the coordinates' ~1 m scale).
TEST_F(JobsTest, BatchedGenerationMatchesOneAtATime) {
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec = UploadSpec(1, 5);
  spec.set_format(pb::OUTPUT_FORMAT_JSON);
  auto r = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok());
  auto batch = jobs::GenerateSamples(*r, 0, 6);
  ASSERT_TRUE(batch.ok());
  for (int i = 0; i < 6; ++i) {
    auto one = jobs::GenerateSamples(*r, i, 1);
    ASSERT_TRUE(one.ok());
    const std::string& a = (*batch)[i].data();
    const std::string& b = (*one)[0].data();
    // Compare the follower numbers of the JSON text.
    const std::string fa = a.substr(a.find("\"follower\"")), fb = b.substr(b.find("\"follower\""));
    std::vector<double> va, vb;
    for (const std::string* s : {&fa, &fb}) {
      auto& v = s == &fa ? va : vb;
      const char* p = s->c_str();
      while (*p != 0) {
        if ((*p >= '0' && *p <= '9') || *p == '-') {
          char* end = nullptr;
          v.push_back(std::strtod(p, &end));
          p = end;
        } else {
          ++p;
        }
      }
    }
    ASSERT_EQ(va.size(), vb.size());
    // Tolerance: the same model on the same leader in two jobs: float32 sums that may run in
    // another order (batched steps), a few ulps of values up to ~1 m
    for (size_t k = 0; k < va.size(); ++k) ASSERT_NEAR(va[k], vb[k], 1e-4) << i << " " << k;
  }
}

// OUTPUT_FORMAT_GLB: one .glb per sample with the leader and the follower as two skinned,
// animated characters at the model's rate (the file is checked in Blender and three.js for one
// person in tests/tools/rigs_out_test.cc and tests/web/rig_loaders_test.mjs).
TEST_F(JobsTest, GlbOutputHoldsBothPersons) {
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec = UploadSpec(1, 5);
  spec.set_format(pb::OUTPUT_FORMAT_GLB);
  auto r = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok()) << r.status();
  auto samples = jobs::GenerateSamples(*r, 0, 2);
  ASSERT_TRUE(samples.ok()) << samples.status();
  for (const pb::AugmentedSample& s : *samples) {
    EXPECT_TRUE(absl::EndsWith(s.file_name(), ".glb")) << s.file_name();
    EXPECT_EQ(s.format(), pb::OUTPUT_FORMAT_GLB);
    const std::string& d = s.data();
    ASSERT_GT(d.size(), 20u);
    EXPECT_EQ(d.substr(0, 4), "glTF");
    uint32_t json_len;
    std::memcpy(&json_len, d.data() + 12, 4);
    auto j = Json::Parse(d.substr(20, json_len));
    ASSERT_TRUE(j.ok()) << j.status();
    EXPECT_EQ(j->find("skins")->items().size(), 2u);
    EXPECT_EQ(j->find("meshes")->items().size(), 2u);
    EXPECT_EQ(j->find("nodes")->items()[0].find("name")->as_string(), "leader");
    bool follower = false;
    for (const Json& n : j->find("nodes")->items())
      follower |= n.find("name")->as_string() == "follower";
    EXPECT_TRUE(follower);
    // One animation keyed at every generated frame.
    const Json& anim = j->find("animations")->items()[0];
    const int input =
        static_cast<int>(anim.find("samplers")->items()[0].find("input")->as_number());
    EXPECT_EQ(j->find("accessors")->items()[input].find("count")->as_number(), s.frames());
  }
}

TEST_F(JobsTest, MirrorExchangesLeftAndRight) {
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec = UploadSpec(1, 5);
  spec.clear_perturbations();
  spec.mutable_perturbations()->set_mirror_probability(1);
  auto r = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->mirror[3], 6);   // L_SHOULDER <-> R_SHOULDER
  EXPECT_EQ(r->mirror[12], 9);  // R_HIP <-> L_HIP
  EXPECT_EQ(r->mirror[0], 0);   // HEAD
  const jobs::SamplePlan p = jobs::PlanSample(*r, 0);
  ASSERT_TRUE(p.mirrored);
  const Frames m = jobs::PerturbedLeader(*r, p);
  const Frames& src = r->leaders->motions[p.leader];
  const float cx = src(0, 3 * 2);  // TORSO x of frame 0
  for (int t = 0; t < m.rows(); ++t) {
    EXPECT_FLOAT_EQ(m(t, 3 * 3), 2 * cx - src(t, 3 * 6));
    EXPECT_FLOAT_EQ(m(t, 3 * 3 + 1), src(t, 3 * 6 + 1));
    EXPECT_FLOAT_EQ(m(t, 3 * 3 + 2), src(t, 3 * 6 + 2));
  }
}

TEST_F(JobsTest, SbuTextHasBothCharactersIn91Columns) {
  jobs::SbuCache sbu;
  auto r = jobs::ResolveSpec(UploadSpec(1, 5), *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok());
  auto s = jobs::GenerateSamples(*r, 0, 1);
  ASSERT_TRUE(s.ok());
  const std::string& text = (*s)[0].data();
  const std::string first = text.substr(0, text.find('\n'));
  EXPECT_EQ(std::count(first.begin(), first.end(), ','), 90);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), (*s)[0].frames());
  // The SBU reader accepts it (as person A = leader, B = follower).
  auto parsed = ParseSbuSequence(text, "sample.txt", "s01s02/03/001", Units::kMetres);
  EXPECT_TRUE(parsed.ok()) << parsed.status();
}

TEST_F(JobsTest, RigPutsEveryFollowerOnItsBones) {
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec = UploadSpec(1, 5);
  spec.set_format(pb::OUTPUT_FORMAT_JSON);
  const std::vector<float> want = {0.2f,  0.2f, 0.f,   0.15f, 0.3f, 0.25f, 0.15f, 0.3f,
                                   0.25f, 0.1f, 0.45f, 0.4f,  0.1f, 0.45f, 0.4f};
  for (float v : want) spec.mutable_rig()->add_bone_lengths(v);
  auto r = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok()) << r.status();
  auto samples = jobs::GenerateSamples(*r, 0, 2);
  ASSERT_TRUE(samples.ok()) << samples.status();
  for (const pb::AugmentedSample& sample : *samples) {
    auto j = Json::Parse(sample.data());
    ASSERT_TRUE(j.ok());
    const auto& parents = Skeleton::Sbu15().parents();
    for (const Json& frame : j->find("follower")->items()) {
      for (int c = 0; c < 15; ++c) {
        if (parents[c] < 0) continue;
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
          const double v =
              frame.items()[3 * c + a].as_number() - frame.items()[3 * parents[c] + a].as_number();
          d2 += v * v;
        }
        // 1 mm, the issue's bound (float rounding is ~1e-6 m).
        ASSERT_NEAR(std::sqrt(d2), want[c], 1e-3) << sample.index() << " joint " << c;
      }
    }
  }
  spec.mutable_rig()->set_bone_lengths(3, 20);  // 20 m
  const absl::Status bad = jobs::ResolveSpec(spec, *registry_, {}, &sbu).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("spec.rig.bone_lengths[3]"), std::string::npos) << bad;
  // Bones of 1e-38 m passed "> 0" once, and a GLB job then failed in generation (job_spec_fuzz
  // found it): below 1 mm is refused at submission.
  spec.mutable_rig()->set_bone_lengths(3, 1e-38f);
  const absl::Status tiny = jobs::ResolveSpec(spec, *registry_, {}, &sbu).status();
  EXPECT_EQ(tiny.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(tiny.message().find("spec.rig.bone_lengths[3]"), std::string::npos) << tiny;
  EXPECT_NE(tiny.message().find("1 mm"), std::string::npos) << tiny;
}

// spec.sbu.path is confined to the server's SBU root: no "..", no absolute path elsewhere, no
// symbolic link out of it; the errors name what the client sent, not the server's layout.
TEST_F(JobsTest, SbuPathsStayInsideTheServersRoot) {
  jobs::SbuCache sbu;
  jobs::JobLimits limits;
  limits.default_sbu_dir = root_ + "/sbu";
  std::filesystem::create_directories(root_ + "/sbu/subset");
  std::filesystem::create_directories(root_ + "/sbu2");
  std::filesystem::create_directory_symlink("/etc", root_ + "/sbu/escape");
  pb::AugmentationSpec spec;
  spec.mutable_model()->set_name("tiny");
  spec.set_sequences_per_class(1);
  auto expect = [&](const std::string& path, absl::StatusCode code, const std::string& text) {
    spec.mutable_sbu()->set_path(path);
    auto r = jobs::ResolveSpec(spec, *registry_, limits, &sbu);
    ASSERT_FALSE(r.ok()) << path;
    EXPECT_EQ(r.status().code(), code) << path << ": " << r.status();
    EXPECT_NE(r.status().message().find(text), std::string::npos) << r.status();
    if (path.find(root_) == std::string::npos) {  // only what the client sent is echoed
      EXPECT_EQ(r.status().message().find(root_), std::string::npos)
          << "server path: " << r.status();
    }
    EXPECT_EQ(r.status().message().find("passwd"), std::string::npos) << r.status();
  };
  expect("/etc", absl::StatusCode::kPermissionDenied,
         "spec.sbu.path: \"/etc\" is outside the server's SBU root (--sbu-dir)");
  expect("escape", absl::StatusCode::kPermissionDenied, "is outside the server's SBU root");
  expect("../sbu2", absl::StatusCode::kInvalidArgument, "\"..\" is not allowed");
  expect(root_ + "/sbu2", absl::StatusCode::kPermissionDenied, "is outside");
  expect("nope", absl::StatusCode::kNotFound, "is not a directory under the server's SBU root");
  // Inside the root (relative or absolute) the path is accepted and read: here an empty folder.
  expect("subset", absl::StatusCode::kNotFound, "spec.sbu.path: .: no sXXsYY/CC/NNN folders");
}

TEST_F(JobsTest, SbuLeadersOfTheLabelsClass) {
  MIXMATCH_REQUIRE_SBU();
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec;
  spec.mutable_model()->set_name("tiny");
  spec.set_sequences_per_class(3);
  spec.mutable_sbu()->set_path(SbuDir());
  spec.mutable_sbu()->set_part(pb::SPLIT_PART_TRAIN);
  spec.mutable_sbu()->set_fold(1);
  jobs::JobLimits limits;
  limits.default_sbu_dir = SbuDir();
  auto r = jobs::ResolveSpec(spec, *registry_, limits, &sbu);
  ASSERT_TRUE(r.ok()) << r.status();
  for (int i = 0; i < r->total; ++i) {
    const jobs::SamplePlan p = jobs::PlanSample(*r, i);
    const std::string& src = r->leaders->names[p.leader];
    // SBU folder 03 = kicking = model class 0, ...; fold 1 trains without subject 1.
    EXPECT_EQ(std::stoi(src.substr(7, 2)), p.class_index + 3) << src;
    EXPECT_EQ(src.find("s01"), std::string::npos) << src;
  }
  spec.mutable_sbu()->set_fold(9);
  EXPECT_EQ(jobs::ResolveSpec(spec, *registry_, {}, &sbu).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A model that faces the follower: uploads carry each motion's follower start (mirrored with
// its leader), SBU leaders take their recorded follower's, and the start changes the answer.
TEST_F(JobsTest, AxisModelsTakeTheFollowersStart) {
  WriteTinyMetricModel(root_ + "/models", "axis", "1", 7, "axis");
  ASSERT_TRUE(registry_->Reload().ok());
  jobs::SbuCache sbu;
  pb::AugmentationSpec spec = UploadSpec(2, 5);
  spec.mutable_model()->set_name("axis");
  absl::Status st = jobs::ResolveSpec(spec, *registry_, {}, &sbu).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  EXPECT_TRUE(absl::StrContains(st.message(), "spec.uploaded.motions[0].follower_start: required"))
      << st;
  auto set_starts = [&](float dx, float dz) {
    for (int i = 0; i < 2; ++i) {
      const Frames f = SyntheticLeader(12 + 5 * i);
      pb::Point* p = spec.mutable_uploaded()->mutable_motions(i)->mutable_follower_start();
      p->set_x(f(0, 6) + dx);
      p->set_y(f(0, 7));
      p->set_z(f(0, 8) + dz);
    }
  };
  set_starts(0.02f, 0.02f);
  st = jobs::ResolveSpec(spec, *registry_, {}, &sbu).status();
  EXPECT_TRUE(absl::StrContains(st.message(), "spec.uploaded.motions[0].follower_start: 0.028"))
      << st;
  set_starts(0.3f, -1.0f);
  auto r = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->leaders->follower_starts.size(), 2u);
  bool saw_mirror = false;
  for (int i = 0; i < r->total; ++i) {
    const jobs::SamplePlan p = jobs::PlanSample(*r, i);
    const std::array<float, 3> got = jobs::PerturbedFollowerStart(*r, p);
    const Frames& src = r->leaders->motions[p.leader];
    const std::array<float, 3>& raw = r->leaders->follower_starts[p.leader];
    EXPECT_FLOAT_EQ(got[0], p.mirrored ? 2 * src(0, 6) - raw[0] : raw[0]);
    EXPECT_FLOAT_EQ(got[2], raw[2]);
    saw_mirror |= p.mirrored;
  }
  EXPECT_TRUE(saw_mirror);
  auto a = jobs::GenerateSamples(*r, 0, static_cast<int>(r->total));
  ASSERT_TRUE(a.ok()) << a.status();
  set_starts(-1.0f, 0.3f);  // the follower on the leader's other side
  auto r2 = jobs::ResolveSpec(spec, *registry_, {}, &sbu);
  ASSERT_TRUE(r2.ok()) << r2.status();
  auto b = jobs::GenerateSamples(*r2, 0, static_cast<int>(r2->total));
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_NE((*a)[0].data(), (*b)[0].data());
  if (!HaveSbu()) return;
  pb::AugmentationSpec from_sbu;
  from_sbu.mutable_model()->set_name("axis");
  from_sbu.set_sequences_per_class(1);
  from_sbu.mutable_sbu()->set_path(SbuDir());
  jobs::JobLimits limits;
  limits.default_sbu_dir = SbuDir();
  auto rs = jobs::ResolveSpec(from_sbu, *registry_, limits, &sbu);
  ASSERT_TRUE(rs.ok()) << rs.status();
  ASSERT_EQ(rs->leaders->follower_starts.size(), rs->leaders->motions.size());
  EXPECT_TRUE(jobs::GenerateSamples(*rs, 0, static_cast<int>(rs->total)).ok());
}

// ---------------------------------------------------------------------------------------------
// The service.

TEST_P(JobsBackendTest, SubmitWatchReadAndResume) {
  Start();
  pb::GenerateAugmentedSetResponse resp;
  ASSERT_TRUE(Submit(UploadSpec(6, 9), &resp, "client-1").ok());
  EXPECT_TRUE(resp.created());
  const std::string id = resp.job().id();
  EXPECT_EQ(resp.job().total_sequences(), 36);
  EXPECT_EQ(resp.job().model_version(), "1");

  const std::vector<pb::Job> seen = Watch(id);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().state(), pb::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(seen.back().done_sequences(), 36);
  EXPECT_EQ(seen.back().attempts(), 1);
  for (size_t i = 1; i < seen.size(); ++i) {
    EXPECT_GE(seen[i].done_sequences(), seen[i - 1].done_sequences());  // progress only grows
  }

  std::vector<pb::AugmentedSample> all;
  ASSERT_TRUE(Read(id, 0, 0, &all).ok());
  ASSERT_EQ(all.size(), 36u);
  for (int i = 0; i < 36; ++i) EXPECT_EQ(all[i].index(), i);
  // Resume from an offset: the same samples.
  std::vector<pb::AugmentedSample> tail;
  ASSERT_TRUE(Read(id, 30, 4, &tail).ok());
  ASSERT_EQ(tail.size(), 4u);
  EXPECT_EQ(tail[0].SerializeAsString(), all[30].SerializeAsString());
  std::vector<pb::AugmentedSample> none;
  EXPECT_EQ(Read(id, 37, 0, &none).error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  // Idempotent resubmit: the same job, nothing new queued.
  pb::GenerateAugmentedSetResponse again;
  ASSERT_TRUE(Submit(UploadSpec(6, 9), &again, "client-1").ok());
  EXPECT_FALSE(again.created());
  EXPECT_EQ(again.job().id(), id);
  EXPECT_EQ(again.job().state(), pb::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(Submit(UploadSpec(6, 10), &again, "client-1").error_code(),
            grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_EQ(Submit(UploadSpec(6, 10), &again, "bad id!").error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  // A second job with the same spec and seed gives the same samples.
  pb::GenerateAugmentedSetResponse twin;
  ASSERT_TRUE(Submit(UploadSpec(6, 9), &twin).ok());
  EXPECT_NE(twin.job().id(), id);
  Watch(twin.job().id());
  std::vector<pb::AugmentedSample> twin_samples;
  ASSERT_TRUE(Read(twin.job().id(), 0, 0, &twin_samples).ok());
  ASSERT_EQ(twin_samples.size(), all.size());
  for (size_t i = 0; i < all.size(); ++i) {
    EXPECT_EQ(twin_samples[i].SerializeAsString(), all[i].SerializeAsString()) << i;
  }

  // List and Get.
  grpc::ClientContext lctx;
  pb::ListJobsRequest lreq;
  lreq.set_state(pb::JOB_STATE_SUCCEEDED);
  pb::ListJobsResponse list;
  ASSERT_TRUE(stub_->ListJobs(&lctx, lreq, &list).ok());
  ASSERT_EQ(list.jobs_size(), 2);
  EXPECT_EQ(list.jobs(0).id(), twin.job().id());  // newest first
  grpc::ClientContext gctx;
  pb::GetJobRequest greq;
  greq.set_id("job-nope");
  pb::Job j;
  EXPECT_EQ(stub_->GetJob(&gctx, greq, &j).error_code(), grpc::StatusCode::NOT_FOUND);

  // Metrics.
  auto counts = system_->store()->CountByState();
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ((*counts)[pb::JOB_STATE_SUCCEEDED], 2);
}

TEST_P(JobsBackendTest, BadSubmissionQueuesNothing) {
  Start();
  pb::AugmentationSpec spec = UploadSpec(1, 1);
  spec.mutable_model()->set_name("nope");
  pb::GenerateAugmentedSetResponse resp;
  const grpc::Status s = Submit(spec, &resp, "r");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(s.error_message().find("spec.model"), std::string::npos) << s.error_message();
  grpc::ClientContext ctx;
  pb::GenerateAugmentedSetRequest empty;
  EXPECT_EQ(stub_->GenerateAugmentedSet(&ctx, empty, &resp).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  auto list = system_->store()->List(pb::JOB_STATE_UNSPECIFIED, 10, "");
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty());
}

TEST_P(JobsBackendTest, CancelWhileRunning) {
  absl::Notification first_batch, release;
  options_.after_batch = [&](int64_t first, int64_t) {
    if (first == 0) {
      first_batch.Notify();
      release.WaitForNotification();
    }
  };
  Start();
  pb::GenerateAugmentedSetResponse resp;
  ASSERT_TRUE(Submit(UploadSpec(10, 3), &resp).ok());  // 60 samples, 4 batches
  const std::string id = resp.job().id();
  ASSERT_TRUE(first_batch.WaitForNotificationWithTimeout(absl::Seconds(30)));
  grpc::ClientContext ctx;
  pb::CancelJobRequest req;
  req.set_id(id);
  pb::Job j;
  ASSERT_TRUE(stub_->CancelJob(&ctx, req, &j).ok());
  EXPECT_EQ(j.state(), pb::JOB_STATE_RUNNING);
  EXPECT_TRUE(j.cancel_requested());
  release.Notify();
  const std::vector<pb::Job> seen = Watch(id);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().state(), pb::JOB_STATE_CANCELLED);
  EXPECT_LT(seen.back().done_sequences(), 60);
  std::vector<pb::AugmentedSample> out;
  EXPECT_EQ(Read(id, 0, 0, &out).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_TRUE(out.empty());
}

TEST_P(JobsBackendTest, ShutdownReleasesARunningJobAndARestartContinuesIt) {
  absl::Notification first_batch;
  options_.after_batch = [&](int64_t first, int64_t) {
    if (first != 0) return;
    first_batch.Notify();
    while (!system_->runner()->stopping()) absl::SleepFor(absl::Milliseconds(1));
  };
  Start();
  pb::GenerateAugmentedSetResponse resp;
  ASSERT_TRUE(Submit(UploadSpec(10, 3), &resp).ok());  // 60 samples, 4 batches
  const std::string id = resp.job().id();
  ASSERT_TRUE(first_batch.WaitForNotificationWithTimeout(absl::Seconds(30)));
  system_->runner()->Stop();  // returns after the worker stored batch 0 and released the job
  auto j = system_->store()->Get(id);
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->state(), pb::JOB_STATE_QUEUED);
  EXPECT_EQ(j->done_sequences(), 16);
  EXPECT_EQ(j->attempts(), 0);  // a clean stop is not an attempt
  Stop();
  options_.after_batch = nullptr;
  Start();
  const std::vector<pb::Job> seen = Watch(id);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().state(), pb::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(seen.back().attempts(), 1);
  std::vector<pb::AugmentedSample> out;
  ASSERT_TRUE(Read(id, 0, 0, &out).ok());
  EXPECT_EQ(out.size(), 60u);
}

TEST_P(JobsBackendTest, RetentionRemovesOldJobs) {
  options_.retention = absl::Hours(1);
  options_.purge_every = absl::Milliseconds(10);
  Start();
  pb::GenerateAugmentedSetResponse resp;
  ASSERT_TRUE(Submit(UploadSpec(1, 3), &resp).ok());
  const std::string id = resp.job().id();
  const std::vector<pb::Job> seen = Watch(id);
  ASSERT_EQ(seen.back().state(), pb::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(seen.back().expires_unix_ms(), seen.back().finished_unix_ms() + 3600 * 1000);
  ASSERT_TRUE(system_->store()->Get(id).ok());
  clock_offset_ms_ = 2 * 3600 * 1000;  // two hours later
  absl::StatusCode code = absl::StatusCode::kOk;
  for (int i = 0; i < 500 && code == absl::StatusCode::kOk; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
    code = system_->store()->Get(id).status().code();
  }
  EXPECT_EQ(code, absl::StatusCode::kNotFound);
  std::vector<pb::AugmentedSample> out;
  EXPECT_EQ(Read(id, 0, 0, &out).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(JobsTest, DisabledWithoutADatabase) {
  options_.db_path.clear();
  Start();
  pb::GenerateAugmentedSetResponse resp;
  const grpc::Status s = Submit(UploadSpec(1, 1), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(s.error_message().find("--jobs-db"), std::string::npos);
}

}  // namespace
}  // namespace mixmatch::testing
