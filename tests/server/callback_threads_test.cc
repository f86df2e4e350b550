// CallbackThreadParking on a real gRPC server (the default health service, a callback service)
// on a free loopback port: parked threads, RPCs served by the threads left, more parked than
// gRPC has (the timeout), release, and the --callback-threads default.
#include "server/callback_threads.h"

#include <memory>
#include <vector>

#include "absl/synchronization/notification.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"

namespace mixmatch::server {
namespace {

class CallbackThreadsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    grpc::EnableDefaultHealthCheckService(true);
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    server_ = b.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port_, 0);
  }
  void TearDown() override {
    if (server_ != nullptr) server_->Shutdown(std::chrono::system_clock::now());
  }

  // `n` concurrent health checks (grpc.health.v1.Health/Check of the whole server) over TCP;
  // how many were answered OK within 10 s.
  int HealthChecks(int n) {
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                       grpc::InsecureChannelCredentials());
    grpc::GenericStub stub(channel);
    struct Call {
      grpc::ClientContext ctx;
      grpc::ByteBuffer req, resp;
      grpc::Status status;
      absl::Notification done;
    };
    std::vector<std::unique_ptr<Call>> calls;
    for (int i = 0; i < n; ++i) {
      calls.push_back(std::make_unique<Call>());
      Call* c = calls.back().get();
      grpc::Slice empty("");  // an empty HealthCheckRequest: service ""
      c->req = grpc::ByteBuffer(&empty, 1);
      c->ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      stub.UnaryCall(&c->ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &c->req,
                     &c->resp, [c](const grpc::Status& s) {
                       c->status = s;
                       c->done.Notify();
                     });
    }
    int ok = 0;
    for (auto& c : calls) {
      c->done.WaitForNotification();
      if (c->status.ok()) ++ok;
    }
    return ok;
  }

  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

TEST_F(CallbackThreadsTest, ParksAllButOneAndTheOneServes) {
  const int started = GrpcCallbackThreads();
  ASSERT_GE(started, 2);
  CallbackThreadParking parking(server_.get(), started - 1, absl::Seconds(10));
  EXPECT_EQ(parking.parked(), started - 1);
  EXPECT_EQ(HealthChecks(32), 32);
}

TEST_F(CallbackThreadsTest, StopsAtTheTimeoutWhenNoThreadIsLeftAndReleasesAll) {
  const int started = GrpcCallbackThreads();
  {
    // Every thread parked: the call after them has no thread to run its callback.
    CallbackThreadParking parking(server_.get(), started + 1, absl::Milliseconds(300));
    EXPECT_EQ(parking.parked(), started);
  }  // released: the late callback runs and returns, so this returns
  EXPECT_EQ(HealthChecks(8), 8);
}

TEST_F(CallbackThreadsTest, ReleaseLetsTheThreadsServeBeforeDestruction) {
  const int started = GrpcCallbackThreads();
  CallbackThreadParking parking(server_.get(), started, absl::Seconds(10));
  EXPECT_EQ(parking.parked(), started);
  parking.Release();
  EXPECT_EQ(HealthChecks(8), 8);
}

TEST(CallbackThreadsToKeepTest, DefaultAndBounds) {
  const int started = GrpcCallbackThreads();
  EXPECT_EQ(CallbackThreadsToKeep(1), 1);
  EXPECT_EQ(CallbackThreadsToKeep(started + 5), started);
  EXPECT_EQ(CallbackThreadsToKeep(0), started);
}

}  // namespace
}  // namespace mixmatch::server
