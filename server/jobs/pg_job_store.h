// The job store on PostgreSQL (JobStore's contract: job_store.h), for any number of servers
// sharing one queue (--jobs-db postgresql://...).
//
// Tables mixmatch_meta, mixmatch_jobs and mixmatch_samples, created at open, or migrated (the
// schema version is in mixmatch_meta; servers opening at once take an advisory lock, so one
// creates and the others find it). Claim takes the oldest QUEUED job with SELECT ... FOR
// UPDATE SKIP LOCKED, and every call that checks a lease locks the job's row first, so of two
// servers one holds a job and the other learns at once that it does not.
//
// Connection loss (the database restarts or fails over): a call reconnects and reruns its
// transaction with backoff from 50 ms to 1 s for up to options.unavailable_retry, then answers
// Unavailable. A transaction whose COMMIT was in flight when the connection broke may or may
// not have committed; every call is safe to rerun (Create reuses the job id it chose, samples
// are written by index, finishing checks the lease), so a rerun after a commit that happened
// answers as if the first had: Create returns the same job, the others find the lease gone
// (Aborted) and the job already in its new state. Deadlocks and serialisation failures rerun
// the same way.
//
// Thread safety: thread-safe (one connection, serialised by a mutex).
#ifndef MIXMATCH_SERVER_JOBS_PG_JOB_STORE_H_
#define MIXMATCH_SERVER_JOBS_PG_JOB_STORE_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/jobs/job_store.h"

namespace mixmatch::server::jobs {

class PgConnection;  // pg_job_store.cc: one libpq connection and its statements

class PgJobStore final : public JobStore {
 public:
  // Connects to options.path (a postgresql:// URL) and creates or migrates the schema.
  // Unavailable naming the database (JobStore::Redacted) when it cannot be reached within
  // options.unavailable_retry.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const JobStoreOptions& options);
  ~PgJobStore() override;

  absl::StatusOr<std::pair<pb::Job, bool>> Create(const std::string& submitter,
                                                  const std::string& request_id,
                                                  const pb::AugmentationSpec& spec, int64_t total,
                                                  const std::string& model_version) override;
  absl::StatusOr<pb::Job> Get(const std::string& id, bool with_spec,
                              const Visibility& visible) override;
  absl::StatusOr<std::vector<pb::Job>> List(pb::JobState state, int limit,
                                            const std::string& before_id,
                                            const Visibility& visible) override;
  absl::StatusOr<pb::Job> RequestCancel(const std::string& id, const Visibility& visible) override;
  absl::StatusOr<std::optional<ClaimedJob>> Claim(const std::string& owner,
                                                  absl::Duration lease) override;
  absl::StatusOr<bool> AppendSamples(const std::string& id, const std::string& owner,
                                     absl::Duration lease, int64_t first_index,
                                     const std::vector<std::string>& samples) override;
  absl::Status Complete(const std::string& id, const std::string& owner) override;
  absl::Status Fail(const std::string& id, const std::string& owner,
                    const std::string& error) override;
  absl::Status FinishCancelled(const std::string& id, const std::string& owner) override;
  absl::Status Release(const std::string& id, const std::string& owner) override;
  absl::StatusOr<std::vector<pb::AugmentedSample>> ReadSamples(const std::string& id,
                                                               int64_t offset,
                                                               int64_t limit) override;
  absl::StatusOr<int> Purge() override;
  absl::StatusOr<std::map<pb::JobState, int64_t>> CountByState() override;

 private:
  explicit PgJobStore(JobStoreOptions options);
  // Runs `body` inside BEGIN ... COMMIT on the connection, reconnecting and rerunning it on a
  // lost connection, a deadlock or a serialisation failure (see the file comment). `body` must
  // set its results afresh on every run.
  absl::Status Transact(const std::function<absl::Status(PgConnection&)>& body)
      ABSL_LOCKS_EXCLUDED(mu_);
  absl::Status FinishJob(const std::string& id, const std::string& owner, pb::JobState state,
                         const std::string& error);

  absl::Mutex mu_;
  std::unique_ptr<PgConnection> conn_ ABSL_GUARDED_BY(mu_);
};

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_PG_JOB_STORE_H_
