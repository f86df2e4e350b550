// What the two engines of the load generator share (bench.cc: gRPC's async API;
// bench_http2.cc: a lean HTTP/2 client): the schedule of due frames, the per-stream tallies,
// the setup hand-shake with the thread running RunBench, and the summary. Internal to
// mixmatch_client.
#ifndef MIXMATCH_CLIENT_BENCH_INTERNAL_H_
#define MIXMATCH_CLIENT_BENCH_INTERNAL_H_

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "client/bench.h"

namespace mixmatch::client::internal {

inline int64_t NowNs() { return std::chrono::steady_clock::now().time_since_epoch().count(); }

// Shared by the workers and the thread running RunBench.
struct BenchShared {
  absl::Mutex mu;
  int started ABSL_GUARDED_BY(mu) = 0;  // streams that got SessionStarted
  int failed ABSL_GUARDED_BY(mu) = 0;   // streams that ended with an error
  // Set once by StartClockWhenSettled: the clock's start (steady_clock ns), or abort (no
  // stream started: the workers cancel what is still running).
  std::atomic<int64_t> t0_ns{0};
  std::atomic<bool> abort{false};
};

// The run's shape, from validated options.
struct BenchPlan {
  int streams = 0;       // N
  int connections = 0;   // C: stream i goes over connection i % C
  int workers = 0;       // W: connection c belongs to worker c % W
  int64_t warm = 0;      // frames per stream before the measured window
  int64_t measured = 0;  // frames per stream in it
  int64_t stagger = 0;   // S <= warm: stream i sends from frame FirstFrame(i) = i * S / N
  bool trace = false;    // keep per-frame rows (BenchOptions::trace_path)
  int64_t total() const { return warm + measured; }
  int64_t FirstFrame(int stream) const { return stagger * stream / streams; }
  int WorkerOf(int stream) const { return (stream % connections) % workers; }
};

// InvalidArgument for bad options; else the plan.
absl::StatusOr<BenchPlan> PlanBench(const BenchOptions& o);

// What one stream did; filled by the worker that owns it.
struct StreamTally {
  explicit StreamTally(int i) : index(i) {}
  const int index;
  int64_t sent = 0, late = 0, received = 0;
  int64_t dropped = 0;  // the last FollowerFrame.dropped_total
  LatencyHistogram e2e, server, send_lag;
  absl::Status status;  // how the stream ended
  // Resuming: calls opened again, frames sent again (not in `sent`), answers that came twice
  // (not in `received`); the last answer's seq, pose and arrival; the longest time between
  // two answers in the measured window; the largest joint step into the first answer after a
  // resume (seam_jump) and between any other two consecutive answers (step_max), metres.
  bool track_steps = false;  // the joint steps below (only when resuming: 45 floats a frame)
  int64_t resumes = 0, resent = 0, duplicates = 0;
  int64_t token_bytes = 0;  // the last resume point's token
  int64_t max_sent = -1;
  bool started_once = false;
  bool seam_pending = false;
  int64_t last_seq = -1;
  std::vector<float> last_pose;
  int64_t last_answer_ns = 0, longest_gap_ns = 0;
  double seam_jump = 0, step_max = 0;
  // A seam's step beyond the larger of the steps just before and after it (a jump stands out
  // from its neighbours; a seamless resume does not): the largest such excess, metres.
  double last_step = 0, seam_step = -1, seam_before = 0, seam_excess = 0;
  LatencyHistogram steps;  // the other steps, metres (the histogram is unit-free)
  // With BenchPlan::trace: the measured frames' send lags (ns, by seq - warm; -1 = not sent)
  // and one row per measured answer: seq, end-to-end ns, in-server ns.
  std::vector<int64_t> trace_lag_ns;
  struct TraceRow {
    int64_t seq, e2e_ns, server_ns;
  };
  std::vector<TraceRow> trace;
};

// The due times of every stream's frames (stream i's frame k is due at
// t0 + (k + i / N) / F), walked in order by one worker, which acts on its own streams only.
class Pacer {
 public:
  Pacer(const BenchOptions& o, const BenchPlan& plan, int worker);

  // When frame k of `stream` is due (once the clock has started).
  int64_t DueNs(int stream, int64_t k) const { return t0_ + stream * step_ns_ + k * period_ns_; }
  int64_t period_ns() const { return period_ns_; }
  // True once every frame of every stream is due.
  bool closed() const { return closed_; }

  // One turn of a worker's loop, at `now`. Once the clock has started, calls on_due(stream,
  // frames_due) for each of this worker's frames due by `now`, in due order (frames
  // [0, frames_due) of that stream are then due), and on_close() once when the last frame falls
  // due. Returns when to wake: this worker's next due frame (no earlier than now + pace_tick),
  // every millisecond before the clock starts, every drain_poll_ns once closed. Sets *cancel
  // when the run is aborted, or 30 s after closing (streams still running then are cancelled).
  template <typename OnDue, typename OnClose>
  int64_t Turn(const BenchShared& shared, int64_t now, int64_t drain_poll_ns, bool* cancel,
               OnDue&& on_due, OnClose&& on_close) {
    const int64_t t0 = shared.t0_ns.load(std::memory_order_acquire);
    *cancel = shared.abort.load(std::memory_order_acquire);
    int64_t wake = now + 1000000;
    if (t0 != 0) t0_ = t0;
    if (t0 != 0 && !closed_) {
      wake = Advance(t0, now, on_due);
      if (closed_) {
        on_close();
        cancel_after_ = now + 30000000000LL;
      }
    }
    if (closed_) {
      wake = now + drain_poll_ns;
      if (now > cancel_after_) *cancel = true;
    }
    return wake;
  }

 private:
  // The due part of Turn; returns the next wake-up, or now once closed.
  template <typename F>
  int64_t Advance(int64_t t0, int64_t now, F&& on_due) {
    const int64_t jmax = now < t0 ? 0 : std::min<int64_t>(events_, (now - t0) / step_ns_ + 1);
    for (; j_ < jmax; ++j_) {
      const int i = static_cast<int>(j_ % streams_);
      if (mine_[i]) on_due(i, j_ / streams_ + 1);
    }
    // Sleep until this worker's next event, not the next event of any worker (the other
    // workers' frames would wake every worker once each).
    while (j_ < events_ && !mine_[j_ % streams_]) ++j_;
    if (j_ >= events_) {
      closed_ = true;
      return now;
    }
    return std::max(t0 + j_ * step_ns_, now + tick_ns_);
  }

  const int streams_;
  const int64_t events_;
  int64_t period_ns_, step_ns_, tick_ns_;
  std::vector<char> mine_;  // by stream index
  int64_t j_ = 0;           // the next event: frame j / N of stream j % N, due at t0 + j * step
  int64_t t0_ = 0;
  bool closed_ = false;
  int64_t cancel_after_ = 0;
};

// Blocks until every stream started or failed (or the setup timeout passed), then starts the
// clock 20 ms later, or sets abort when no stream started.
void StartClockWhenSettled(const BenchOptions& o, const BenchPlan& plan, BenchShared* shared);

// The session configuration of stream `stream` (its first message).
void FillConfig(const BenchOptions& o, int stream, pb::StreamRequest* config);
// Leader frame k (the leader motion looped); `frame`'s positions must already hold
// o.leader.cols() values.
void FillFrame(const BenchOptions& o, int64_t k, pb::StreamRequest* frame);

// Counts frame k of the tally's stream as written at now_ns: late when more than a period after
// its due time; its send lag when in the measured window.
void TallySend(int64_t now_ns, int64_t k, const Pacer& pacer, const BenchPlan& plan,
               StreamTally* t);

// Adds one answer to the tally: SessionStarted counts the stream as started; a FollowerFrame
// in the measured window adds its latencies (end-to-end from the frame's due time).
void TallyResponse(const pb::StreamResponse& resp, int64_t now_ns, const Pacer& pacer,
                   const BenchPlan& plan, BenchShared* shared, StreamTally* t);

// The result over every stream's tally (indexed by stream); an error when none started.
absl::StatusOr<BenchResult> Summarize(const BenchOptions& o, const BenchPlan& plan,
                                      BenchShared* shared,
                                      const std::vector<const StreamTally*>& tallies);

// The HTTP/2 engine (bench_http2.cc).
absl::StatusOr<BenchResult> RunBenchHttp2(const BenchOptions& o, const BenchPlan& plan);

}  // namespace mixmatch::client::internal

#endif  // MIXMATCH_CLIENT_BENCH_INTERNAL_H_
