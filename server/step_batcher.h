// Cross-stream micro-batching of model steps (like Triton's sequence batcher): sessions whose
// next tick is due are queued; a worker takes up to max_batch of them, waiting at most
// max_wait after the first for more to arrive, and runs one GeneratorStepper::PushBatch per
// model over all of them (one GEMM per layer). Flush work (end of a stream) runs per session.
//
// The wait is skipped when nobody else can arrive: clients announce themselves with Attach()
// (and Detach() at their end), and a worker stops waiting as soon as every attached client is
// queued or being stepped. A lone stream is stepped at once; clients that never Attach() are
// stepped without waiting.
//
// Each client is in the queue at most once (the client keeps that invariant: Submit again only
// after StepDone returned false and new work arrived), so a session's ticks run in order.
//
// Thread safety: Submit is thread-safe and never blocks on model work. StepClient methods are
// called from worker threads, one at a time per client.
#ifndef MIXMATCH_SERVER_STEP_BATCHER_H_
#define MIXMATCH_SERVER_STEP_BATCHER_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "model/gan/generator_stepper.h"
#include "server/metrics.h"

namespace mixmatch::server {

// One work item of a client (StepClient::TakeStep).
struct StepWork {
  enum class Kind {
    kNone,   // nothing to do (the client finished or was cancelled)
    kTick,   // one model step of `frame`
    kFlush,  // the end of the stream: the lookahead's last followers
  };
  Kind kind = Kind::kNone;
  // kTick and kFlush: the client's model state, its label already set. The client keeps it
  // alive and untouched until its StepDone for this item returns.
  gan::GeneratorState* state = nullptr;
  std::vector<float> frame;  // kTick: the normalised leader frame, 3J values
};

class StepClient {
 public:
  virtual ~StepClient() = default;
  // The model stepper (fixed for the client's life).
  virtual const gan::GeneratorStepper& stepper() const = 0;
  // The next work item; kNone when there is nothing to do.
  virtual StepWork TakeStep() = 0;
  // The result of the item TakeStep gave: its followers (3J values each, normalised; 0 or 1
  // for a tick, the lookahead's for a flush) or an error. The pointers are the batcher's and
  // valid only during the call. Returns true when more work is queued (the batcher queues the
  // client again).
  virtual bool StepDone(const absl::Status& status, const std::vector<const float*>& followers,
                        StepWork::Kind kind) = 0;
};

struct BatcherOptions {
  int threads = 1;                                  // default 1 worker
  int max_batch = 64;                               // default 64 sessions per step
  absl::Duration max_wait = absl::Milliseconds(1);  // default 1 ms after the first
  // Default false. True: the workers run under SCHED_FIFO (priority 1), so a due step preempts
  // gRPC and other normal threads at once and is not preempted by them; needs CAP_SYS_NICE or
  // an RLIMIT_RTPRIO of at least 1 (else the workers stay normal: see priority_status()). The
  // kernel's real-time throttling (95% by default) still leaves the other threads CPU time.
  bool realtime = false;
};

class StepBatcher {
 public:
  StepBatcher(const BatcherOptions& options, Metrics* metrics);  // metrics may be null
  ~StepBatcher();  // stops the workers; queued clients are released without a step
  StepBatcher(const StepBatcher&) = delete;
  StepBatcher& operator=(const StepBatcher&) = delete;

  void Submit(std::shared_ptr<StepClient> client) ABSL_LOCKS_EXCLUDED(mu_);
  // A client that will Submit from now on (counts towards the wait), and its end.
  void Attach() ABSL_LOCKS_EXCLUDED(mu_);
  void Detach() ABSL_LOCKS_EXCLUDED(mu_);
  // Steps run so far and sessions stepped (for tests and the benchmark).
  // OK, or why the workers could not get the real-time priority asked for (they then run at
  // normal priority).
  const absl::Status& priority_status() const { return priority_status_; }
  int64_t steps() const ABSL_LOCKS_EXCLUDED(mu_);
  int64_t max_batch_seen() const ABSL_LOCKS_EXCLUDED(mu_);

 private:
  void Work();
  void Run(std::vector<std::shared_ptr<StepClient>>* batch, gan::GeneratorScratch* scratch);

  const BatcherOptions options_;
  Metrics* const metrics_;
  mutable absl::Mutex mu_;
  std::deque<std::shared_ptr<StepClient>> ready_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  int64_t attached_ ABSL_GUARDED_BY(mu_) = 0;  // clients that may Submit
  int64_t stepping_ ABSL_GUARDED_BY(mu_) = 0;  // clients in batches being run
  int64_t steps_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t max_batch_seen_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<std::thread> workers_;
  absl::Status priority_status_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_STEP_BATCHER_H_
