// The durable queue of augmentation jobs: one SQLite database in WAL mode (--jobs-db).
//
// Tables: jobs (one row per job: spec, state, progress, attempts, lease, timestamps) and
// samples (job_id, idx, AugmentedSample bytes). Every change is one transaction, so a process
// killed at any point (kill -9) leaves either the old or the new state.
//
// States: QUEUED -> RUNNING (Claim: a lease of `lease` held by an owner id, renewed by
// Heartbeat and AppendSamples) -> SUCCEEDED (Complete) | FAILED (Fail) | CANCELLED (Cancel).
// A RUNNING job whose lease expired (its server died or hung) returns to QUEUED at the next
// Claim and is claimed again with attempts + 1; after `max_attempts` starts it is FAILED.
//
// Exactly once: samples of a running job are stored as they are generated (each batch with the
// job's progress, in one transaction, only while the caller still holds the lease), and a
// resumed attempt continues at `done_sequences`; the generator is deterministic per sample
// index, so the rows of an earlier attempt equal what the new one would write. The result is
// visible only through ReadSamples, which answers FAILED_PRECONDITION unless the job is
// SUCCEEDED: the switch to SUCCEEDED is the commit that publishes the whole result at once, and
// it happens once (Complete checks the state and the lease in the same transaction). Failed
// and cancelled jobs lose their samples.
//
// Ownership: each job records the identity that submitted it (`submitter`; '' without
// authentication). Get, List and RequestCancel take a Visibility: a caller sees its own jobs
// only (another identity's job is NOT_FOUND, as an unknown one), an admin every job. Request
// ids are unique per submitter.
//
// Retention: Purge removes finished jobs (and their samples) whose finished time is older
// than `retention`.
//
// One server process per database is the intended deployment; several would still not run a
// job twice at once (a claim takes the lease in a transaction), but an owner whose lease was
// taken over learns it only at its next heartbeat.
//
// Thread safety: all methods are thread-safe (one connection, serialised by a mutex).
#ifndef MIXMATCH_SERVER_JOBS_JOB_STORE_H_
#define MIXMATCH_SERVER_JOBS_JOB_STORE_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "mixmatch/v1/augment.pb.h"

struct sqlite3;

namespace mixmatch::server::jobs {

namespace pb = ::mixmatch::v1;

struct JobStoreOptions {
  std::string path;                                // the database file; required
  absl::Duration retention = absl::Hours(24 * 7);  // default 7 days after finishing
  int max_attempts = 3;                            // default 3 starts, then FAILED
  // Test seam: the wall clock in Unix milliseconds (default: absl::Now()).
  std::function<int64_t()> now_ms;
};

// Which jobs a caller sees: those of one submitter, or (admins) all.
struct Visibility {
  std::string submitter;
  bool all = true;
  static Visibility All() { return {}; }
  static Visibility Of(std::string submitter) { return {std::move(submitter), false}; }
};

// What a worker gets from Claim.
struct ClaimedJob {
  pb::Job job;       // state RUNNING, attempts already incremented
  int64_t done = 0;  // samples already stored (a resumed attempt continues here)
};

class JobStore {
 public:
  // Opens (creating when absent) the database, sets WAL mode and creates the schema.
  // Unavailable naming the path when it cannot be opened.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const JobStoreOptions& options);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Queues a new job of `submitter`, or returns the existing one when `request_id` is
  // non-empty and already used by the same submitter with the same spec (second = false).
  // AlreadyExists when that submitter used it with another spec.
  absl::StatusOr<std::pair<pb::Job, bool>> Create(const std::string& submitter,
                                                  const std::string& request_id,
                                                  const pb::AugmentationSpec& spec, int64_t total,
                                                  const std::string& model_version);
  // NotFound when unknown or not visible. with_spec = false leaves Job.spec empty (cheap
  // polling).
  absl::StatusOr<pb::Job> Get(const std::string& id, bool with_spec = true,
                              const Visibility& visible = Visibility::All());
  // Newest first; state UNSPECIFIED = all; before_id: only jobs created before that one (which
  // must be visible). Uploaded leader frames are stripped from the returned specs.
  absl::StatusOr<std::vector<pb::Job>> List(pb::JobState state, int limit,
                                            const std::string& before_id,
                                            const Visibility& visible = Visibility::All());
  // QUEUED -> CANCELLED; RUNNING -> cancel_requested; finished: unchanged. The job after it.
  // NotFound when unknown or not visible.
  absl::StatusOr<pb::Job> RequestCancel(const std::string& id,
                                        const Visibility& visible = Visibility::All());

  // Returns expired RUNNING jobs to QUEUED, then leases the oldest QUEUED job to `owner`
  // (nullopt when none). A job whose attempts reached max_attempts becomes FAILED instead.
  absl::StatusOr<std::optional<ClaimedJob>> Claim(const std::string& owner, absl::Duration lease);
  // Renews the lease. Returns whether cancellation was requested; Aborted ("lease lost") when
  // the job is no longer RUNNING under `owner`.
  absl::StatusOr<bool> Heartbeat(const std::string& id, const std::string& owner,
                                 absl::Duration lease);
  // Stores samples first_index.. (serialised AugmentedSample) and sets done_sequences to
  // first_index + samples.size(), renewing the lease, in one transaction. Returns whether
  // cancellation was requested; Aborted when the lease is lost.
  absl::StatusOr<bool> AppendSamples(const std::string& id, const std::string& owner,
                                     absl::Duration lease, int64_t first_index,
                                     const std::vector<std::string>& samples);
  // RUNNING under owner -> SUCCEEDED (REQUIRES: every sample stored; FailedPrecondition if
  // not). Aborted when the lease is lost.
  absl::Status Complete(const std::string& id, const std::string& owner);
  // RUNNING under owner -> FAILED with `error` (samples removed).
  absl::Status Fail(const std::string& id, const std::string& owner, const std::string& error);
  // RUNNING under owner -> CANCELLED (samples removed).
  absl::Status FinishCancelled(const std::string& id, const std::string& owner);
  // RUNNING under owner -> QUEUED at once, keeping the samples; the start is not counted
  // (attempts - 1). For a worker that stops cleanly between batches (server shutdown).
  absl::Status Release(const std::string& id, const std::string& owner);

  // Samples [offset, offset + limit) of a SUCCEEDED job in index order (limit <= 0: all).
  // NotFound for an unknown job, FailedPrecondition unless SUCCEEDED.
  absl::StatusOr<std::vector<pb::AugmentedSample>> ReadSamples(const std::string& id,
                                                               int64_t offset, int64_t limit);
  // Removes finished jobs older than the retention. Returns how many.
  absl::StatusOr<int> Purge();
  // Jobs per state (every state present, zeros included).
  absl::StatusOr<std::map<pb::JobState, int64_t>> CountByState();

  int64_t NowMs() const;
  const JobStoreOptions& options() const { return options_; }

 private:
  explicit JobStore(JobStoreOptions options) : options_(std::move(options)) {}
  absl::Status Exec(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Creates the schema, or migrates an older one to kSchemaVersion.
  absl::Status MigrateLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<pb::Job> GetLocked(const std::string& id, bool with_spec,
                                    const Visibility& visible) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // OK when `id` is RUNNING with lease_owner = owner.
  absl::Status CheckLeaseLocked(const std::string& id, const std::string& owner)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status FinishLocked(const std::string& id, const std::string& owner, pb::JobState state,
                            const std::string& error) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const JobStoreOptions options_;
  absl::Mutex mu_;
  sqlite3* db_ ABSL_GUARDED_BY(mu_) = nullptr;
};

// True for SUCCEEDED, FAILED and CANCELLED.
bool IsFinished(pb::JobState state);

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_JOB_STORE_H_
