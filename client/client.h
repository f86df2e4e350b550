// mixmatch_client: a small library over the generated stubs, used by the `mixmatch` CLI (and
// by tests). It grows with the full client (issue 8); keep each piece independent.
//
//   Client::Connect("host:port") -> Health / ListModels / Describe / Stream
//   ParseLabel("kicking" | "shaking_hands=1,hugging=1" | "0,0,1,0,0,0")
//   ReadLeaderJson / WriteReactionJson: the motion JSON of `mixmatch-train data export`
//   Summarize: latency percentiles
//
// Thread safety: a Client may be used from several threads (gRPC stubs are thread-safe).
#ifndef MIXMATCH_CLIENT_CLIENT_H_
#define MIXMATCH_CLIENT_CLIENT_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "model/data/motion.h"

namespace mixmatch::client {

namespace pb = ::mixmatch::v1;
using HealthStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;

// gRPC and absl share status codes.
absl::Status FromGrpc(const grpc::Status& s);

struct LatencySummary {
  int count = 0;
  double mean = 0, p50 = 0, p95 = 0, p99 = 0, max = 0;  // seconds
};
// Nearest-rank percentiles of `seconds` (all zero when empty).
LatencySummary Summarize(std::vector<double> seconds);
std::string FormatLatency(const LatencySummary& s);  // "p50 1.23 ms  p95 ...  max ..."

// "name" or "name=w" entries (class names) or all-numeric values; InvalidArgument when empty.
absl::StatusOr<pb::Label> ParseLabel(const std::string& text);

struct LeaderMotion {
  Frames leader;    // (T, 3J)
  double fps = 15;  // the file's "fps" (default 15)
  std::string units = "metres";
};
// A JSON object with "leader": [[3J numbers] per frame] and optional "fps", "units" (as written
// by `mixmatch-train data export --format json --units metres`). Errors name the file.
absl::StatusOr<LeaderMotion> ReadLeaderJson(const std::string& path);

struct StreamOptions {
  std::string model;      // required
  std::string version;    // default "" = the model's default version
  pb::Label label;        // required
  double fps = 15;        // the rate frames are labelled with (and paced at when realtime)
  bool realtime = false;  // default false: send as fast as the server accepts
  absl::Duration deadline = absl::Seconds(120);  // for the whole stream
  std::string client_id;                         // echoed in the server's logs
};

struct StreamResult {
  pb::SessionStarted started;
  std::vector<pb::FollowerFrame> frames;   // in order
  std::vector<double> end_to_end_seconds;  // per answer: its leader frame sent -> answer read
  std::vector<double> server_seconds;      // per answer: FollowerFrame.server_latency_seconds
  uint64_t dropped = 0;                    // the last dropped_total seen
  int sent = 0;
};

struct ConnectOptions {
  std::string token;        // default empty: no "authorization: Bearer" metadata
  std::string tls_ca_file;  // default empty: plaintext; else TLS trusting this CA (PEM)
};

class Client {
 public:
  // A channel to target ("host:port"). InvalidArgument / NotFound for an unreadable CA file.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const std::string& target,
                                                         const ConnectOptions& options = {});
  explicit Client(std::shared_ptr<grpc::Channel> channel, std::string token = "");

  absl::StatusOr<HealthStatus> Health(const std::string& service, absl::Duration timeout);
  absl::StatusOr<pb::ListModelsResponse> ListModels(absl::Duration timeout);
  absl::StatusOr<pb::ModelDescription> Describe(const std::string& name, const std::string& version,
                                                absl::Duration timeout);
  // Streams every frame of `leader` (seq = frame index, timestamp = index / fps) through
  // StreamReaction, reading answers concurrently. The stream's final status on failure.
  absl::StatusOr<StreamResult> Stream(const StreamOptions& options, const Frames& leader);

 private:
  void Prepare(grpc::ClientContext* ctx, absl::Duration timeout) const;
  std::shared_ptr<grpc::Channel> channel_;
  std::string token_;
  std::unique_ptr<pb::Reaction::Stub> reaction_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

// Writes {"model", "version", "fps", "units", "joints", "parents", "seq", "leader",
// "follower"}: motion JSON (model/data/motion_io.h) plus the answered seqs.
absl::Status WriteReactionJson(const std::string& path, const pb::ModelDescription& model,
                               const LeaderMotion& leader, const StreamResult& result);

}  // namespace mixmatch::client

#endif  // MIXMATCH_CLIENT_CLIENT_H_
