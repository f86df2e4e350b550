// The load generator behind `mixmatch bench`: N concurrent StreamReaction sessions, each
// sending leader frames paced in real time at F frames per second, like a fleet of VR clients.
//
// Cost per stream is kept small so the generator can load a server on the same machine: the
// streams are split over a few worker threads (--threads, default 2), each with its own
// connections and either its own completion queue (BenchEngine::kGrpc, gRPC's async API) or
// its own epoll loop (kHttp2, bench_http2.cc); a worker starts its streams' writes at
// their due times (stream i's frame k is due at t0 + (k + i / N) / F) and handles their
// completions itself, so no lock is taken per frame and no frame is handed between threads.
// Each stream reuses one request and one response message (no per-frame allocation);
// latencies go to fixed log-linear histograms (1 us steps below 1 ms, then 64 steps per
// doubling: about 1.5% resolution) rather than growing vectors.
//
// End-to-end latency is measured from the moment a frame was DUE (not when it was written) to
// the moment its answer was read, so a client or server that falls behind shows it (no
// coordinated omission). kGrpc has at most one write in flight per stream; a frame that comes
// due while the previous write is still in flight is sent right after it. kHttp2 queues
// every due frame at once (HTTP/2 flow control paces them).
//
// Thread safety: RunBench blocks the calling thread until the run ends; it may run from any
// thread.
#ifndef MIXMATCH_CLIENT_BENCH_H_
#define MIXMATCH_CLIENT_BENCH_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "model/data/motion.h"
#include "model/util/json.h"

namespace mixmatch::client {

// A latency histogram (seconds in, log-linear buckets); exact max and mean.
class LatencyHistogram {
 public:
  LatencyHistogram();
  void Add(double seconds);
  void Merge(const LatencyHistogram& other);
  LatencySummary Summary() const;  // nearest-rank percentiles at bucket midpoints
  int64_t count() const { return count_; }

 private:
  std::vector<uint32_t> buckets_;
  int64_t count_ = 0;
  double sum_ = 0, max_ = 0;
};

// How the load generator speaks gRPC. kGrpc: gRPC's C++ async API, like any client built on
// the generated stubs. kHttp2: gRPC's wire protocol over a lean HTTP/2 client (nghttp2, one
// epoll loop per worker, messages framed and parsed in place), which costs a few times less
// CPU per frame, so a server sharing the machine with its load generator keeps more of it.
// The server sees the same protocol either way: one request message per frame, each written
// when it falls due (frames of several streams share a write only when they fall due at the
// same wake-up, as with kGrpc). kHttp2 speaks plaintext TCP to host:port targets only.
enum class BenchEngine { kGrpc, kHttp2 };

struct BenchOptions {
  std::string target;                           // host:port, required
  ConnectOptions connect;                       // token, TLS (timeout and retry: unused)
  std::string model;                            // required: an online model
  std::string version;                          // default "": the model's default version
  pb::Label label;                              // required
  int streams = 1;                              // concurrent sessions, >= 1
  double fps = 90;                              // frames per second per stream, > 0
  absl::Duration duration = absl::Seconds(10);  // the measured part of the run
  absl::Duration warmup = absl::Seconds(1);     // paced but not measured, before `duration`
  // The streams start over this span (default 1 s), as clients that connect at different
  // times do: stream i of N skips the first floor(i * stagger * fps / N) frames of its
  // schedule and sends from there, so a model stepping at a lower rate than fps steps the
  // streams at spread phases. 0: every stream starts at frame 0, and the model steps of all
  // streams fall due together (lockstep clients, the worst case for the server). Cut to the
  // warm-up, so that every stream runs through the measured window.
  absl::Duration stagger = absl::Seconds(1);
  // HTTP/2 connections the streams are spread over (round robin). 0 (default): one per 16
  // streams, at least 1.
  int connections = 0;
  // Default RESAMPLE_DEFAULT (forecast blending, the server's default): no wait for the next
  // model tick. RESAMPLE_INTERPOLATE holds each answer until the next model tick (up to
  // 1 / native_fps, 67 ms at 15 fps).
  pb::ResampleMode resample = pb::RESAMPLE_DEFAULT;
  Frames leader;  // (T, 3J) in metres, looped; required
  // The follower's root at the leader's first frame (models with needs_follower_start).
  std::optional<pb::Point> follower_start;
  absl::Duration setup_timeout = absl::Seconds(20);  // for every stream's SessionStarted
  // Each worker's timer wakes it at most once per pace_tick to write every frame due by then
  // (default 0: a wake-up per due frame). Latency is still measured from each frame's due time,
  // so a coarser tick is charged to the numbers (up to one tick of send delay).
  absl::Duration pace_tick = absl::ZeroDuration();
  // Default 2 worker threads (at most one per connection); connection c belongs to worker
  // c % threads.
  int threads = 2;
  BenchEngine engine = BenchEngine::kGrpc;
  // Default empty. A path: after the run, one tab-separated line per answer in the measured
  // window (stream, seq, send lag, end-to-end and in-server latency in microseconds), for
  // looking into a tail (e.g. scripts/lib/trace-by-phase.awk groups it by seq modulo a period).
  std::string trace_path;
  // Default 0: a stream that breaks fails. N > 0: streams ask for a resume point every N
  // frames and resume a broken stream (Client::Stream's rule, Resumable codes: from the last
  // point, the frames after it sent again, at most max_resumes times); latency still counts
  // from each frame's first due time, so an outage shows in the tail. kGrpc only.
  int resume_every = 0;
  int max_resumes = 10;
};

struct BenchResult {
  int streams = 0;          // requested
  int streams_started = 0;  // got SessionStarted
  int streams_failed = 0;   // ended with a non-OK status
  std::string first_error;  // the first failure, "CODE: message"
  int connections = 0;
  int64_t stagger_frames = 0;  // BenchOptions::stagger in frames, as used
  double fps = 0;
  double seconds = 0;         // the measured window
  int64_t sent = 0;           // leader frames written (whole run)
  int64_t received = 0;       // follower frames read (whole run)
  int64_t dropped = 0;        // answers the server dropped (sum of the last dropped_total)
  int64_t unanswered = 0;     // sent - received - dropped when the streams ended
  int64_t measured = 0;       // answers in the measured window
  double achieved_fps = 0;    // measured answers per second per stream
  int64_t late_sends = 0;     // frames written more than one period after they were due
  LatencySummary end_to_end;  // measured window: frame due -> answer read
  LatencySummary server;      // measured window: FollowerFrame.server_latency_seconds
  LatencySummary send_lag;    // measured window: frame due -> its write started (pacing)
  // Resuming (BenchOptions::resume_every): see StreamTally. `sent` and `received` count each
  // frame once.
  int64_t resumes = 0, resent = 0, duplicates = 0;
  int64_t token_bytes = 0;         // the largest resume token seen
  double longest_gap_seconds = 0;  // measured window, any stream
  double seam_jump_m = 0;          // the largest joint step into a resume's first answer
  double seam_excess_m = 0;        // how far a seam's step exceeds both neighbouring steps
  double step_max_m = 0;           // the largest between other consecutive answers
  double step_p99_m = 0;           // and their 99th percentile
};

// Runs the benchmark. InvalidArgument for bad options; the RPC status when no stream could be
// started at all. Streams that fail later are counted in the result.
absl::StatusOr<BenchResult> RunBench(const BenchOptions& options);

Json BenchResultToJson(const BenchResult& r);
// count, mean, p50, p95, p99, max; latencies in milliseconds.
Json LatencyJson(const LatencySummary& s);
std::string FormatBenchResult(const BenchResult& r);  // a few human-readable lines

}  // namespace mixmatch::client

#endif  // MIXMATCH_CLIENT_BENCH_H_
