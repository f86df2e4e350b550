// Shared helpers of the server tests: tiny models written as real checkpoints, a real SBU
// leader, the offline reference inference, and an in-process server on a free port.
#ifndef MIXMATCH_TESTS_SERVER_SERVER_TEST_UTIL_H_
#define MIXMATCH_TESTS_SERVER_SERVER_TEST_UTIL_H_

#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/gan/trainer.h"
#include "model/nn/checkpoint.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "server/server.h"
#include "tests/data/test_paths.h"

namespace mixmatch::testing {

namespace pb = ::mixmatch::v1;

// A tiny generator (hidden 6) with random weights: online (causal, window 4) or offline.
inline gan::TrainConfig TinyConfig(bool online, int lookahead, uint64_t seed) {
  gan::TrainConfig c;
  c.generator = online ? gan::GeneratorConfig::Online(4, lookahead) : gan::GeneratorConfig();
  c.generator.stream_hidden = 6;
  c.generator.stream_dense_extra = 4;
  c.discriminator.hidden = 4;
  c.discriminator.layers = 1;
  c.seed = seed;
  c.epochs = 1;
  return c;
}

// Writes <root>/<name>/<version>/model.safetensors (+ card.md) and returns the checkpoint path.
inline std::string WriteTinyModel(const std::string& root, const std::string& name,
                                  const std::string& version, uint64_t seed, bool online = true,
                                  int lookahead = 0) {
  const std::string dir = root + "/" + name + "/" + version;
  std::filesystem::create_directories(dir);
  auto trainer = gan::Trainer::Create(TinyConfig(online, lookahead, seed));
  EXPECT_TRUE(trainer.ok()) << trainer.status();
  nn::Checkpoint ckpt = (*trainer)->ToCheckpoint();
  ckpt.metadata["units"] = "sbu_raw";
  const std::string path = dir + "/model.safetensors";
  EXPECT_TRUE(nn::WriteCheckpoint(path, ckpt, nn::DType::kF32).ok());
  EXPECT_TRUE(
      WriteFileAtomic(dir + "/card.md", "# " + name + " " + version + "\ntest model\n").ok());
  return path;
}

// A tiny online model in the metric geometry of model version 2: units metres, the robust
// heading and exact bones (rest bones of a typical adult, metres, SBU joint order). `heading`,
// `origin` and `origin_lag_frames` as in gan::TrainConfig.
inline std::string WriteTinyMetricModel(const std::string& root, const std::string& name,
                                        const std::string& version, uint64_t seed,
                                        const std::string& heading = "robust",
                                        const std::string& origin = "leader",
                                        double origin_lag_frames = 0) {
  const std::string dir = root + "/" + name + "/" + version;
  std::filesystem::create_directories(dir);
  gan::TrainConfig c = TinyConfig(/*online=*/true, /*lookahead=*/0, seed);
  c.units = "metres";
  c.heading = heading;
  c.origin = origin;
  c.origin_lag_frames = origin_lag_frames;
  c.exact_bones = true;
  c.generator.bone_parents = Skeleton::Sbu15().parents();
  c.generator.rest_bones = {0.21f, 0.22f, 0.0f,  0.15f, 0.29f, 0.28f, 0.15f, 0.30f,
                            0.28f, 0.24f, 0.43f, 0.41f, 0.24f, 0.43f, 0.41f};
  auto trainer = gan::Trainer::Create(c);
  EXPECT_TRUE(trainer.ok()) << trainer.status();
  nn::Checkpoint ckpt = (*trainer)->ToCheckpoint();
  ckpt.metadata["units"] = "metres";
  const std::string path = dir + "/model.safetensors";
  EXPECT_TRUE(nn::WriteCheckpoint(path, ckpt, nn::DType::kF32).ok());
  return path;
}

// The leader of a real SBU sequence (s01s02/04/001, pushing), in metres. Empty without SBU.
inline Frames SbuLeader() {
  const std::string path = SbuDir() + "/s01s02/04/001/skeleton_pos.txt";
  auto text = ReadFileToString(path);
  if (!text.ok()) return Frames();
  auto seq = ParseSbuSequence(*text, path, "s01s02/04/001", Units::kMetres);
  EXPECT_TRUE(seq.ok()) << seq.status();
  return seq.ok() ? seq->leader_frames() : Frames();
}

// A smooth synthetic leader in metres (T frames, 15 joints) for tests that need no real data.
inline Frames SyntheticLeader(int T) {
  Frames f(T, 45);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < 15; ++j) {
      f(t, 3 * j) = 0.1f * static_cast<float>(j % 5) + 0.02f * t;
      f(t, 3 * j + 1) = 0.1f * static_cast<float>(j) - 0.5f + 0.01f * std::sin(0.3f * t + j);
      f(t, 3 * j + 2) = 2.5f + 0.05f * static_cast<float>(j % 3) + 0.005f * t;
    }
  }
  return f;
}

// Offline inference as mixmatch-train generate does it: metres -> raw, the reference
// normalisation, GeneratorForward on the whole sequence, back to metres.
inline Frames OfflineFollower(const std::string& checkpoint, const Frames& leader_metres,
                              const std::vector<float>& label) {
  auto loaded = serving::ReadGenerator(checkpoint);
  EXPECT_TRUE(loaded.ok()) << loaded.status();
  if (!loaded.ok()) return Frames();
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  MotionSequence seq;
  seq.skeleton = std::make_shared<Skeleton>(Skeleton::Sbu15());
  seq.persons[0] = leader_metres;
  seq.persons[1] = leader_metres;
  SbuMetresToRaw(&seq.persons[0]);
  const auto spec = SpecForSkeleton(*seq.skeleton);
  const NormalizedSequence n = Normalize(seq, *spec);
  nn::Mat lab(1, static_cast<int>(label.size()));
  for (size_t k = 0; k < label.size(); ++k) lab(0, k) = label[k];
  nn::Mat y;
  gan::GeneratorCache<float> cache;
  const std::vector<int> lengths = {static_cast<int>(leader_metres.rows())};
  EXPECT_TRUE(
      gan::GeneratorForward(config.generator, g, n.motion.persons[0], lab, lengths, &y, &cache)
          .ok());
  Frames out = Denormalize(y, n.transforms);
  SbuRawToMetres(&out);
  return out;
}

using HealthStatus = grpc::health::v1::HealthCheckResponse;

// The health service's answer for `service` on `ch` (UNKNOWN when the call fails).
inline HealthStatus::ServingStatus Health(grpc::Channel* ch, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(
      std::shared_ptr<grpc::Channel>(std::shared_ptr<grpc::Channel>{}, ch));  // non-owning
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  HealthStatus resp;
  const grpc::Status s = stub->Check(&ctx, req, &resp);
  return s.ok() ? resp.status() : HealthStatus::UNKNOWN;
}

inline pb::Pose ToPose(const Frames& f, int t) {
  pb::Pose p;
  for (int i = 0; i < f.cols(); ++i) p.add_positions(f(t, i));
  return p;
}

inline std::vector<float> OneHot(int n, int k) {
  std::vector<float> v(n, 0.f);
  v[k] = 1.f;
  return v;
}

// An in-process server on a free loopback port with models under a fresh temp dir.
class ServerFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = TempDir(std::string("srv_") +
                    ::testing::UnitTest::GetInstance()->current_test_info()->name());
    options_.listen.host = "127.0.0.1";
    options_.listen.port = 0;
    options_.listen.metrics_port = -1;
    options_.models_dir = root_;
    options_.batching.max_batch_wait = absl::ZeroDuration();
  }
  void TearDown() override {
    if (server_ != nullptr) server_->Shutdown();
    server_.reset();
    std::filesystem::remove_all(root_);
  }
  void StartServer(bool wait = true) {
    auto s = server::ReactionServer::Start(options_);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                   grpc::InsecureChannelCredentials());
    stub_ = pb::Reaction::NewStub(channel_);
    admin_ = pb::Admin::NewStub(channel_);
    if (wait) {
      ASSERT_TRUE(server_->WaitUntilLoaded(absl::Seconds(10)));
    }
  }

  // Sessions are freed in OnDone, which may run just after the client saw the status.
  int ActiveSessionsSettled() {
    for (int i = 0; i < 400 && server_->active_sessions() > 0; ++i) {
      absl::SleepFor(absl::Milliseconds(5));
    }
    return server_->active_sessions();
  }

  std::string root_;
  server::ServerOptions options_;
  std::unique_ptr<server::ReactionServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Reaction::Stub> stub_;
  std::unique_ptr<pb::Admin::Stub> admin_;
};

// Streams `leader` frame by frame (fps = 15 unless given) and collects every answer.
struct StreamResult {
  grpc::Status status;
  pb::SessionStarted started;
  std::vector<pb::FollowerFrame> frames;
};

inline StreamResult StreamAll(pb::Reaction::Stub* stub, const pb::SessionConfig& config,
                              const Frames& leader,
                              const std::vector<std::pair<int, pb::Label>>& label_changes = {}) {
  StreamResult r;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto stream = stub->StreamReaction(&ctx);
  pb::StreamRequest req;
  *req.mutable_config() = config;
  stream->Write(req);
  const double fps = config.fps() > 0 ? config.fps() : 15.0;
  for (int t = 0; t < leader.rows(); ++t) {
    pb::StreamRequest f;
    f.mutable_frame()->set_seq(100 + t);
    f.mutable_frame()->set_timestamp(t / fps);
    *f.mutable_frame()->mutable_pose() = ToPose(leader, t);
    for (const auto& [at, label] : label_changes) {
      if (at == t) *f.mutable_frame()->mutable_label() = label;
    }
    if (!stream->Write(f)) break;
  }
  stream->WritesDone();
  pb::StreamResponse resp;
  while (stream->Read(&resp)) {
    if (resp.has_started()) r.started = resp.started();
    if (resp.has_frame()) r.frames.push_back(resp.frame());
  }
  r.status = stream->Finish();
  return r;
}

inline pb::SessionConfig Config(const std::string& model, std::vector<float> label,
                                double fps = 15) {
  pb::SessionConfig c;
  c.mutable_model()->set_name(model);
  for (float v : label) c.mutable_label()->add_values(v);
  c.set_fps(fps);
  return c;
}

}  // namespace mixmatch::testing

#endif  // MIXMATCH_TESTS_SERVER_SERVER_TEST_UTIL_H_
