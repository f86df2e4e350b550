// The job store on one SQLite database file in WAL mode (JobStore's contract: job_store.h).
//
// One server process per file is the intended deployment; several on one file would still not
// run a job twice at once (a claim takes the lease in an IMMEDIATE transaction), but an owner
// whose lease was taken over learns it only at its next heartbeat. For several servers, use
// PostgreSQL (pg_job_store.h).
//
// Schema versions: 1 (request ids unique over all submitters), 2 (jobs.submitter; request ids
// unique per submitter). A version-1 file is migrated in place at open.
//
// Thread safety: thread-safe (one connection, serialised by a mutex).
#ifndef MIXMATCH_SERVER_JOBS_SQLITE_JOB_STORE_H_
#define MIXMATCH_SERVER_JOBS_SQLITE_JOB_STORE_H_

#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/jobs/job_store.h"

struct sqlite3;

namespace mixmatch::server::jobs {

class SqliteJobStore final : public JobStore {
 public:
  // Opens (creating when absent) options.path, sets WAL mode and creates or migrates the
  // schema. Unavailable naming the path when it cannot be opened.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const JobStoreOptions& options);
  ~SqliteJobStore() override;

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
  explicit SqliteJobStore(JobStoreOptions options) : JobStore(std::move(options)) {}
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

  absl::Mutex mu_;
  sqlite3* db_ ABSL_GUARDED_BY(mu_) = nullptr;
};

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_SQLITE_JOB_STORE_H_
