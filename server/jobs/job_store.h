// The durable queue of augmentation jobs (--jobs-db), behind one interface with two
// implementations: SQLite (a file; the embedded default, one server per file:
// sqlite_job_store.h) and PostgreSQL (a postgresql:// URL; any number of servers share one
// queue: pg_job_store.h). The contract below holds for both.
//
// Data: jobs (one row per job: spec, state, progress, attempts, lease, timestamps) and
// samples (job id, index, AugmentedSample bytes). Every change is one transaction, so a process
// killed at any point (kill -9) leaves either the old or the new state.
//
// States: QUEUED -> RUNNING (Claim: a lease of `lease` held by an owner id, renewed by
// Heartbeat and AppendSamples) -> SUCCEEDED (Complete) | FAILED (Fail) | CANCELLED (Cancel).
// A RUNNING job whose lease expired (its server died or hung) returns to QUEUED at the next
// Claim and is claimed again with attempts + 1; after `max_attempts` starts it is FAILED. A job
// is leased to one owner at a time: Claim takes it in the same transaction that checks it is
// free (PostgreSQL: SELECT ... FOR UPDATE SKIP LOCKED, so concurrent claims from several
// servers take different jobs without waiting on each other).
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
// Time: leases and timestamps are the calling server's clock (options.now_ms), so servers that
// share a PostgreSQL queue need clocks agreeing to well within a lease (NTP does).
//
// Errors: Unavailable when the database cannot be reached (PostgreSQL: after reconnecting and
// retrying for `options.unavailable_retry`), Internal for other database failures.
//
// Thread safety: all methods of both implementations are thread-safe.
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

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "mixmatch/v1/augment.pb.h"

namespace mixmatch::server::jobs {

namespace pb = ::mixmatch::v1;

struct JobStoreOptions {
  // Required: a PostgreSQL connection URL ("postgresql://..." or "postgres://...", libpq's
  // syntax, e.g. postgresql://user@host/db or postgresql:///db?host=/run/postgresql), or
  // else the SQLite database file.
  std::string path;
  absl::Duration retention = absl::Hours(24 * 7);  // default 7 days after finishing
  int max_attempts = 3;                            // default 3 starts, then FAILED
  // PostgreSQL: how long a call keeps reconnecting and retrying while the database is
  // unreachable (a restart, a failover) before it answers Unavailable.
  absl::Duration unavailable_retry = absl::Seconds(30);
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
  // Opens the store `options.path` names, creating or migrating its schema (see
  // JobStoreOptions::path). Unavailable naming the database when it cannot be opened;
  // FailedPrecondition for a schema newer than this server knows.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const JobStoreOptions& options);
  // True when `path` names a PostgreSQL database rather than an SQLite file.
  static bool IsPostgresUrl(const std::string& path);
  // `path` as logs and errors show it: a PostgreSQL URL without its password (in the user
  // part or a password= parameter), anything else unchanged.
  static std::string Redacted(const std::string& path);
  virtual ~JobStore() = default;
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Queues a new job of `submitter`, or returns the existing one when `request_id` is
  // non-empty and already used by the same submitter with the same spec (second = false).
  // AlreadyExists when that submitter used it with another spec.
  virtual absl::StatusOr<std::pair<pb::Job, bool>> Create(const std::string& submitter,
                                                          const std::string& request_id,
                                                          const pb::AugmentationSpec& spec,
                                                          int64_t total,
                                                          const std::string& model_version) = 0;
  // NotFound when unknown or not visible. with_spec = false leaves Job.spec empty (cheap
  // polling).
  virtual absl::StatusOr<pb::Job> Get(const std::string& id, bool with_spec = true,
                                      const Visibility& visible = Visibility::All()) = 0;
  // Newest first; state UNSPECIFIED = all; before_id: only jobs created before that one (which
  // must be visible). Uploaded leader frames are stripped from the returned specs.
  virtual absl::StatusOr<std::vector<pb::Job>> List(
      pb::JobState state, int limit, const std::string& before_id,
      const Visibility& visible = Visibility::All()) = 0;
  // QUEUED -> CANCELLED; RUNNING -> cancel_requested; finished: unchanged. The job after it.
  // NotFound when unknown or not visible.
  virtual absl::StatusOr<pb::Job> RequestCancel(const std::string& id,
                                                const Visibility& visible = Visibility::All()) = 0;

  // Returns expired RUNNING jobs to QUEUED, then leases the oldest QUEUED job to `owner`
  // (nullopt when none). A job whose attempts reached max_attempts becomes FAILED instead.
  virtual absl::StatusOr<std::optional<ClaimedJob>> Claim(const std::string& owner,
                                                          absl::Duration lease) = 0;
  // Renews the lease. Returns whether cancellation was requested; Aborted ("lease lost") when
  // the job is no longer RUNNING under `owner`.
  // (AppendSamples without samples.)
  absl::StatusOr<bool> Heartbeat(const std::string& id, const std::string& owner,
                                 absl::Duration lease) {
    return AppendSamples(id, owner, lease, -1, {});
  }
  // Stores samples first_index.. (serialised AugmentedSample) and sets done_sequences to
  // first_index + samples.size(), renewing the lease, in one transaction. Returns whether
  // cancellation was requested; Aborted when the lease is lost. Storing the same samples again
  // (a retry) is harmless.
  virtual absl::StatusOr<bool> AppendSamples(const std::string& id, const std::string& owner,
                                             absl::Duration lease, int64_t first_index,
                                             const std::vector<std::string>& samples) = 0;
  // RUNNING under owner -> SUCCEEDED (REQUIRES: every sample stored; FailedPrecondition if
  // not). Aborted when the lease is lost.
  virtual absl::Status Complete(const std::string& id, const std::string& owner) = 0;
  // RUNNING under owner -> FAILED with `error` (samples removed).
  virtual absl::Status Fail(const std::string& id, const std::string& owner,
                            const std::string& error) = 0;
  // RUNNING under owner -> CANCELLED (samples removed).
  virtual absl::Status FinishCancelled(const std::string& id, const std::string& owner) = 0;
  // RUNNING under owner -> QUEUED at once, keeping the samples; the start is not counted
  // (attempts - 1). For a worker that stops cleanly between batches (server shutdown).
  virtual absl::Status Release(const std::string& id, const std::string& owner) = 0;

  // Samples [offset, offset + limit) of a SUCCEEDED job in index order (limit <= 0: all).
  // NotFound for an unknown job, FailedPrecondition unless SUCCEEDED.
  virtual absl::StatusOr<std::vector<pb::AugmentedSample>> ReadSamples(const std::string& id,
                                                                       int64_t offset,
                                                                       int64_t limit) = 0;
  // Removes finished jobs older than the retention. Returns how many.
  virtual absl::StatusOr<int> Purge() = 0;
  // Jobs per state (every state present, zeros included).
  virtual absl::StatusOr<std::map<pb::JobState, int64_t>> CountByState() = 0;

  int64_t NowMs() const;
  const JobStoreOptions& options() const { return options_; }

 protected:
  explicit JobStore(JobStoreOptions options) : options_(std::move(options)) {}

 private:
  const JobStoreOptions options_;
};

// True for SUCCEEDED, FAILED and CANCELLED.
bool IsFinished(pb::JobState state);

// For the implementations: a new random job id ("job-" and 16 hex digits), and the message
// of a job that failed for good after max_attempts lost workers.
std::string NewJobId();
std::string GaveUpError(int max_attempts);

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_JOB_STORE_H_
