// The batch worker pool of augmentation jobs: its own threads (never the streaming step
// threads or gRPC's), each at a lower CPU priority (nice) so a running job cannot starve
// streams, taking jobs from the JobStore, generating their samples in index-aligned batches of
// kJobBatch with one batched GeneratorForward each, and storing every batch with its progress.
//
// Per job: resolve the stored spec again (pinned to the model version chosen at submission),
// continue at the stored progress, check for cancellation after each batch, Complete at the
// end. A housekeeping thread renews the leases of running jobs (every lease / 3), purges
// expired jobs (every purge_every) and refreshes the job gauges.
//
// Stop(): workers finish the batch they are generating, store it and release their job back
// to QUEUED (JobStore::Release: the start is not counted), so a restarted server resumes it at
// once. Only a crash leaves a job RUNNING until its lease expires.
//
// Thread safety: Wake() and Stop() are thread-safe; Start() once.
#ifndef MIXMATCH_SERVER_JOBS_JOB_RUNNER_H_
#define MIXMATCH_SERVER_JOBS_JOB_RUNNER_H_

#include <functional>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"
#include "server/jobs/job_spec.h"
#include "server/jobs/job_store.h"
#include "server/model_registry.h"

namespace mixmatch::server::jobs {

// Job metrics, registered in the server's Prometheus registry:
//   mixmatch_job_queue_depth                 jobs QUEUED
//   mixmatch_jobs{state}                     jobs stored, by state
//   mixmatch_job_duration_seconds            first start to finish of succeeded jobs
//   mixmatch_job_sequences_generated_total   samples generated (resumed work counts again)
//   mixmatch_jobs_finished_total{state}      jobs finished by this process, by final state
// Thread safety: thread-safe (prometheus-cpp metrics are atomic).
class JobMetrics {
 public:
  explicit JobMetrics(prometheus::Registry* registry);
  void SetCounts(const std::map<pb::JobState, int64_t>& counts);
  void Finished(pb::JobState state, double seconds);
  prometheus::Counter& sequences() { return *sequences_; }

 private:
  prometheus::Gauge* queue_depth_;
  prometheus::Family<prometheus::Gauge>* by_state_;
  prometheus::Histogram* duration_;
  prometheus::Counter* sequences_;
  prometheus::Family<prometheus::Counter>* finished_;
};

struct RunnerOptions {
  int workers = 1;                                // default 1 worker thread (0: none, jobs queue)
  absl::Duration lease = absl::Seconds(15);       // default 15 s, renewed every lease / 3
  int nice = 10;                                  // default +10 niceness of the worker threads
  absl::Duration poll = absl::Milliseconds(500);  // default: look for jobs every 0.5 s anyway
  absl::Duration purge_every = absl::Minutes(1);  // default: retention sweep each minute
  absl::Duration batch_delay = absl::ZeroDuration();  // default no pause after a batch
  // The lease owner id; default empty = "<hostname>:<pid>:<random>".
  std::string owner;
  // Test seam: runs on the worker after each stored batch (first index, count).
  std::function<void(int64_t, int64_t)> after_batch;
};

class JobRunner {
 public:
  // on_change(job id) is called after every state or progress change this runner makes.
  JobRunner(const RunnerOptions& options, JobStore* store, const ModelRegistry* registry,
            const JobLimits& limits, SbuCache* sbu, JobMetrics* metrics,
            std::function<void(const std::string&)> on_change);
  ~JobRunner();  // Stop()
  JobRunner(const JobRunner&) = delete;
  JobRunner& operator=(const JobRunner&) = delete;

  void Start();
  // A job was queued: a free worker looks now rather than at its next poll.
  void Wake() ABSL_LOCKS_EXCLUDED(mu_);
  void Stop() ABSL_LOCKS_EXCLUDED(mu_);
  const std::string& owner() const { return owner_; }
  // True once Stop() was called.
  bool stopping() ABSL_LOCKS_EXCLUDED(mu_);

 private:
  void Work();
  void Housekeep();
  // Runs one claimed job to an end (or until Stop / a lost lease).
  void Run(const ClaimedJob& claimed);

  const RunnerOptions options_;
  std::string owner_;
  JobStore* const store_;
  const ModelRegistry* const registry_;
  const JobLimits limits_;
  SbuCache* const sbu_;
  JobMetrics* const metrics_;
  const std::function<void(const std::string&)> on_change_;

  absl::Mutex mu_;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  int wakeups_ ABSL_GUARDED_BY(mu_) = 0;
  std::set<std::string> active_ ABSL_GUARDED_BY(mu_);  // jobs whose leases we renew
  std::vector<std::thread> threads_;
};

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_JOB_RUNNER_H_
