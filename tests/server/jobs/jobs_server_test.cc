// The Augmentation service inside the real ReactionServer: wiring (options, health name),
// bearer tokens on every job RPC, metrics.
#include <string>

#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "model/util/sha256.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

pb::GenerateAugmentedSetRequest Request() {
  pb::GenerateAugmentedSetRequest req;
  pb::AugmentationSpec* spec = req.mutable_spec();
  spec->mutable_model()->set_name("offline");
  spec->set_sequences_per_class(3);
  pb::LeaderMotion* m = spec->mutable_uploaded()->add_motions();
  const Frames f = SyntheticLeader(15);
  for (int t = 0; t < f.rows(); ++t) *m->add_frames() = ToPose(f, t);
  spec->set_seed(11);
  spec->set_format(pb::OUTPUT_FORMAT_JSON);
  return req;
}

TEST_F(ServerFixture, AugmentationServiceIsWiredWithHealthAndTokens) {
  WriteTinyModel(root_, "offline", "1", 5, /*online=*/false);
  const std::string tokens = root_ + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "user-token\n").ok());
  options_.security.tokens_file = tokens;
  options_.jobs.db_path = root_ + "/jobs.db";
  options_.jobs.poll = absl::Milliseconds(20);
  StartServer();
  EXPECT_EQ(Health(channel_.get(), "mixmatch.v1.Augmentation"), HealthStatus::SERVING);
  auto aug = pb::Augmentation::NewStub(channel_);

  // Every job RPC needs the token.
  {
    grpc::ClientContext ctx;
    pb::GenerateAugmentedSetResponse resp;
    EXPECT_EQ(aug->GenerateAugmentedSet(&ctx, Request(), &resp).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;
    pb::ListJobsResponse resp;
    EXPECT_EQ(aug->ListJobs(&ctx, {}, &resp).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;
    pb::WatchJobRequest req;
    req.set_id("job-x");
    auto r = aug->WatchJob(&ctx, req);
    pb::Job j;
    while (r->Read(&j)) {
    }
    EXPECT_EQ(r->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }

  pb::GenerateAugmentedSetResponse resp;
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer user-token");
    const grpc::Status s = aug->GenerateAugmentedSet(&ctx, Request(), &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  pb::Job last;
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer user-token");
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    pb::WatchJobRequest req;
    req.set_id(resp.job().id());
    auto r = aug->WatchJob(&ctx, req);
    pb::Job j;
    while (r->Read(&j)) last = j;
    ASSERT_TRUE(r->Finish().ok());
  }
  EXPECT_EQ(last.state(), pb::JOB_STATE_SUCCEEDED);
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer user-token");
    pb::ReadResultsRequest req;
    req.set_id(resp.job().id());
    auto r = aug->ReadResults(&ctx, req);
    pb::AugmentedSample s;
    int n = 0;
    while (r->Read(&s)) {
      EXPECT_EQ(s.format(), pb::OUTPUT_FORMAT_JSON);
      EXPECT_EQ(s.data().front(), '{');
      ++n;
    }
    ASSERT_TRUE(r->Finish().ok());
    EXPECT_EQ(n, 18);
  }
  // The duration is observed just after the commit that a watcher may see first.
  std::string metrics = server_->MetricsText();
  for (int i = 0;
       i < 500 && metrics.find("mixmatch_job_duration_seconds_count 1") == std::string::npos; ++i) {
    absl::SleepFor(absl::Milliseconds(10));
    metrics = server_->MetricsText();
  }
  EXPECT_NE(metrics.find("mixmatch_job_sequences_generated_total 18"), std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("mixmatch_job_queue_depth"), std::string::npos);
  EXPECT_NE(metrics.find("mixmatch_job_duration_seconds_count 1"), std::string::npos);
}

// Jobs belong to the identity of the token that submitted them: another identity cannot get,
// list, watch, read or cancel them (NOT_FOUND, as for an unknown job); an admin token can.
TEST_F(ServerFixture, JobsBelongToTheTokensIdentity) {
  WriteTinyModel(root_, "offline", "1", 5, /*online=*/false);
  const std::string tokens = root_ + "/tokens.txt";
  ASSERT_TRUE(
      WriteFileAtomic(tokens, "alice-secret name=alice\nbob-secret\nroot-secret admin\n").ok());
  options_.security.tokens_file = tokens;
  options_.jobs.db_path = root_ + "/jobs.db";
  options_.jobs.poll = absl::Milliseconds(20);
  StartServer();
  auto aug = pb::Augmentation::NewStub(channel_);
  auto call = [](grpc::ClientContext* ctx, const std::string& token) {
    ctx->AddMetadata("authorization", "Bearer " + token);
    return ctx;
  };
  pb::GenerateAugmentedSetRequest req = Request();
  req.set_request_id("r1");
  pb::GenerateAugmentedSetResponse alices;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(aug->GenerateAugmentedSet(call(&ctx, "alice-secret"), req, &alices).ok());
  }
  EXPECT_EQ(alices.job().submitted_by(), "alice");
  const std::string id = alices.job().id();

  // Bob: nothing of Alice's exists.
  {
    grpc::ClientContext ctx;
    pb::GetJobRequest g;
    g.set_id(id);
    pb::Job j;
    const grpc::Status s = aug->GetJob(call(&ctx, "bob-secret"), g, &j);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_EQ(s.error_message(), "id: no job \"" + id + "\"");  // as for an unknown id
  }
  {
    grpc::ClientContext ctx;
    pb::CancelJobRequest c;
    c.set_id(id);
    pb::Job j;
    EXPECT_EQ(aug->CancelJob(call(&ctx, "bob-secret"), c, &j).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    pb::WatchJobRequest w;
    w.set_id(id);
    auto r = aug->WatchJob(call(&ctx, "bob-secret"), w);
    pb::Job j;
    EXPECT_FALSE(r->Read(&j));
    EXPECT_EQ(r->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    pb::ReadResultsRequest rr;
    rr.set_id(id);
    auto r = aug->ReadResults(call(&ctx, "bob-secret"), rr);
    pb::AugmentedSample sample;
    EXPECT_FALSE(r->Read(&sample));
    EXPECT_EQ(r->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  pb::GenerateAugmentedSetResponse bobs;
  {
    grpc::ClientContext ctx;
    req.mutable_spec()->set_seed(12);  // the same request id with another spec: his own job
    ASSERT_TRUE(aug->GenerateAugmentedSet(call(&ctx, "bob-secret"), req, &bobs).ok());
    EXPECT_TRUE(bobs.created());
    EXPECT_EQ(bobs.job().submitted_by(), "token-" + Sha256Hex("bob-secret").substr(0, 12));
  }
  {
    grpc::ClientContext ctx;
    pb::ListJobsResponse list;
    ASSERT_TRUE(aug->ListJobs(call(&ctx, "bob-secret"), {}, &list).ok());
    ASSERT_EQ(list.jobs_size(), 1);
    EXPECT_EQ(list.jobs(0).id(), bobs.job().id());
  }
  // The admin sees both and may cancel Alice's.
  {
    grpc::ClientContext ctx;
    pb::ListJobsResponse list;
    ASSERT_TRUE(aug->ListJobs(call(&ctx, "root-secret"), {}, &list).ok());
    EXPECT_EQ(list.jobs_size(), 2);
  }
  {
    grpc::ClientContext ctx;
    pb::CancelJobRequest c;
    c.set_id(id);
    pb::Job j;
    EXPECT_TRUE(aug->CancelJob(call(&ctx, "root-secret"), c, &j).ok());
    EXPECT_EQ(j.submitted_by(), "alice");
  }
}

TEST_F(ServerFixture, AugmentationIsUnavailableWithoutAJobsDb) {
  WriteTinyModel(root_, "offline", "1", 5, /*online=*/false);
  StartServer();
  EXPECT_EQ(Health(channel_.get(), "mixmatch.v1.Augmentation"), HealthStatus::NOT_SERVING);
  auto aug = pb::Augmentation::NewStub(channel_);
  grpc::ClientContext ctx;
  pb::GenerateAugmentedSetResponse resp;
  const grpc::Status s = aug->GenerateAugmentedSet(&ctx, Request(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(s.error_message().find("--jobs-db"), std::string::npos);
}

}  // namespace
}  // namespace mixmatch::testing
