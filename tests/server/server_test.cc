#include "server/server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <regex>
#include <thread>

#include "absl/strings/match.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

// A stream opened by hand, for tests that interleave.
struct OpenStream {
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientReaderWriter<pb::StreamRequest, pb::StreamResponse>> rw;
  void Open(pb::Reaction::Stub* stub) {
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    rw = stub->StreamReaction(&ctx);
  }
  bool SendConfig(const pb::SessionConfig& c) {
    pb::StreamRequest r;
    *r.mutable_config() = c;
    return rw->Write(r);
  }
  bool SendFrame(uint64_t seq, const pb::Pose& pose) {
    pb::StreamRequest r;
    r.mutable_frame()->set_seq(seq);
    *r.mutable_frame()->mutable_pose() = pose;
    return rw->Write(r);
  }
};

// Sends one request after a valid config and returns the stream's final status.
grpc::Status StreamWith(pb::Reaction::Stub* stub, const pb::SessionConfig* config,
                        const std::vector<pb::StreamRequest>& requests) {
  OpenStream s;
  s.Open(stub);
  if (config != nullptr) s.SendConfig(*config);
  for (const auto& r : requests) s.rw->Write(r);
  s.rw->WritesDone();
  pb::StreamResponse resp;
  while (s.rw->Read(&resp)) {
  }
  return s.rw->Finish();
}

TEST_F(ServerFixture, HealthIsNotServingUntilModelsAreLoaded) {
  WriteTinyModel(root_, "tiny", "1", 1);
  absl::Notification release;
  options_.before_first_load = [&release] { release.WaitForNotification(); };
  StartServer(/*wait=*/false);
  EXPECT_EQ(Health(channel_.get(), ""), HealthStatus::NOT_SERVING);
  EXPECT_EQ(Health(channel_.get(), "mixmatch.v1.Reaction"), HealthStatus::NOT_SERVING);
  {
    grpc::ClientContext ctx;
    pb::ListModelsResponse resp;
    EXPECT_EQ(stub_->ListModels(&ctx, {}, &resp).error_code(), grpc::StatusCode::UNAVAILABLE);
  }
  release.Notify();
  ASSERT_TRUE(server_->WaitUntilLoaded(absl::Seconds(10)));
  EXPECT_EQ(Health(channel_.get(), ""), HealthStatus::SERVING);
  EXPECT_EQ(Health(channel_.get(), "mixmatch.v1.Reaction"), HealthStatus::SERVING);
}

TEST_F(ServerFixture, ListAndDescribeModels) {
  WriteTinyModel(root_, "tiny", "1", 1, true, 2);
  WriteTinyModel(root_, "tiny", "2", 2, true, 2);
  WriteTinyModel(root_, "offline", "1", 3, false);
  StartServer();
  grpc::ClientContext ctx;
  pb::ListModelsResponse list;
  ASSERT_TRUE(stub_->ListModels(&ctx, {}, &list).ok());
  ASSERT_EQ(list.models_size(), 3);
  EXPECT_EQ(list.models(0).name(), "offline");
  EXPECT_EQ(list.models(0).variant(), pb::VARIANT_OFFLINE);
  EXPECT_FALSE(list.models(0).streamable());
  EXPECT_EQ(list.models(2).version(), "2");
  EXPECT_TRUE(list.models(2).is_default());
  EXPECT_FALSE(list.models(1).is_default());

  grpc::ClientContext ctx2;
  pb::DescribeModelRequest req;
  req.mutable_model()->set_name("tiny");
  pb::ModelDescription d;
  ASSERT_TRUE(stub_->DescribeModel(&ctx2, req, &d).ok());
  EXPECT_EQ(d.version(), "2");
  EXPECT_EQ(d.versions_size(), 2);
  EXPECT_EQ(d.skeleton().joint_names_size(), 15);
  EXPECT_EQ(d.skeleton().joint_names(2), "TORSO");
  EXPECT_EQ(d.skeleton().parents_size(), 15);
  EXPECT_EQ(d.skeleton().parts_size(), 5);
  EXPECT_EQ(d.class_names_size(), 6);
  EXPECT_EQ(d.class_names(1), "pushing");
  EXPECT_DOUBLE_EQ(d.native_fps(), 15);
  EXPECT_EQ(d.window(), 4);
  EXPECT_EQ(d.lookahead(), 2);
  EXPECT_EQ(d.variant(), pb::VARIANT_ONLINE);
  EXPECT_NE(d.card().find("tiny 2"), std::string::npos);

  grpc::ClientContext ctx3;
  req.mutable_model()->set_version("7");
  EXPECT_EQ(stub_->DescribeModel(&ctx3, req, &d).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext ctx4;
  req.mutable_model()->set_name("nope");
  const grpc::Status s = stub_->DescribeModel(&ctx4, req, &d);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(s.error_message().find("model.name"), std::string::npos);
}

TEST_F(ServerFixture, GenerateRoundTripEqualsOfflineInference) {
  const std::string online = WriteTinyModel(root_, "tiny", "1", 1, true, 1);
  const std::string offline = WriteTinyModel(root_, "offline", "1", 2, false);
  StartServer();
  Frames leader = SbuLeader();
  if (leader.rows() == 0) leader = SyntheticLeader(25);
  for (const auto& [name, ckpt] : {std::pair{"tiny", online}, std::pair{"offline", offline}}) {
    pb::GenerateRequest req;
    req.mutable_model()->set_name(name);
    req.mutable_label()->add_class_names("pushing");
    for (int t = 0; t < leader.rows(); ++t) *req.add_leader() = ToPose(leader, t);
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    const grpc::Status s = stub_->Generate(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(resp.model_version(), "1");
    ASSERT_EQ(resp.follower_size(), leader.rows());
    const Frames want = OfflineFollower(ckpt, leader, OneHot(6, 1));
    for (int t = 0; t < leader.rows(); ++t) {
      ASSERT_EQ(resp.follower(t).positions_size(), 45);
      for (int i = 0; i < 45; ++i) {
        // Same forward pass; only the per-frame unit maps round differently (~1e-7 m).
        ASSERT_NEAR(resp.follower(t).positions(i), want(t, i), 1e-4) << name << " " << t;
      }
    }
  }
}

TEST_F(ServerFixture, ConventionsMapTheFollowerBackIntoTheClientsFrame) {
  WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  const Frames leader = SyntheticLeader(10);
  auto generate = [&](pb::LengthUnit units, pb::UpAxis up, double scale) {
    pb::GenerateRequest req;
    req.mutable_model()->set_name("tiny");
    req.mutable_label()->add_class_names("kicking");
    req.mutable_convention()->set_units(units);
    req.mutable_convention()->set_up(up);
    for (int t = 0; t < leader.rows(); ++t) {
      pb::Pose* p = req.add_leader();
      for (int j = 0; j < 15; ++j) {
        const float x = leader(t, 3 * j), y = leader(t, 3 * j + 1), z = leader(t, 3 * j + 2);
        const bool zup = up == pb::UP_AXIS_Z;  // Y up -> Z up: (x, -z, y)
        p->add_positions(static_cast<float>(x * scale));
        p->add_positions(static_cast<float>((zup ? -z : y) * scale));
        p->add_positions(static_cast<float>((zup ? y : z) * scale));
      }
    }
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    const grpc::Status s = stub_->Generate(&ctx, req, &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return resp;
  };
  const pb::GenerateResponse m = generate(pb::LENGTH_UNIT_METRES, pb::UP_AXIS_Y, 1);
  const pb::GenerateResponse mm = generate(pb::LENGTH_UNIT_MILLIMETRES, pb::UP_AXIS_Z, 1000);
  ASSERT_EQ(m.follower_size(), 10);
  ASSERT_EQ(mm.follower_size(), 10);
  for (int t = 0; t < 10; ++t) {
    for (int j = 0; j < 15; ++j) {
      const auto& a = m.follower(t).positions();
      const auto& b = mm.follower(t).positions();
      // Same model input up to float rounding of the unit maps: 1e-4 m = 0.1 mm.
      EXPECT_NEAR(b[3 * j] / 1000, a[3 * j], 1e-4);
      EXPECT_NEAR(b[3 * j + 1] / 1000, -a[3 * j + 2], 1e-4);
      EXPECT_NEAR(b[3 * j + 2] / 1000, a[3 * j + 1], 1e-4);
    }
  }
}

TEST_F(ServerFixture, SbuSequenceStreamedFrameByFrameEqualsOfflineInference) {
  MIXMATCH_REQUIRE_SBU();
  const std::string ckpt = WriteTinyModel(root_, "tiny", "1", 5, true, /*lookahead=*/2);
  StartServer();
  const Frames leader = SbuLeader();
  ASSERT_GT(leader.rows(), 10);
  const StreamResult r = StreamAll(stub_.get(), Config("tiny", OneHot(6, 1)), leader);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.started.model_version(), "1");
  EXPECT_EQ(r.started.lookahead(), 2);
  EXPECT_FALSE(r.started.resampling());
  ASSERT_EQ(static_cast<int>(r.frames.size()), leader.rows());
  const Frames want = OfflineFollower(ckpt, leader, OneHot(6, 1));
  for (int t = 0; t < leader.rows(); ++t) {
    EXPECT_EQ(r.frames[t].seq(), static_cast<uint64_t>(100 + t));  // in order
    EXPECT_GE(r.frames[t].server_latency_seconds(), 0);
    EXPECT_EQ(r.frames[t].dropped_total(), 0u);
    ASSERT_EQ(r.frames[t].pose().positions_size(), 45);
    for (int i = 0; i < 45; ++i) {
      // Stepping equals the sequence forward to float rounding (engine tests: 1e-5 in
      // normalised units); unit maps add ~1e-7 m.
      ASSERT_NEAR(r.frames[t].pose().positions(i), want(t, i), 1e-4) << "frame " << t;
    }
  }
  EXPECT_EQ(ActiveSessionsSettled(), 0);
}

// --callback-threads 1: the other callback thread is parked; concurrent streams, Generate and
// health are all served by the one left, answers match those of a lone stream, and shutdown
// (which releases the parked thread first) returns.
TEST_F(ServerFixture, OneCallbackThreadServesConcurrentStreamsAndShutsDown) {
  WriteTinyModel(root_, "tiny", "1", 5, true, 0);
  options_.listen.callback_threads = 1;
  StartServer();
  EXPECT_EQ(Health(channel_.get(), ""), HealthStatus::SERVING);
  const Frames leader = SyntheticLeader(20);
  const StreamResult alone = StreamAll(stub_.get(), Config("tiny", OneHot(6, 3)), leader);
  ASSERT_TRUE(alone.status.ok()) << alone.status.error_message();
  ASSERT_EQ(alone.frames.size(), leader.rows());
  std::vector<StreamResult> results(6);
  std::vector<std::thread> clients;
  for (auto& r : results) {
    clients.emplace_back([&] { r = StreamAll(stub_.get(), Config("tiny", OneHot(6, 3)), leader); });
  }
  pb::GenerateRequest req;
  req.mutable_model()->set_name("tiny");
  req.mutable_label()->add_class_names("hugging");
  for (int t = 0; t < leader.rows(); ++t) *req.add_leader() = ToPose(leader, t);
  grpc::ClientContext ctx;
  pb::GenerateResponse resp;
  const grpc::Status g = stub_->Generate(&ctx, req, &resp);
  for (std::thread& c : clients) c.join();
  EXPECT_TRUE(g.ok()) << g.error_message();
  EXPECT_EQ(resp.follower_size(), leader.rows());
  for (const StreamResult& r : results) {
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    ASSERT_EQ(r.frames.size(), alone.frames.size());
    for (size_t t = 0; t < r.frames.size(); ++t) {
      for (int i = 0; i < 45; ++i) {  // batched with the others: float rounding may differ
        ASSERT_NEAR(r.frames[t].pose().positions(i), alone.frames[t].pose().positions(i), 1e-5);
      }
    }
  }
  server_->Shutdown();
  server_.reset();
}

// --unix-socket: the same services on a Unix-domain socket; a stream over it answers like one
// over TCP. A socket the server cannot create is an error at start.
TEST_F(ServerFixture, UnixSocketServesTheSameStreams) {
  WriteTinyModel(root_, "tiny", "1", 5, true, 0);
  const std::string path = root_ + "/mixmatch.sock";
  options_.listen.unix_socket = path;
  StartServer();
  auto unix_channel = grpc::CreateChannel("unix:" + path, grpc::InsecureChannelCredentials());
  auto unix_stub = pb::Reaction::NewStub(unix_channel);
  EXPECT_EQ(Health(unix_channel.get(), ""), HealthStatus::SERVING);
  const Frames leader = SyntheticLeader(12);
  const StreamResult over_unix = StreamAll(unix_stub.get(), Config("tiny", OneHot(6, 2)), leader);
  const StreamResult over_tcp = StreamAll(stub_.get(), Config("tiny", OneHot(6, 2)), leader);
  ASSERT_TRUE(over_unix.status.ok()) << over_unix.status.error_message();
  ASSERT_TRUE(over_tcp.status.ok()) << over_tcp.status.error_message();
  ASSERT_EQ(over_unix.frames.size(), leader.rows());
  ASSERT_EQ(over_tcp.frames.size(), over_unix.frames.size());
  for (size_t t = 0; t < over_unix.frames.size(); ++t) {
    for (int i = 0; i < 45; ++i) {
      ASSERT_EQ(over_unix.frames[t].pose().positions(i), over_tcp.frames[t].pose().positions(i));
    }
  }
  server_->Shutdown();
  server_.reset();

  // The socket left behind is replaced by the next server.
  StartServer();
  EXPECT_EQ(Health(unix_channel.get(), ""), HealthStatus::SERVING);
  server_->Shutdown();
  server_.reset();

  // A path in no directory, or a file that is not a socket: the start fails and names it.
  const std::string plain = root_ + "/plain-file";
  { std::ofstream(plain) << "not a socket"; }
  for (const std::string& bad_path : {root_ + "/no/such/dir/mixmatch.sock", plain}) {
    options_.listen.unix_socket = bad_path;
    auto bad = server::ReactionServer::Start(options_);
    ASSERT_FALSE(bad.ok()) << bad_path;
    EXPECT_EQ(bad.status().code(), absl::StatusCode::kUnavailable);
    EXPECT_TRUE(absl::StrContains(bad.status().message(), bad_path)) << bad.status();
  }
}

TEST_F(ServerFixture, LabelChangeMidStreamChangesOnlyLaterFrames) {
  WriteTinyModel(root_, "tiny", "1", 5);
  StartServer();
  const Frames leader = SyntheticLeader(20);
  const StreamResult base = StreamAll(stub_.get(), Config("tiny", OneHot(6, 0)), leader);
  pb::Label hug;
  hug.add_class_names("hugging");
  const StreamResult changed =
      StreamAll(stub_.get(), Config("tiny", OneHot(6, 0)), leader, {{10, hug}});
  ASSERT_TRUE(base.status.ok());
  ASSERT_TRUE(changed.status.ok()) << changed.status.error_message();
  ASSERT_EQ(base.frames.size(), 20u);
  ASSERT_EQ(changed.frames.size(), 20u);
  for (int t = 0; t < 20; ++t) {
    double diff = 0;
    for (int i = 0; i < 45; ++i) {
      diff = std::max<double>(diff, std::fabs(base.frames[t].pose().positions(i) -
                                              changed.frames[t].pose().positions(i)));
    }
    if (t < 10) {
      EXPECT_EQ(diff, 0) << "frame " << t;  // same computation, bit for bit
    } else {
      EXPECT_GT(diff, 0) << "frame " << t;
    }
  }
}

TEST_F(ServerFixture, StreamAtTwiceTheModelRateResamples) {
  WriteTinyModel(root_, "tiny", "1", 5);
  StartServer();
  const Frames leader = SyntheticLeader(30);
  const StreamResult r = StreamAll(stub_.get(), Config("tiny", OneHot(6, 0), 30), leader);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_TRUE(r.started.resampling());
  ASSERT_EQ(r.frames.size(), 30u);
  for (int t = 0; t < 30; ++t) EXPECT_EQ(r.frames[t].seq(), static_cast<uint64_t>(100 + t));
}

// --tick-phase spread: sessions start their model grids at different phases; every frame is
// still answered once, in order, and a direct-rate stream still equals offline inference.
TEST_F(ServerFixture, SpreadTickPhaseAnswersEveryFrame) {
  const std::string ckpt = WriteTinyModel(root_, "tiny", "1", 5);
  options_.streams.spread_tick_phase = true;
  StartServer();
  const Frames leader = SyntheticLeader(30);
  std::vector<StreamResult> runs;
  for (int k = 0; k < 3; ++k) {
    runs.push_back(StreamAll(stub_.get(), Config("tiny", OneHot(6, 0), 90), leader));
    const StreamResult& r = runs.back();
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    ASSERT_EQ(r.frames.size(), 30u);
    for (int t = 0; t < 30; ++t) EXPECT_EQ(r.frames[t].seq(), static_cast<uint64_t>(100 + t));
  }
  // The same leader, stepped on grids of different phases, gives different followers (with
  // one phase for all, the three runs would answer alike).
  float diff = 0;
  for (int t = 0; t < 30; ++t) {
    for (int i = 0; i < 45; ++i) {
      diff = std::max(diff, std::fabs(runs[0].frames[t].pose().positions(i) -
                                      runs[1].frames[t].pose().positions(i)));
    }
  }
  EXPECT_GT(diff, 1e-3);
  const StreamResult direct = StreamAll(stub_.get(), Config("tiny", OneHot(6, 0), 15), leader);
  ASSERT_TRUE(direct.status.ok()) << direct.status.error_message();
  const Frames want = OfflineFollower(ckpt, leader, OneHot(6, 0));
  ASSERT_EQ(direct.frames.size(), 30u);
  for (int t = 0; t < 30; ++t) {
    for (int i = 0; i < 45; ++i) {
      // Tolerance: streaming (GeneratorStepper, batched) against GeneratorForward on the whole
      // sequence: the same float32 math in another summation order, far below the 1e-2 a wrong
      // frame or label shows
      ASSERT_NEAR(direct.frames[t].pose().positions(i), want(t, i), 1e-4) << t;
    }
  }
}

TEST_F(ServerFixture, BadInputsGiveTheirCodesAndNameTheField) {
  WriteTinyModel(root_, "tiny", "1", 1);
  WriteTinyModel(root_, "offline", "1", 2, false);
  StartServer();
  const pb::SessionConfig good = Config("tiny", OneHot(6, 0));
  const pb::Pose pose = ToPose(SyntheticLeader(1), 0);
  auto frame = [&](const pb::Pose& p, uint64_t seq = 1) {
    pb::StreamRequest r;
    r.mutable_frame()->set_seq(seq);
    *r.mutable_frame()->mutable_pose() = p;
    return r;
  };
  struct Case {
    std::string what;
    grpc::Status status;
    grpc::StatusCode code;
    std::string field;
  };
  std::vector<Case> cases;
  {
    pb::Pose short_pose = pose;
    short_pose.mutable_positions()->RemoveLast();
    cases.push_back({"wrong joint count", StreamWith(stub_.get(), &good, {frame(short_pose)}),
                     grpc::StatusCode::INVALID_ARGUMENT, "frame.pose.positions"});
  }
  {
    pb::Pose nan = pose;
    nan.set_positions(4, std::nanf(""));
    cases.push_back({"NaN", StreamWith(stub_.get(), &good, {frame(nan)}),
                     grpc::StatusCode::INVALID_ARGUMENT, "frame.pose.positions[4]"});
    pb::Pose inf = pose;
    inf.set_positions(5, INFINITY);
    cases.push_back({"infinity", StreamWith(stub_.get(), &good, {frame(inf)}),
                     grpc::StatusCode::INVALID_ARGUMENT, "frame.pose.positions[5]"});
    pb::Pose huge = pose;
    huge.set_positions(6, 1e7f);
    cases.push_back({"absurd magnitude", StreamWith(stub_.get(), &good, {frame(huge)}),
                     grpc::StatusCode::INVALID_ARGUMENT, "frame.pose.positions[6]"});
  }
  {
    pb::SessionConfig c = Config("tiny", {1, 0, 0});
    cases.push_back({"label length", StreamWith(stub_.get(), &c, {}),
                     grpc::StatusCode::INVALID_ARGUMENT, "config.label.values"});
    pb::SessionConfig n = Config("tiny", {});
    n.mutable_label()->add_class_names("dancing");
    cases.push_back({"unknown class", StreamWith(stub_.get(), &n, {}),
                     grpc::StatusCode::INVALID_ARGUMENT, "config.label.class_names[0]"});
    pb::StreamRequest bad_label = frame(pose);
    bad_label.mutable_frame()->mutable_label()->add_values(1);
    cases.push_back({"frame label length", StreamWith(stub_.get(), &good, {bad_label}),
                     grpc::StatusCode::INVALID_ARGUMENT, "frame.label.values"});
  }
  cases.push_back({"frame before config", StreamWith(stub_.get(), nullptr, {frame(pose)}),
                   grpc::StatusCode::FAILED_PRECONDITION, "frame"});
  {
    pb::StreamRequest again;
    *again.mutable_config() = good;
    cases.push_back({"config twice", StreamWith(stub_.get(), &good, {again}),
                     grpc::StatusCode::FAILED_PRECONDITION, "config"});
    pb::SessionConfig off = Config("offline", OneHot(6, 0));
    cases.push_back({"offline model stream", StreamWith(stub_.get(), &off, {}),
                     grpc::StatusCode::FAILED_PRECONDITION, "config.model"});
    pb::SessionConfig unknown = Config("nope", OneHot(6, 0));
    cases.push_back({"unknown model", StreamWith(stub_.get(), &unknown, {}),
                     grpc::StatusCode::NOT_FOUND, "config.model.name"});
    pb::SessionConfig version = Config("tiny", OneHot(6, 0));
    version.mutable_model()->set_version("9");
    cases.push_back({"unknown version", StreamWith(stub_.get(), &version, {}),
                     grpc::StatusCode::NOT_FOUND, "config.model.version"});
    pb::SessionConfig fps = Config("tiny", OneHot(6, 0), -3);
    cases.push_back({"negative fps", StreamWith(stub_.get(), &fps, {}),
                     grpc::StatusCode::INVALID_ARGUMENT, "config.fps"});
  }
  cases.push_back({"seq not increasing",
                   StreamWith(stub_.get(), &good, {frame(pose, 5), frame(pose, 5)}),
                   grpc::StatusCode::INVALID_ARGUMENT, "frame.seq"});
  {
    pb::GenerateRequest req;
    req.mutable_model()->set_name("tiny");
    req.mutable_label()->add_values(1);
    *req.add_leader() = pose;
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    cases.push_back({"generate label", stub_->Generate(&ctx, req, &resp),
                     grpc::StatusCode::INVALID_ARGUMENT, "label.values"});
    pb::GenerateRequest empty;
    empty.mutable_model()->set_name("tiny");
    empty.mutable_label()->add_class_names("kicking");
    grpc::ClientContext ctx2;
    cases.push_back({"generate no frames", stub_->Generate(&ctx2, empty, &resp),
                     grpc::StatusCode::INVALID_ARGUMENT, "leader"});
    pb::GenerateRequest nan = empty;
    *nan.add_leader() = pose;
    *nan.add_leader() = pose;
    nan.mutable_leader(1)->set_positions(0, NAN);
    grpc::ClientContext ctx3;
    cases.push_back({"generate NaN", stub_->Generate(&ctx3, nan, &resp),
                     grpc::StatusCode::INVALID_ARGUMENT, "leader[1].positions[0]"});
  }
  for (const Case& c : cases) {
    EXPECT_EQ(c.status.error_code(), c.code) << c.what << ": " << c.status.error_message();
    EXPECT_NE(c.status.error_message().find(c.field), std::string::npos)
        << c.what << ": \"" << c.status.error_message() << "\" should name " << c.field;
  }
  // The server survived all of it and still streams.
  const StreamResult ok = StreamAll(stub_.get(), good, SyntheticLeader(5));
  EXPECT_TRUE(ok.status.ok());
  EXPECT_EQ(ok.frames.size(), 5u);
}

TEST_F(ServerFixture, ConcurrentStreamsAreBatchedAndIndependent) {
  const std::string ckpt = WriteTinyModel(root_, "tiny", "1", 9);
  options_.batching.max_batch_wait = absl::Milliseconds(2);
  options_.batching.max_batch = 16;
  StartServer();
  const Frames leader = SyntheticLeader(30);
  const Frames want = OfflineFollower(ckpt, leader, OneHot(6, 3));
  constexpr int kStreams = 8;
  std::vector<StreamResult> results(kStreams);
  std::vector<std::thread> threads;
  for (int i = 0; i < kStreams; ++i) {
    threads.emplace_back(
        [&, i] { results[i] = StreamAll(stub_.get(), Config("tiny", OneHot(6, 3)), leader); });
  }
  for (auto& t : threads) t.join();
  for (const StreamResult& r : results) {
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    ASSERT_EQ(r.frames.size(), 30u);
    for (int t = 0; t < 30; ++t) {
      for (int i = 0; i < 45; ++i) {
        ASSERT_NEAR(r.frames[t].pose().positions(i), want(t, i), 1e-4);  // as above
      }
    }
  }
  // Several sessions shared a step (the histogram's sum exceeds its count).
  const std::string m = server_->MetricsText();
  std::smatch sum, count;
  ASSERT_TRUE(std::regex_search(m, sum, std::regex("mixmatch_step_batch_size_sum ([0-9.e+]+)")));
  ASSERT_TRUE(
      std::regex_search(m, count, std::regex("mixmatch_step_batch_size_count ([0-9.e+]+)")));
  EXPECT_GT(std::stod(sum[1]), std::stod(count[1]));
}

TEST_F(ServerFixture, DisconnectAndIdleTimeoutFreeTheSession) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.streams.idle_timeout = absl::Milliseconds(200);
  StartServer();
  const pb::Pose pose = ToPose(SyntheticLeader(1), 0);
  {
    OpenStream s;
    s.Open(stub_.get());
    ASSERT_TRUE(s.SendConfig(Config("tiny", OneHot(6, 0))));
    ASSERT_TRUE(s.SendFrame(1, pose));
    pb::StreamResponse resp;
    ASSERT_TRUE(s.rw->Read(&resp));  // started
    ASSERT_TRUE(s.rw->Read(&resp));  // the frame's answer
    EXPECT_EQ(server_->active_sessions(), 1);
    s.ctx.TryCancel();  // the client goes away
    s.rw->Finish();
  }
  EXPECT_EQ(ActiveSessionsSettled(), 0);
  {
    OpenStream s;
    s.Open(stub_.get());
    ASSERT_TRUE(s.SendConfig(Config("tiny", OneHot(6, 0))));
    pb::StreamResponse resp;
    while (s.rw->Read(&resp)) {
    }
    const grpc::Status st = s.rw->Finish();  // nothing sent: the server times the stream out
    EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
    EXPECT_NE(st.error_message().find("idle"), std::string::npos);
  }
  EXPECT_EQ(ActiveSessionsSettled(), 0);
}

TEST_F(ServerFixture, LimitsGiveResourceExhausted) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.streams.max_sessions = 1;
  options_.listen.max_message_bytes = 2048;
  StartServer();
  OpenStream first;
  first.Open(stub_.get());
  ASSERT_TRUE(first.SendConfig(Config("tiny", OneHot(6, 0))));
  pb::StreamResponse resp;
  ASSERT_TRUE(first.rw->Read(&resp));
  const pb::SessionConfig c = Config("tiny", OneHot(6, 0));
  const grpc::Status second = StreamWith(stub_.get(), &c, {});
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(second.error_message().find("sessions"), std::string::npos);
  pb::Pose big;
  for (int i = 0; i < 1000; ++i) big.add_positions(0.f);
  first.SendFrame(1, big);  // 4 KB > 2 KB
  first.rw->WritesDone();
  while (first.rw->Read(&resp)) {
  }
  EXPECT_EQ(first.rw->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(ServerFixture, SlowReaderDropsOldestAndCountsThem) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.streams.stream_queue = 4;
  StartServer();
  const Frames leader = SyntheticLeader(1);
  OpenStream s;
  s.Open(stub_.get());
  ASSERT_TRUE(s.SendConfig(Config("tiny", OneHot(6, 0))));
  constexpr int kFrames = 3000;  // ~0.7 MB of answers: more than the transport buffers
  for (int t = 0; t < kFrames; ++t) ASSERT_TRUE(s.SendFrame(t + 1, ToPose(leader, 0)));
  s.rw->WritesDone();
  absl::SleepFor(absl::Milliseconds(300));  // read nothing for a while
  pb::StreamResponse resp;
  int frames = 0;
  uint64_t dropped = 0, last_seq = 0;
  while (s.rw->Read(&resp)) {
    if (!resp.has_frame()) continue;
    ++frames;
    EXPECT_GT(resp.frame().seq(), last_seq);  // still in order
    last_seq = resp.frame().seq();
    dropped = resp.frame().dropped_total();
  }
  ASSERT_TRUE(s.rw->Finish().ok());
  EXPECT_GT(dropped, 0u);
  // Every answer was either delivered or counted (the last frames sent carry the final count,
  // unless the final drops came after them: hence <=).
  EXPECT_LE(frames + static_cast<int>(dropped), kFrames);
  EXPECT_GT(frames, 0);
}

TEST_F(ServerFixture, ReloadUnderRunningStreams) {
  const std::string v1 = WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  const Frames leader = SyntheticLeader(12);
  OpenStream old_stream;
  old_stream.Open(stub_.get());
  ASSERT_TRUE(old_stream.SendConfig(Config("tiny", OneHot(6, 2))));
  for (int t = 0; t < 6; ++t) ASSERT_TRUE(old_stream.SendFrame(t + 1, ToPose(leader, t)));

  const std::string v2 = WriteTinyModel(root_, "tiny", "2", 2);
  WriteTinyModel(root_, "tiny", "3", 3);
  ASSERT_TRUE(WriteFileAtomic(root_ + "/tiny/3/model.safetensors", "broken").ok());
  grpc::ClientContext ctx;
  pb::ReloadModelsResponse reload;
  ASSERT_TRUE(admin_->ReloadModels(&ctx, {}, &reload).ok());
  ASSERT_EQ(reload.results_size(), 3);
  EXPECT_TRUE(reload.results(1).ok());
  EXPECT_FALSE(reload.results(2).ok());  // the broken new version is not served
  EXPECT_FALSE(reload.results(2).error().empty());
  EXPECT_EQ(reload.loaded(), 2);

  const StreamResult fresh = StreamAll(stub_.get(), Config("tiny", OneHot(6, 2)), leader);
  ASSERT_TRUE(fresh.status.ok());
  EXPECT_EQ(fresh.started.model_version(), "2");
  const Frames want2 = OfflineFollower(v2, leader, OneHot(6, 2));
  // Tolerance: streaming against whole-sequence inference, float32 (as above)
  EXPECT_NEAR(fresh.frames[11].pose().positions(0), want2(11, 0), 1e-4);

  for (int t = 6; t < 12; ++t) ASSERT_TRUE(old_stream.SendFrame(t + 1, ToPose(leader, t)));
  old_stream.rw->WritesDone();
  pb::StreamResponse resp;
  std::vector<pb::FollowerFrame> frames;
  std::string version;
  while (old_stream.rw->Read(&resp)) {
    if (resp.has_started()) version = resp.started().model_version();
    if (resp.has_frame()) frames.push_back(resp.frame());
  }
  ASSERT_TRUE(old_stream.rw->Finish().ok());
  EXPECT_EQ(version, "1");
  ASSERT_EQ(frames.size(), 12u);
  const Frames want1 = OfflineFollower(v1, leader, OneHot(6, 2));
  for (int t = 0; t < 12; ++t) {
    // Tolerance: streaming against whole-sequence inference, float32 (as above)
    for (int i = 0; i < 45; ++i) ASSERT_NEAR(frames[t].pose().positions(i), want1(t, i), 1e-4);
  }
}

// Generate's queue is bounded (RESOURCE_EXHAUSTED beyond, counted), calls abandoned while they
// wait are not run, and at shutdown the waiting calls end UNAVAILABLE at once.
TEST_F(ServerFixture, GenerateQueueIsBoundedAndAbandonedCallsAreNotRun) {
  WriteTinyModel(root_, "tiny", "1", 1);
  absl::Mutex mu;
  bool hold = true;
  std::atomic<int> runs{0};
  absl::Notification first_running, third_running;
  options_.generate.max_generate_queue = 3;
  options_.before_generate = [&] {
    const int n = ++runs;
    if (n == 1) first_running.Notify();
    if (n == 3) third_running.Notify();
    absl::MutexLock lock(&mu);
    mu.Await(absl::Condition(
        +[](bool* h) { return !*h; }, &hold));
  };
  StartServer();
  pb::GenerateRequest req;
  req.mutable_model()->set_name("tiny");
  req.mutable_label()->add_class_names("pushing");
  *req.add_leader() = ToPose(SyntheticLeader(1), 0);
  auto call = [&](absl::Duration deadline) {
    grpc::ClientContext ctx;
    if (deadline != absl::InfiniteDuration()) {
      ctx.set_deadline(absl::ToChronoTime(absl::Now() + deadline));
    }
    pb::GenerateResponse resp;
    return stub_->Generate(&ctx, req, &resp);
  };
  grpc::Status held;
  std::thread holder([&] { held = call(absl::InfiniteDuration()); });
  ASSERT_TRUE(first_running.WaitForNotificationWithTimeout(absl::Seconds(30)));
  // Three calls wait (their clients give up after 300 ms); a fourth is refused at once.
  std::vector<grpc::Status> waited(3);
  std::vector<std::thread> waiters;
  for (int i = 0; i < 3; ++i) {
    waiters.emplace_back([&, i] { waited[i] = call(absl::Milliseconds(300)); });
  }
  for (int i = 0;
       i < 500 && server_->MetricsText().find("mixmatch_generate_queued 3") == std::string::npos;
       ++i) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  const grpc::Status refused = call(absl::InfiniteDuration());
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find("--max-generate-queue"), std::string::npos);
  for (auto& t : waiters) t.join();
  for (const grpc::Status& w : waited)
    EXPECT_EQ(w.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  // The server's deadline of a call is its arrival plus the client's 300 ms, so it passes
  // later than the client's by the time the request took to arrive (and the client's cancel
  // arrives later too): under load that is tens of ms. Release the running call only once
  // the server has surely seen all three abandoned.
  absl::SleepFor(absl::Milliseconds(300));
  {
    absl::MutexLock lock(&mu);
    hold = false;
  }
  holder.join();
  EXPECT_TRUE(held.ok()) << held.error_message();
  // The work thread drops the abandoned calls as it reaches them; then the queue is free.
  for (int i = 0;
       i < 2000 && server_->MetricsText().find("mixmatch_generate_queued 0") == std::string::npos;
       ++i) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  EXPECT_TRUE(call(absl::Seconds(30)).ok());  // the next call runs at once
  EXPECT_EQ(runs.load(), 2);                  // the three abandoned ones never ran
  const std::string metrics = server_->MetricsText();
  EXPECT_NE(metrics.find("mixmatch_generate_rejected_total 1"), std::string::npos) << metrics;
  // Abandoned: CANCELLED or DEADLINE_EXCEEDED, as the server saw the passed deadline first.
  auto count = [&](const std::string& code) {
    std::smatch m;
    const std::regex re("mixmatch_rpcs_total\\{code=\"" + code +
                        "\",method=\"Generate\"\\} ([0-9]+)");
    return std::regex_search(metrics, m, re) ? std::stoi(m[1]) : 0;
  };
  EXPECT_EQ(count("CANCELLED") + count("DEADLINE_EXCEEDED"), 3) << metrics;

  // Shutdown: a waiting call ends UNAVAILABLE without waiting for the running one's turn.
  {
    absl::MutexLock lock(&mu);
    hold = true;
  }
  std::thread holder2([&] { held = call(absl::InfiniteDuration()); });
  ASSERT_TRUE(third_running.WaitForNotificationWithTimeout(absl::Seconds(30)));
  grpc::Status queued;
  std::thread waiter([&] { queued = call(absl::InfiniteDuration()); });
  for (int i = 0;
       i < 500 && server_->MetricsText().find("mixmatch_generate_queued 1") == std::string::npos;
       ++i) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  std::thread stopper([&] { server_->Shutdown(); });
  waiter.join();  // answered while the running call still holds the work thread
  EXPECT_EQ(queued.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(queued.error_message().find("shutting down"), std::string::npos)
      << queued.error_message();
  {
    absl::MutexLock lock(&mu);
    hold = false;
  }
  holder2.join();
  stopper.join();
  EXPECT_EQ(runs.load(), 3);
}

// Every RPC is counted with its status: the handlers' own (Generate), health checks, the
// Augmentation service's, and a call gRPC refuses for its size before any handler runs.
TEST_F(ServerFixture, EveryRpcIsCountedWithItsCode) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.listen.max_message_bytes = 64 << 10;
  StartServer();
  EXPECT_EQ(Health(channel_.get(), ""), HealthStatus::SERVING);
  {
    auto aug = pb::Augmentation::NewStub(channel_);
    grpc::ClientContext ctx;
    pb::ListJobsResponse resp;
    EXPECT_EQ(aug->ListJobs(&ctx, {}, &resp).error_code(), grpc::StatusCode::UNAVAILABLE);
  }
  {
    pb::GenerateRequest req;
    req.mutable_model()->set_name("tiny");
    req.mutable_label()->add_class_names("pushing");
    req.add_leader()->mutable_positions()->Resize(1 << 18, 0.5f);  // 1 MiB
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    EXPECT_EQ(stub_->Generate(&ctx, req, &resp).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  std::string m = server_->MetricsText();
  for (const char* series : {"mixmatch_rpcs_total{code=\"OK\",method=\"Check\"} 1",
                             "mixmatch_rpcs_total{code=\"UNAVAILABLE\",method=\"ListJobs\"} 1"}) {
    EXPECT_NE(m.find(series), std::string::npos) << series << "\n" << m;
  }
  // gRPC refuses the oversized Generate before any handler or interceptor sees it: only its
  // own count (channelz, sampled once a second) has it, as a call started that neither
  // succeeded nor failed through a handler.
  for (int i = 0;
       i < 300 && m.find("mixmatch_grpc_calls_total{result=\"started\"} 3") == std::string::npos;
       ++i) {
    absl::SleepFor(absl::Milliseconds(10));
    m = server_->MetricsText();
  }
  EXPECT_NE(m.find("mixmatch_grpc_calls_total{result=\"started\"} 3"), std::string::npos) << m;
  EXPECT_NE(m.find("mixmatch_grpc_calls_total{result=\"succeeded\"} 1"), std::string::npos) << m;
  EXPECT_NE(m.find("mixmatch_grpc_calls_total{result=\"failed\"} 1"), std::string::npos) << m;
}

// A failed reload of a version that serves on is visible: ListModels and DescribeModel say
// load_ok = false with the error, and mixmatch_model_load_ok is 0 for it.
TEST_F(ServerFixture, AFailedReloadShowsInTheDescriptionAndAMetric) {
  const std::string path = WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  {
    grpc::ClientContext ctx;
    pb::ListModelsResponse list;
    ASSERT_TRUE(stub_->ListModels(&ctx, {}, &list).ok());
    ASSERT_EQ(list.models_size(), 1);
    EXPECT_TRUE(list.models(0).load_ok());
    EXPECT_EQ(list.models(0).checkpoint_sha256().size(), 64u);
    EXPECT_GT(list.models(0).last_load_attempt_unix_ms(), 0);
  }
  EXPECT_NE(server_->MetricsText().find("mixmatch_model_load_ok{model=\"tiny\",version=\"1\"} 1"),
            std::string::npos);
  ASSERT_TRUE(WriteFileAtomic(path, "garbage").ok());
  ASSERT_TRUE(server_->Reload().ok());
  grpc::ClientContext ctx;
  pb::DescribeModelRequest req;
  req.mutable_model()->set_name("tiny");
  pb::ModelDescription d;
  ASSERT_TRUE(stub_->DescribeModel(&ctx, req, &d).ok());  // the old copy still serves
  EXPECT_FALSE(d.load_ok());
  EXPECT_NE(d.last_load_error().find("model.safetensors"), std::string::npos)
      << d.last_load_error();
  EXPECT_NE(server_->MetricsText().find("mixmatch_model_load_ok{model=\"tiny\",version=\"1\"} 0"),
            std::string::npos)
      << server_->MetricsText();
}

// Streams still running at the drain deadline end with UNAVAILABLE naming the drain (not
// gRPC's "Cancelling all calls").
TEST_F(ServerFixture, StreamsCutByTheDrainDeadlineAreToldWhy) {
  WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  OpenStream running;
  running.Open(stub_.get());
  ASSERT_TRUE(running.SendConfig(Config("tiny", OneHot(6, 0))));
  pb::StreamResponse resp;
  ASSERT_TRUE(running.rw->Read(&resp));
  server_->Drain(absl::Milliseconds(200));
  while (running.rw->Read(&resp)) {
  }
  const grpc::Status s = running.rw->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(s.error_message().find("server is draining"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("--drain-timeout"), std::string::npos) << s.error_message();
  server_->Shutdown();
}

TEST_F(ServerFixture, DrainRefusesNewStreamsAndLetsRunningOnesFinish) {
  WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  OpenStream running;
  running.Open(stub_.get());
  ASSERT_TRUE(running.SendConfig(Config("tiny", OneHot(6, 0))));
  pb::StreamResponse resp;
  ASSERT_TRUE(running.rw->Read(&resp));
  std::thread drain([this] { server_->Drain(absl::Seconds(10)); });
  for (int i = 0; i < 200 && Health(channel_.get(), "") == HealthStatus::SERVING; ++i) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  EXPECT_EQ(Health(channel_.get(), ""), HealthStatus::NOT_SERVING);
  const pb::SessionConfig c = Config("tiny", OneHot(6, 0));
  EXPECT_EQ(StreamWith(stub_.get(), &c, {}).error_code(), grpc::StatusCode::UNAVAILABLE);
  {  // Generate too.
    pb::GenerateRequest req;
    req.mutable_model()->set_name("tiny");
    req.mutable_label()->add_class_names("pushing");
    *req.add_leader() = ToPose(SyntheticLeader(1), 0);
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    const grpc::Status s = stub_->Generate(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_NE(s.error_message().find("draining"), std::string::npos);
  }
  // The running stream still works and ends normally.
  ASSERT_TRUE(running.SendFrame(1, ToPose(SyntheticLeader(1), 0)));
  running.rw->WritesDone();
  int frames = 0;
  while (running.rw->Read(&resp)) frames += resp.has_frame();
  EXPECT_TRUE(running.rw->Finish().ok());
  EXPECT_EQ(frames, 1);
  drain.join();
  EXPECT_EQ(ActiveSessionsSettled(), 0);
  server_->Shutdown();
}

std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return "";
  }
  const std::string req = "GET " + path + " HTTP/1.0\r\nHost: localhost\r\n\r\n";
  if (write(fd, req.data(), req.size()) < 0) return "";
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = read(fd, buf, sizeof(buf))) > 0;) out.append(buf, n);
  close(fd);
  return out;
}

TEST_F(ServerFixture, MetricsEndpointServesValidExposition) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.listen.metrics_port = 0;
  options_.listen.metrics_host = "127.0.0.1";
  StartServer();
  ASSERT_GT(server_->metrics_port(), 0);
  StreamAll(stub_.get(), Config("tiny", OneHot(6, 0)), SyntheticLeader(5));
  ASSERT_EQ(ActiveSessionsSettled(), 0);  // the stream's RPC metrics are recorded in OnDone
  const std::string resp = HttpGet(server_->metrics_port(), "/metrics");
  ASSERT_NE(resp.find("200 OK"), std::string::npos) << resp.substr(0, 200);
  const std::string body = resp.substr(resp.find("\r\n\r\n") + 4);
  for (const char* name :
       {"mixmatch_rpcs_total", "mixmatch_rpc_duration_seconds", "mixmatch_step_duration_seconds",
        "mixmatch_step_batch_size", "mixmatch_active_sessions", "mixmatch_frames_in_total",
        "mixmatch_frames_out_total", "mixmatch_frames_dropped_total", "mixmatch_models_loaded",
        "mixmatch_model_load_duration_seconds", "mixmatch_build_info"}) {
    EXPECT_NE(body.find(std::string("# TYPE ") + name), std::string::npos) << name;
  }
  EXPECT_NE(body.find("mixmatch_frames_in_total 5"), std::string::npos);
  EXPECT_NE(body.find("mixmatch_models_loaded 1"), std::string::npos);
  // One latency sample per answer, a bucket at the 90 fps budget, and the session limit.
  EXPECT_NE(body.find("mixmatch_frame_latency_seconds_count 5"), std::string::npos) << body;
  EXPECT_NE(body.find("mixmatch_frame_latency_seconds_bucket{le=\"0.0111\"}"), std::string::npos);
  EXPECT_NE(body.find("mixmatch_session_limit 1024"), std::string::npos);
  // Text exposition format: comments, or `name{labels} value`.
  // Values: floats, or Inf / NaN, which Prometheus parses case-insensitively (Go's ParseFloat).
  const std::regex sample(
      R"(^[a-zA-Z_:][a-zA-Z0-9_:]*(\{([a-zA-Z_][a-zA-Z0-9_]*="[^"]*",?)*\})? ([-+0-9.eE]+|[-+]?[Ii]nf|[Nn]a[Nn])$)");
  const std::regex comment(R"(^# (HELP|TYPE) [a-zA-Z_:][a-zA-Z0-9_:]* .*$)");
  std::istringstream lines(body);
  int n = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.empty()) continue;
    ++n;
    EXPECT_TRUE(std::regex_match(line, comment) || std::regex_match(line, sample)) << line;
  }
  EXPECT_GT(n, 20);
}

}  // namespace
}  // namespace mixmatch::testing
