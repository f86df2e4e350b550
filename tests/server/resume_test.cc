// Streams resumed on another server (SessionConfig.resume, ResumePoint): two in-process
// servers on the same models, a stream broken on the first (drained, or shut down without a
// drain) and continued on the second from its last resume point. The joined answers must be
// the answers of one uninterrupted stream, to the bit: no frame lost, no jump at the seam.
#include <chrono>
#include <functional>
#include <map>
#include <thread>

#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "server/server.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

constexpr int kFrames = 150;      // 90 fps: 10 model frames at 15 fps and more
constexpr uint64_t kSeq0 = 100;   // StreamAll's first seq
constexpr int kResumeEvery = 25;  // leader frames between resume points
constexpr double kFps = 90;

std::vector<float> Values(const pb::FollowerFrame& f) {
  return {f.pose().positions().begin(), f.pose().positions().end()};
}

class ResumeFixture : public ServerFixture {
 protected:
  void SetUp() override {
    ServerFixture::SetUp();
    options_.streams.stream_queue = 4096;  // these clients write every frame before they read
    WriteTinyModel(root_, "tiny", "1", 5, /*online=*/true, /*lookahead=*/1);
    WriteTinyMetricModel(root_, "axis", "1", 5, "axis");
    WriteTinyMetricModel(root_, "start", "1", 5, "axis", "follower_start");
    WriteTinyMetricModel(root_, "lagged", "1", 5, "axis", "follower_start", 10);
    StartServer();  // server A (server_)
    auto b = server::ReactionServer::Start(options_);
    ASSERT_TRUE(b.ok()) << b.status();
    b_ = *std::move(b);
    ASSERT_TRUE(b_->WaitUntilLoaded(absl::Seconds(10)));
    b_channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(b_->port()),
                                     grpc::InsecureChannelCredentials());
    b_stub_ = pb::Reaction::NewStub(b_channel_);
    leader_ = SyntheticLeader(kFrames);
  }
  void TearDown() override {
    if (b_ != nullptr) b_->Shutdown();
    b_.reset();
    ServerFixture::TearDown();
  }

  static pb::StreamRequest Frame(const Frames& leader, int t) {
    pb::StreamRequest r;
    r.mutable_frame()->set_seq(kSeq0 + t);
    r.mutable_frame()->set_timestamp(t / kFps);
    *r.mutable_frame()->mutable_pose() = ToPose(leader, t);
    return r;
  }

  // The stream's config: model_, and for the axis models the follower's start (1 m ahead of the
  // synthetic leader's root, 0.3 m to the side).
  pb::SessionConfig StreamConfig() const {
    pb::SessionConfig c = Config(model_, OneHot(6, 3), kFps);
    if (model_ == "axis" || model_ == "start" || model_ == "lagged") {
      c.mutable_follower_start()->set_x(leader_(0, 6) + 0.3f);
      c.mutable_follower_start()->set_y(leader_(0, 7));
      c.mutable_follower_start()->set_z(leader_(0, 8) - 1.0f);
    }
    return c;
  }

  // What one stream of every frame answers, on server B.
  std::map<uint64_t, pb::FollowerFrame> Reference() {
    const StreamResult ref = StreamAll(b_stub_.get(), StreamConfig(), leader_);
    EXPECT_TRUE(ref.status.ok()) << ref.status.error_message();
    std::map<uint64_t, pb::FollowerFrame> by_seq;
    for (const auto& f : ref.frames) by_seq[f.seq()] = f;
    EXPECT_EQ(by_seq.size(), static_cast<size_t>(kFrames));
    return by_seq;
  }

  // Streams frames [0, cut) to A asking for resume points, each due point awaited before the
  // next frame goes out (so every point lands on its due frame); then breaks the stream with
  // `brk` and reads it to its end. Returns the answers read and the last point.
  void RunOnA(int cut, const std::function<void()>& brk, std::map<uint64_t, pb::FollowerFrame>* got,
              pb::ResumePoint* last, grpc::Status* end) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto rw = stub_->StreamReaction(&ctx);
    pb::StreamRequest first;
    *first.mutable_config() = StreamConfig();
    first.mutable_config()->set_resume_every(kResumeEvery);
    ASSERT_TRUE(rw->Write(first));
    pb::StreamResponse resp;
    auto read = [&] {
      if (!rw->Read(&resp)) return false;
      if (resp.has_frame()) (*got)[resp.frame().seq()] = resp.frame();
      if (resp.has_resume_point()) *last = resp.resume_point();
      return true;
    };
    for (int t = 0; t < cut; ++t) {
      ASSERT_TRUE(rw->Write(Frame(leader_, t)));
      if ((t + 1) % kResumeEvery != 0) continue;
      do {
        ASSERT_TRUE(read());
      } while (!resp.has_resume_point());
      EXPECT_EQ(last->seq(), kSeq0 + t);
    }
    brk();
    while (read()) {
    }
    *end = rw->Finish();
  }

  // RunOnA up to frame `cut`, broken by a drain of server A (its drain timeout 10 s).
  void DrainAAfter(int cut, std::map<uint64_t, pb::FollowerFrame>* got, pb::ResumePoint* last,
                   grpc::Status* end) {
    std::thread drain;
    RunOnA(
        cut, [&] { drain = std::thread([this] { server_->Drain(absl::Seconds(10)); }); }, got, last,
        end);
    drain.join();
  }

  // Continues from `point` on B: sends every frame after point.seq, then ends the stream.
  void ResumeOnB(const pb::ResumePoint& point, std::map<uint64_t, pb::FollowerFrame>* got) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto rw = b_stub_->StreamReaction(&ctx);
    pb::StreamRequest first;
    first.mutable_config()->mutable_model()->set_name(model_);
    first.mutable_config()->set_resume(point.token());
    first.mutable_config()->set_resume_every(kResumeEvery);
    ASSERT_TRUE(rw->Write(first));
    pb::StreamResponse resp;
    ASSERT_TRUE(rw->Read(&resp));
    ASSERT_TRUE(resp.has_started());
    EXPECT_TRUE(resp.started().resumed());
    EXPECT_EQ(resp.started().resumed_after_seq(), point.seq());
    for (int t = static_cast<int>(point.seq() - kSeq0) + 1; t < kFrames; ++t) {
      ASSERT_TRUE(rw->Write(Frame(leader_, t)));
    }
    rw->WritesDone();
    while (rw->Read(&resp)) {
      if (!resp.has_frame()) continue;
      const pb::FollowerFrame& f = resp.frame();
      if (auto it = got->find(f.seq()); it != got->end()) {
        // Answered by A already: B answers it again, identically.
        EXPECT_EQ(Values(f), Values(it->second)) << "seq " << f.seq();
      } else {
        (*got)[f.seq()] = f;
      }
    }
    const grpc::Status s = rw->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
  }

  void ExpectSameAs(const std::map<uint64_t, pb::FollowerFrame>& want,
                    const std::map<uint64_t, pb::FollowerFrame>& got) {
    ASSERT_EQ(got.size(), want.size());  // no frame lost
    for (const auto& [seq, f] : want) {
      ASSERT_EQ(got.count(seq), 1u) << seq;
      // Bit for bit: the seam is where no uninterrupted stream would jump either.
      ASSERT_EQ(Values(got.at(seq)), Values(f)) << "seq " << seq;
    }
  }

  // model_'s stream on A, drained after frame 40 and resumed on B: the frames of one
  // uninterrupted stream, bit for bit.
  void DrainedAtFrame40ContinuesExactlyOnB() {
    const auto want = Reference();
    std::map<uint64_t, pb::FollowerFrame> got;
    pb::ResumePoint last;
    grpc::Status end;
    DrainAAfter(40, &got, &last, &end);
    EXPECT_EQ(end.error_code(), grpc::StatusCode::UNAVAILABLE) << end.error_message();
    ResumeOnB(last, &got);
    ExpectSameAs(want, got);
  }

  std::unique_ptr<server::ReactionServer> b_;
  std::shared_ptr<grpc::Channel> b_channel_;
  std::unique_ptr<pb::Reaction::Stub> b_stub_;
  Frames leader_;
  std::string model_ = "tiny";
};

TEST_F(ResumeFixture, DrainedStreamContinuesOnAnotherServerExactly) {
  const auto want = Reference();
  std::map<uint64_t, pb::FollowerFrame> got;
  pb::ResumePoint last;
  grpc::Status end;
  DrainAAfter(67, &got, &last, &end);  // long before the 10 s: resumable streams end at once
  EXPECT_EQ(end.error_code(), grpc::StatusCode::UNAVAILABLE) << end.error_message();
  EXPECT_TRUE(absl::StrContains(end.error_message(), "ResumePoint")) << end.error_message();
  EXPECT_TRUE(last.final());
  // The drain's point covers the frames the server had read (those still on the wire are sent
  // again), at least every frame of the last periodic point.
  EXPECT_GE(last.seq(), kSeq0 + 49);
  EXPECT_LE(last.seq(), kSeq0 + 66);
  ResumeOnB(last, &got);
  ExpectSameAs(want, got);
  EXPECT_TRUE(absl::StrContains(b_->MetricsText(), "mixmatch_sessions_resumed_total 1"))
      << b_->MetricsText();
}

// A model that faces the follower: its token carries the follower's start position (the
// resumed config may not set it).
TEST_F(ResumeFixture, AxisModelStreamContinuesExactly) {
  model_ = "axis";
  DrainedAtFrame40ContinuesExactlyOnB();
}

// Its origin at the follower's start (moved from the leader's root by the start offset of
// frame 0): the token carries that offset, which a resumed stream cannot recompute.
TEST_F(ResumeFixture, StartOriginModelStreamContinuesExactly) {
  model_ = "start";
  DrainedAtFrame40ContinuesExactlyOnB();
}

// Its origin lagging behind the leader (TrainConfig::origin_lag_frames): the token carries the
// last frame's origin, which the leader's frames after the point cannot recompute.
TEST_F(ResumeFixture, LaggedOriginModelStreamContinuesExactly) {
  model_ = "lagged";
  DrainedAtFrame40ContinuesExactlyOnB();
}

TEST_F(ResumeFixture, StreamOfAServerThatVanishedContinuesFromItsLastPeriodicPoint) {
  const auto want = Reference();
  std::map<uint64_t, pb::FollowerFrame> got;
  pb::ResumePoint last;
  grpc::Status end;
  std::thread stop;
  // No drain: the server goes away with the stream (gRPC cancels it), as a crash would look.
  RunOnA(
      80, [&] { stop = std::thread([this] { server_->Shutdown(); }); }, &got, &last, &end);
  stop.join();
  EXPECT_FALSE(end.ok());
  EXPECT_FALSE(last.final());
  EXPECT_EQ(last.seq(), kSeq0 + 74);  // frames 75..79 are sent again
  EXPECT_TRUE(absl::StrContains(server_->MetricsText(), "mixmatch_resume_points_total 3"))
      << server_->MetricsText();
  ResumeOnB(last, &got);  // resends the frames after the point, some answered already
  ExpectSameAs(want, got);
}

// A client that asks for a point after every frame and does not read: a newer point replaces
// one still queued, so the server holds one token per stream, not one per frame.
TEST_F(ResumeFixture, AClientThatDoesNotReadHoldsOnePointInTheQueue) {
  constexpr int kMany = 1500;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto rw = stub_->StreamReaction(&ctx);
  pb::StreamRequest first;
  *first.mutable_config() = Config("tiny", OneHot(6, 3), kFps);
  first.mutable_config()->set_resume_every(1);
  ASSERT_TRUE(rw->Write(first));
  const Frames leader = SyntheticLeader(kMany);
  for (int t = 0; t < kMany; ++t) ASSERT_TRUE(rw->Write(Frame(leader, t)));
  rw->WritesDone();
  pb::StreamResponse resp;
  int points = 0, frames = 0;
  uint64_t last = 0;
  while (rw->Read(&resp)) {
    frames += resp.has_frame();
    if (resp.has_resume_point()) {
      ++points;
      last = resp.resume_point().seq();
    }
  }
  EXPECT_TRUE(rw->Finish().ok());
  EXPECT_EQ(frames, kMany);
  // What HTTP/2's window took before the client read, plus the one queued: far fewer than one
  // per frame (a tiny model's token is about 2 KB).
  EXPECT_LT(points, kMany / 3) << points;
  EXPECT_GT(points, 0);
  EXPECT_GE(last, kSeq0 + kMany / 2);  // the points that came are recent ones
}

TEST_F(ResumeFixture, BadResumeConfigsAreRefusedPrecisely) {
  // A real token to edit.
  std::map<uint64_t, pb::FollowerFrame> got;
  pb::ResumePoint last;
  grpc::Status end;
  DrainAAfter(30, &got, &last, &end);
  ASSERT_FALSE(last.token().empty());
  auto open = [&](const pb::SessionConfig& c) {
    grpc::ClientContext ctx;
    auto rw = b_stub_->StreamReaction(&ctx);
    pb::StreamRequest first;
    *first.mutable_config() = c;
    rw->Write(first);
    rw->WritesDone();
    pb::StreamResponse resp;
    while (rw->Read(&resp)) {
    }
    return rw->Finish();
  };
  pb::SessionConfig c;
  c.mutable_model()->set_name("tiny");
  c.set_resume(last.token());
  struct Case {
    std::function<void(pb::SessionConfig*)> edit;
    grpc::StatusCode code;
    const char* says;
  };
  internal::SessionSnapshot other;
  ASSERT_TRUE(other.ParseFromString(last.token()));
  other.set_model_version("7");
  const std::string other_token = other.SerializeAsString();
  for (const Case& k : {
           Case{[](pb::SessionConfig* c) { c->mutable_label()->add_values(1); },
                grpc::StatusCode::INVALID_ARGUMENT, "config.label: must be unset"},
           Case{[](pb::SessionConfig* c) { c->set_fps(30); }, grpc::StatusCode::INVALID_ARGUMENT,
                "config.fps: must be unset"},
           Case{[](pb::SessionConfig* c) { c->mutable_follower_start()->set_x(1); },
                grpc::StatusCode::INVALID_ARGUMENT, "config.follower_start: must be unset"},
           Case{[](pb::SessionConfig* c) { c->set_resume("not a token"); },
                grpc::StatusCode::INVALID_ARGUMENT, "config.resume: not a resume token"},
           Case{[](pb::SessionConfig* c) { c->mutable_model()->set_name("other"); },
                grpc::StatusCode::INVALID_ARGUMENT, "config.model asks for other/"},
           Case{[&](pb::SessionConfig* c) { c->set_resume(other_token); },
                grpc::StatusCode::FAILED_PRECONDITION, "tiny/7, which this server does not hold"},
           Case{[](pb::SessionConfig* c) { c->set_resume_every(100001); },
                grpc::StatusCode::INVALID_ARGUMENT, "config.resume_every"},
       }) {
    pb::SessionConfig bad = c;
    k.edit(&bad);
    const grpc::Status s = open(bad);
    EXPECT_EQ(s.error_code(), k.code) << s.error_message();
    EXPECT_TRUE(absl::StrContains(s.error_message(), k.says)) << s.error_message();
  }
  // The unedited config resumes.
  pb::ResumePoint p = last;
  ResumeOnB(p, &got);
}

}  // namespace
}  // namespace mixmatch::testing
