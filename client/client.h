// mixmatch_client: a library over the generated stubs, used by the `mixmatch` CLI and by tests.
//
//   Client::Connect("host:port", options) -> Health / ListModels / Describe / Generate / Stream
//                                            and the Augmentation job calls
//   ResolveLabel("kick" | "shake=1,hug=1,push=-1", class_names), LabelFromVector("0,0,1,1,0,0", N)
//   Summarize: latency percentiles
//
// Unary calls run with a per-attempt deadline (ConnectOptions::timeout) and are retried with
// exponential backoff while the server answers UNAVAILABLE (it is loading models, draining or
// not reachable yet); streams resume where they stopped (Stream with resume_every,
// ReadResults, WatchJob).
//
// Thread safety: a Client may be used from several threads (gRPC stubs are thread-safe; the
// Client holds no mutable state).
#ifndef MIXMATCH_CLIENT_CLIENT_H_
#define MIXMATCH_CLIENT_CLIENT_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "mixmatch/v1/reaction.grpc.pb.h"

namespace mixmatch::client {

namespace pb = ::mixmatch::v1;
using HealthStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;

// Pose frames as plain floats, row-major: frames() frames of `width` values each (x, y, z per
// joint in the model's joint order, so width = 3J), as the wire carries them. The library's
// own type, so that a client needs no linear-algebra library.
struct PoseFrames {
  int width = 0;
  std::vector<float> values;  // frames() * width

  PoseFrames() = default;
  PoseFrames(int frames, int width) : width(width), values(static_cast<size_t>(frames) * width) {}
  int frames() const { return width > 0 ? static_cast<int>(values.size() / width) : 0; }
  const float* frame(int t) const { return values.data() + static_cast<size_t>(t) * width; }
  float* frame(int t) { return values.data() + static_cast<size_t>(t) * width; }
};

// gRPC and absl share status codes.
absl::Status FromGrpc(const grpc::Status& s);

struct LatencySummary {
  int64_t count = 0;
  double mean = 0, p50 = 0, p95 = 0, p99 = 0, max = 0;  // seconds
};
// Nearest-rank percentiles of `seconds` (all zero when empty).
LatencySummary Summarize(std::vector<double> seconds);
std::string FormatLatency(const LatencySummary& s);  // "p50 1.23 ms  p95 ...  max ..."

// A label from class names: comma-separated entries "name" (weight 1) or "name=w". A name
// matches a class of `class_names` case-insensitively: exactly, or as the unique class it is a
// prefix of ("kick" -> kicking), also after dropping a final 'e' ("shake" -> shaking_hands).
// InvalidArgument listing the valid names for an unknown or ambiguous name, a repeated class,
// a bad weight or an empty text. Returns N values in class_names order.
absl::StatusOr<pb::Label> ResolveLabel(const std::string& text,
                                       const std::vector<std::string>& class_names);
// N comma-separated numbers ("0,0,1,1,0,0"). InvalidArgument unless exactly n finite numbers.
absl::StatusOr<pb::Label> LabelFromVector(const std::string& text, int n);

struct RetryPolicy {
  int max_attempts = 5;  // 1 = no retries
  absl::Duration initial_backoff = absl::Milliseconds(100);
  double multiplier = 2;  // backoff growth per attempt
  absl::Duration max_backoff = absl::Seconds(2);
};

struct ConnectOptions {
  std::string token;        // default empty: no "authorization: Bearer" metadata
  std::string tls_ca_file;  // default empty: plaintext; else TLS trusting this CA (PEM)
  // gRPC load-balancing policy. Default empty: gRPC's pick_first (one connection to the first
  // address that answers); "round_robin": a connection to every address the target resolves
  // to (e.g. dns:///a headless Service, or ipv4:10.0.0.1:50051,10.0.0.2:50051), the calls
  // (each stream) taking them in turn.
  std::string lb_policy;
  absl::Duration timeout = absl::Seconds(10);  // deadline of each unary attempt
  RetryPolicy retry;                           // unary calls on UNAVAILABLE
};

// A channel to `target` with the options' credentials and load-balancing policy, plus `args`
// (NotFound / Internal for an unreadable CA file).
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(
    const std::string& target, const ConnectOptions& options,
    grpc::ChannelArguments args = grpc::ChannelArguments());

// Channel credentials for `options` (NotFound / Internal for an unreadable CA file).
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> MakeCredentials(
    const ConnectOptions& options);

// The codes a broken stream ends with when resuming it may help: UNAVAILABLE (a drain, a server
// that is gone or unreachable), and what a proxy or transport reports for a backend that went
// away mid-stream (UNKNOWN "No status received", INTERNAL "RST_STREAM", CANCELLED, ABORTED).
// Client errors (INVALID_ARGUMENT, FAILED_PRECONDITION, ...) would fail again: never.
bool Resumable(absl::StatusCode code);
// The wait before a resume attempt after `failures` attempts in a row that got no
// SessionStarted: none after the first (round robin or a proxy offers another server), then
// 5 ms doubling to 1 s. A stream that had started resumes at once.
absl::Duration ResumeBackoff(int failures);

struct StreamOptions {
  std::string model;      // required
  std::string version;    // default "" = the model's default version
  pb::Label label;        // required
  double fps = 15;        // the rate frames are labelled with (and paced at when realtime)
  bool realtime = false;  // default false: send as fast as the server accepts
  pb::ResampleMode resample = pb::RESAMPLE_DEFAULT;  // forecast; when fps != the model's
  absl::Duration deadline = absl::Seconds(120);      // for the whole stream
  std::string client_id;                             // echoed in the server's logs
  pb::Rig rig;                                       // default empty: the model's bones
  // The follower's root at the first frame, in the leader's coordinates: sent when set
  // (required by models with needs_follower_start; FollowerStartFor picks one).
  std::optional<pb::Point> follower_start;
  // Resuming (reaction.proto ResumePoint). Default 0: a broken stream fails with its status.
  // N > 0: the server sends a resume point every N leader frames, and a stream that ends with
  // a Resumable code (its server drained, died or was unreachable) is opened again, continuing from
  // the last point and sending the frames after it again (from the first frame when no point
  // had come), at most max_resumes times within the deadline, waiting ResumeBackoff between
  // attempts that do not get as far as SessionStarted. An answer that comes twice is kept once.
  int resume_every = 0;
  int max_resumes = 10;
};

struct StreamResult {
  pb::SessionStarted started;
  std::vector<pb::FollowerFrame> frames;   // in order
  std::vector<double> end_to_end_seconds;  // per answer: its leader frame sent -> answer read
  std::vector<double> server_seconds;      // per answer: FollowerFrame.server_latency_seconds
  uint64_t dropped = 0;                    // the last dropped_total seen
  int sent = 0;                            // distinct leader frames sent
  // Resuming: streams opened again, frames sent again, the seq of the first new answer after
  // each resume (where a jump would show), and the longest time between two new answers.
  int resumes = 0;
  int resent = 0;
  std::vector<uint64_t> seams;
  double longest_gap_seconds = 0;
  size_t token_bytes = 0;  // the last resume point's token
};

struct GenerateResult {
  std::string model_version;
  PoseFrames follower;  // as many frames as the leader, of its width
  double server_seconds = 0;
};

class Client {
 public:
  // A channel to target ("host:port"). NotFound / Internal for an unreadable CA file.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const std::string& target,
                                                         const ConnectOptions& options = {});
  Client(std::shared_ptr<grpc::Channel> channel, ConnectOptions options);

  absl::StatusOr<HealthStatus> Health(const std::string& service);
  absl::StatusOr<pb::ListModelsResponse> ListModels();
  absl::StatusOr<pb::ModelDescription> Describe(const std::string& name,
                                                const std::string& version);
  // Unary Generate of the whole leader, at the model's native rate.
  // `rig`: the follower's bone lengths (empty: the model's); `follower_start`: sent when set.
  absl::StatusOr<GenerateResult> Generate(
      const pb::ModelRef& model, const pb::Label& label, const PoseFrames& leader,
      const pb::Rig& rig = pb::Rig(),
      const std::optional<pb::Point>& follower_start = std::nullopt);
  // Streams every frame of `leader` (seq = frame index, timestamp = index / fps) through
  // StreamReaction, reading answers concurrently. The stream's final status on failure.
  absl::StatusOr<StreamResult> Stream(const StreamOptions& options, const PoseFrames& leader);

  // Augmentation jobs (augment.proto).
  absl::StatusOr<pb::GenerateAugmentedSetResponse> Submit(
      const pb::GenerateAugmentedSetRequest& request);
  absl::StatusOr<pb::Job> GetJob(const std::string& id);
  absl::StatusOr<pb::ListJobsResponse> ListJobs(const pb::ListJobsRequest& request);
  absl::StatusOr<pb::Job> CancelJob(const std::string& id);
  // WatchJob until the job finishes; on_update sees every Job message. A stream broken with
  // UNAVAILABLE is reopened (with the retry policy's backoff). Returns the last Job.
  absl::StatusOr<pb::Job> WatchJob(const std::string& id,
                                   const std::function<void(const pb::Job&)>& on_update,
                                   absl::Duration deadline);
  // The samples of a succeeded job from `offset`, each passed to on_sample (which may fail the
  // read by returning an error). A stream broken with UNAVAILABLE resumes at the next index.
  absl::Status ReadResults(const std::string& id, int64_t offset,
                           const std::function<absl::Status(const pb::AugmentedSample&)>& on_sample,
                           absl::Duration deadline);

  // Unary attempts made by the last call from this thread (tests of the retry policy).
  static int last_attempts();

 private:
  void Prepare(grpc::ClientContext* ctx, absl::Duration timeout) const;
  // Runs call(ctx) with the retry policy; each attempt gets a fresh context.
  absl::Status Unary(const std::function<grpc::Status(grpc::ClientContext*)>& call) const;
  void Backoff(int attempt) const;

  std::shared_ptr<grpc::Channel> channel_;
  ConnectOptions options_;
  std::unique_ptr<pb::Reaction::Stub> reaction_;
  std::unique_ptr<pb::Augmentation::Stub> augment_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

}  // namespace mixmatch::client

#endif  // MIXMATCH_CLIENT_CLIENT_H_
