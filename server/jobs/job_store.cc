#include "server/jobs/job_store.h"

#include <random>
#include <regex>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "server/jobs/pg_job_store.h"
#include "server/jobs/sqlite_job_store.h"

namespace mixmatch::server::jobs {

bool IsFinished(pb::JobState state) {
  return state == pb::JOB_STATE_SUCCEEDED || state == pb::JOB_STATE_FAILED ||
         state == pb::JOB_STATE_CANCELLED;
}

std::string NewJobId() {
  static std::mt19937_64 rng{std::random_device{}() ^
                             static_cast<uint64_t>(absl::ToUnixNanos(absl::Now()))};
  static absl::Mutex mu;
  absl::MutexLock lock(&mu);
  return absl::StrFormat("job-%016x", rng());
}

std::string GaveUpError(int max_attempts) {
  return absl::StrCat("gave up after ", max_attempts, " attempts (the worker was lost each time)");
}

bool JobStore::IsPostgresUrl(const std::string& path) {
  return absl::StartsWith(path, "postgresql://") || absl::StartsWith(path, "postgres://");
}

std::string JobStore::Redacted(const std::string& path) {
  static const std::regex userinfo(R"(^(postgres(?:ql)?://[^:/@]*):[^@/]*@)");
  static const std::regex param(R"(([?&]password=)[^&]*)");
  return std::regex_replace(std::regex_replace(path, userinfo, "$1:***@"), param, "$1***");
}

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const JobStoreOptions& options) {
  if (options.path.empty()) return absl::InvalidArgumentError("jobs db: empty path");
  if (IsPostgresUrl(options.path)) return PgJobStore::Open(options);
  return SqliteJobStore::Open(options);
}

int64_t JobStore::NowMs() const {
  return options_.now_ms ? options_.now_ms() : absl::ToUnixMillis(absl::Now());
}

}  // namespace mixmatch::server::jobs
