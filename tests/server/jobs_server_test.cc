// The Augmentation service inside the real ReactionServer: wiring (options, health name),
// bearer tokens on every job RPC, metrics.
#include <string>

#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

using HealthStatus = grpc::health::v1::HealthCheckResponse;

HealthStatus::ServingStatus HealthOf(grpc::Channel* ch, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(
      std::shared_ptr<grpc::Channel>(ch, [](grpc::Channel*) {}));  // non-owning
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  HealthStatus resp;
  const grpc::Status s = stub->Check(&ctx, req, &resp);
  return s.ok() ? resp.status() : HealthStatus::UNKNOWN;
}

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
  options_.tokens_file = tokens;
  options_.jobs.db_path = root_ + "/jobs.db";
  options_.jobs.poll = absl::Milliseconds(20);
  StartServer();
  EXPECT_EQ(HealthOf(channel_.get(), "mixmatch.v1.Augmentation"), HealthStatus::SERVING);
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

TEST_F(ServerFixture, AugmentationIsUnavailableWithoutAJobsDb) {
  WriteTinyModel(root_, "offline", "1", 5, /*online=*/false);
  StartServer();
  EXPECT_EQ(HealthOf(channel_.get(), "mixmatch.v1.Augmentation"), HealthStatus::NOT_SERVING);
  auto aug = pb::Augmentation::NewStub(channel_);
  grpc::ClientContext ctx;
  pb::GenerateAugmentedSetResponse resp;
  const grpc::Status s = aug->GenerateAugmentedSet(&ctx, Request(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(s.error_message().find("--jobs-db"), std::string::npos);
}

}  // namespace
}  // namespace mixmatch::testing
