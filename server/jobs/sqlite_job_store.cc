#include "server/jobs/sqlite_job_store.h"

#include <sqlite3.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch::server::jobs {
namespace {

constexpr int kSchemaVersion = 2;

constexpr char kMetaSchema[] =
    "CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL)";

// Version 2: jobs belong to the identity that submitted them (submitter), and a request id is
// unique per submitter. Version 1 databases are migrated at open (their jobs keep submitter
// '', the identity of a server without tokens; admins see them).
constexpr char kSchema[] = R"sql(
CREATE TABLE IF NOT EXISTS jobs(
  id TEXT PRIMARY KEY,
  request_id TEXT,
  spec BLOB NOT NULL,
  state INTEGER NOT NULL,
  total INTEGER NOT NULL,
  done INTEGER NOT NULL DEFAULT 0,
  attempts INTEGER NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT '',
  created_ms INTEGER NOT NULL,
  started_ms INTEGER NOT NULL DEFAULT 0,
  finished_ms INTEGER NOT NULL DEFAULT 0,
  model_version TEXT NOT NULL,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  lease_owner TEXT NOT NULL DEFAULT '',
  lease_expires_ms INTEGER NOT NULL DEFAULT 0,
  submitter TEXT NOT NULL DEFAULT '');
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs(state);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_by_request ON jobs(submitter, request_id);
CREATE TABLE IF NOT EXISTS samples(
  job_id TEXT NOT NULL,
  idx INTEGER NOT NULL,
  sample BLOB NOT NULL,
  PRIMARY KEY(job_id, idx)) WITHOUT ROWID;
)sql";

// Version 1 -> 2 (in one transaction): the table is rebuilt without the column-wide UNIQUE on
// request_id, which SQLite cannot drop in place.
constexpr char kMigrate1To2[] = R"sql(
ALTER TABLE jobs RENAME TO jobs_v1;
DROP INDEX IF EXISTS jobs_by_state;
)sql";
constexpr char kMigrate1To2Copy[] = R"sql(
INSERT INTO jobs(rowid, id, request_id, spec, state, total, done, attempts, error, created_ms,
                 started_ms, finished_ms, model_version, cancel_requested, lease_owner,
                 lease_expires_ms)
  SELECT rowid, id, request_id, spec, state, total, done, attempts, error, created_ms,
         started_ms, finished_ms, model_version, cancel_requested, lease_owner, lease_expires_ms
  FROM jobs_v1;
DROP TABLE jobs_v1;
UPDATE meta SET value = '2' WHERE key = 'schema_version';
)sql";

constexpr char kJobColumns[] =
    "id, IFNULL(request_id, ''), spec, state, total, done, attempts, error, created_ms, "
    "started_ms, finished_ms, model_version, cancel_requested, submitter, rowid";

// A prepared statement, finalised on destruction.
class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& sql) : db_(db) {
    rc_ = sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr);
  }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  absl::Status status() const {
    if (rc_ == SQLITE_OK) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("jobs db: ", sqlite3_errmsg(db_)));
  }
  Stmt& Bind(int i, const std::string& s) {
    sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& BindBlob(int i, const std::string& s) {
    sqlite3_bind_blob(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& Bind(int i, int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Stmt& BindNull(int i) {
    sqlite3_bind_null(stmt_, i);
    return *this;
  }
  // True: a row is ready; false: done. Errors become Internal.
  absl::StatusOr<bool> Step() {
    if (stmt_ == nullptr) return status();
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    if (rc == SQLITE_CONSTRAINT) {
      return absl::AlreadyExistsError(absl::StrCat("jobs db: ", sqlite3_errmsg(db_)));
    }
    return absl::InternalError(absl::StrCat("jobs db: ", sqlite3_errmsg(db_)));
  }
  absl::Status Run() {
    auto r = Step();
    return r.ok() ? absl::OkStatus() : r.status();
  }
  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  std::string Text(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p == nullptr ? std::string() : std::string(static_cast<const char*>(p), n);
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  int rc_;
};

// Reads a job row selected with kJobColumns.
pb::Job JobFromRow(const Stmt& s, bool with_spec, int64_t retention_ms) {
  pb::Job j;
  j.set_id(s.Text(0));
  j.set_request_id(s.Text(1));
  if (with_spec) j.mutable_spec()->ParseFromString(s.Text(2));
  j.set_state(static_cast<pb::JobState>(s.Int(3)));
  j.set_total_sequences(s.Int(4));
  j.set_done_sequences(s.Int(5));
  j.set_attempts(static_cast<int32_t>(s.Int(6)));
  j.set_error(s.Text(7));
  j.set_created_unix_ms(s.Int(8));
  j.set_started_unix_ms(s.Int(9));
  j.set_finished_unix_ms(s.Int(10));
  j.set_model_version(s.Text(11));
  j.set_cancel_requested(s.Int(12) != 0);
  j.set_submitted_by(s.Text(13));
  if (IsFinished(j.state())) j.set_expires_unix_ms(j.finished_unix_ms() + retention_ms);
  return j;
}

// Commits on Commit(), rolls back otherwise.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) {
    ok_ = sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) == SQLITE_OK;
  }
  ~Transaction() {
    if (ok_ && !committed_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  absl::Status status() const {
    return ok_ ? absl::OkStatus()
               : absl::InternalError(absl::StrCat("jobs db: begin: ", sqlite3_errmsg(db_)));
  }
  absl::Status Commit() {
    if (sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) {
      return absl::InternalError(absl::StrCat("jobs db: commit: ", sqlite3_errmsg(db_)));
    }
    committed_ = true;
    return absl::OkStatus();
  }

 private:
  sqlite3* db_;
  bool ok_ = false;
  bool committed_ = false;
};

}  // namespace

absl::StatusOr<std::unique_ptr<JobStore>> SqliteJobStore::Open(const JobStoreOptions& options) {
  if (options.path.empty()) return absl::InvalidArgumentError("jobs db: empty path");
  std::unique_ptr<SqliteJobStore> store(new SqliteJobStore(options));
  absl::MutexLock lock(&store->mu_);
  const int rc = sqlite3_open_v2(options.path.c_str(), &store->db_,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  if (rc != SQLITE_OK) {
    const std::string why = store->db_ != nullptr ? sqlite3_errmsg(store->db_) : "out of memory";
    return absl::UnavailableError(absl::StrCat(options.path, ": cannot open the jobs db: ", why));
  }
  sqlite3_busy_timeout(store->db_, 5000);
  // WAL: readers never block the writer; synchronous=FULL: a committed batch survives a crash
  // of the machine too, not only of the process.
  for (const char* pragma : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL"}) {
    if (auto s = store->Exec(pragma); !s.ok()) {
      return absl::UnavailableError(absl::StrCat(options.path, ": ", s.message()));
    }
  }
  if (auto s = store->MigrateLocked(); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat(options.path, ": ", s.message()));
  }
  return std::unique_ptr<JobStore>(std::move(store));
}

absl::Status SqliteJobStore::MigrateLocked() {
  if (auto s = Exec(kMetaSchema); !s.ok()) return s;
  int version = 0;  // 0: a new database
  {
    Stmt get(db_, "SELECT value FROM meta WHERE key = 'schema_version'");
    auto row = get.Step();
    if (!row.ok()) return row.status();
    if (*row &&
        (!absl::SimpleAtoi(get.Text(0), &version) || version < 1 || version > kSchemaVersion)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "jobs db schema version ", get.Text(0), ", this server knows 1 to ", kSchemaVersion));
    }
  }
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  if (version == 1) {
    if (auto s = Exec(kMigrate1To2); !s.ok()) return s;
  }
  if (auto s = Exec(kSchema); !s.ok()) return s;
  if (version == 1) {
    if (auto s = Exec(kMigrate1To2Copy); !s.ok()) return s;
  }
  if (auto s = Exec(absl::StrCat("INSERT OR IGNORE INTO meta VALUES('schema_version', '",
                                 kSchemaVersion, "')")
                        .c_str());
      !s.ok()) {
    return s;
  }
  return txn.Commit();
}

SqliteJobStore::~SqliteJobStore() {
  absl::MutexLock lock(&mu_);
  if (db_ != nullptr) sqlite3_close(db_);
}

absl::Status SqliteJobStore::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string why = err != nullptr ? err : sqlite3_errmsg(db_);
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat("jobs db: ", why));
  }
  return absl::OkStatus();
}

absl::StatusOr<pb::Job> SqliteJobStore::GetLocked(const std::string& id, bool with_spec,
                                                  const Visibility& visible) {
  Stmt s(db_,
         absl::StrCat("SELECT ", kJobColumns, " FROM jobs WHERE id = ? AND (? OR submitter = ?)"));
  s.Bind(1, id).Bind(2, int64_t{visible.all}).Bind(3, visible.submitter);
  auto row = s.Step();
  if (!row.ok()) return row.status();
  // Another identity's job answers as an unknown one: its existence is not told either.
  if (!*row) return absl::NotFoundError(absl::StrCat("id: no job \"", id, "\""));
  return JobFromRow(s, with_spec, absl::ToInt64Milliseconds(options().retention));
}

absl::StatusOr<std::pair<pb::Job, bool>> SqliteJobStore::Create(const std::string& submitter,
                                                                const std::string& request_id,
                                                                const pb::AugmentationSpec& spec,
                                                                int64_t total,
                                                                const std::string& model_version) {
  std::string spec_bytes;
  spec.SerializeToString(&spec_bytes);
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  if (!request_id.empty()) {
    Stmt find(db_, "SELECT id, spec FROM jobs WHERE submitter = ? AND request_id = ?");
    find.Bind(1, submitter).Bind(2, request_id);
    auto row = find.Step();
    if (!row.ok()) return row.status();
    if (*row) {
      if (find.Text(1) != spec_bytes) {
        return absl::AlreadyExistsError(absl::StrCat("request_id: \"", request_id,
                                                     "\" was used for job ", find.Text(0),
                                                     " with a different spec"));
      }
      auto job = GetLocked(find.Text(0), true, Visibility::All());
      if (!job.ok()) return job.status();
      return std::make_pair(*std::move(job), false);
    }
  }
  const std::string id = NewJobId();
  Stmt ins(db_,
           "INSERT INTO jobs(id, request_id, spec, state, total, created_ms, model_version, "
           "submitter) VALUES(?, ?, ?, ?, ?, ?, ?, ?)");
  ins.Bind(1, id);
  if (request_id.empty()) {
    ins.BindNull(2);
  } else {
    ins.Bind(2, request_id);
  }
  ins.BindBlob(3, spec_bytes)
      .Bind(4, static_cast<int64_t>(pb::JOB_STATE_QUEUED))
      .Bind(5, total)
      .Bind(6, NowMs())
      .Bind(7, model_version)
      .Bind(8, submitter);
  if (auto s = ins.Run(); !s.ok()) return s;
  auto job = GetLocked(id, true, Visibility::All());
  if (!job.ok()) return job.status();
  if (auto s = txn.Commit(); !s.ok()) return s;
  return std::make_pair(*std::move(job), true);
}

absl::StatusOr<pb::Job> SqliteJobStore::Get(const std::string& id, bool with_spec,
                                            const Visibility& visible) {
  absl::MutexLock lock(&mu_);
  return GetLocked(id, with_spec, visible);
}

absl::StatusOr<std::vector<pb::Job>> SqliteJobStore::List(pb::JobState state, int limit,
                                                          const std::string& before_id,
                                                          const Visibility& visible) {
  absl::MutexLock lock(&mu_);
  int64_t before_rowid = INT64_MAX;
  if (!before_id.empty()) {
    Stmt r(db_, "SELECT rowid FROM jobs WHERE id = ? AND (? OR submitter = ?)");
    r.Bind(1, before_id).Bind(2, int64_t{visible.all}).Bind(3, visible.submitter);
    auto row = r.Step();
    if (!row.ok()) return row.status();
    if (!*row) return absl::NotFoundError(absl::StrCat("before_id: no job \"", before_id, "\""));
    before_rowid = r.Int(0);
  }
  Stmt s(db_, absl::StrCat("SELECT ", kJobColumns,
                           " FROM jobs WHERE rowid < ? AND (? = 0 OR state = ?) "
                           "AND (? OR submitter = ?) ORDER BY rowid DESC LIMIT ?"));
  s.Bind(1, before_rowid)
      .Bind(2, static_cast<int64_t>(state))
      .Bind(3, static_cast<int64_t>(state))
      .Bind(4, int64_t{visible.all})
      .Bind(5, visible.submitter)
      .Bind(6, static_cast<int64_t>(limit));
  std::vector<pb::Job> out;
  for (;;) {
    auto row = s.Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    out.push_back(JobFromRow(s, true, absl::ToInt64Milliseconds(options().retention)));
    if (out.back().spec().has_uploaded()) {
      for (auto& m : *out.back().mutable_spec()->mutable_uploaded()->mutable_motions()) {
        m.clear_frames();
      }
    }
  }
  return out;
}

absl::StatusOr<pb::Job> SqliteJobStore::RequestCancel(const std::string& id,
                                                      const Visibility& visible) {
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  auto job = GetLocked(id, false, visible);
  if (!job.ok()) return job.status();
  if (job->state() == pb::JOB_STATE_QUEUED) {
    Stmt u(db_, "UPDATE jobs SET state = ?, finished_ms = ? WHERE id = ?");
    u.Bind(1, static_cast<int64_t>(pb::JOB_STATE_CANCELLED)).Bind(2, NowMs()).Bind(3, id);
    if (auto s = u.Run(); !s.ok()) return s;
    Stmt d(db_, "DELETE FROM samples WHERE job_id = ?");
    d.Bind(1, id);
    if (auto s = d.Run(); !s.ok()) return s;
  } else if (job->state() == pb::JOB_STATE_RUNNING) {
    Stmt u(db_, "UPDATE jobs SET cancel_requested = 1 WHERE id = ?");
    u.Bind(1, id);
    if (auto s = u.Run(); !s.ok()) return s;
  }
  auto after = GetLocked(id, true, Visibility::All());
  if (!after.ok()) return after.status();
  if (auto s = txn.Commit(); !s.ok()) return s;
  return after;
}

absl::StatusOr<std::optional<ClaimedJob>> SqliteJobStore::Claim(const std::string& owner,
                                                                absl::Duration lease) {
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  const int64_t now = NowMs();
  {
    // Expired leases: the job goes back to the queue (a cancel request ends it instead).
    Stmt back(db_,
              "UPDATE jobs SET state = CASE WHEN cancel_requested = 1 THEN ? ELSE ? END, "
              "finished_ms = CASE WHEN cancel_requested = 1 THEN ? ELSE 0 END, lease_owner = '' "
              "WHERE state = ? AND lease_expires_ms < ?");
    back.Bind(1, static_cast<int64_t>(pb::JOB_STATE_CANCELLED))
        .Bind(2, static_cast<int64_t>(pb::JOB_STATE_QUEUED))
        .Bind(3, now)
        .Bind(4, static_cast<int64_t>(pb::JOB_STATE_RUNNING))
        .Bind(5, now);
    if (auto s = back.Run(); !s.ok()) return s;
    Stmt give_up(db_,
                 "UPDATE jobs SET state = ?, finished_ms = ?, error = ? "
                 "WHERE state = ? AND attempts >= ?");
    give_up.Bind(1, static_cast<int64_t>(pb::JOB_STATE_FAILED))
        .Bind(2, now)
        .Bind(3, GaveUpError(options().max_attempts))
        .Bind(4, static_cast<int64_t>(pb::JOB_STATE_QUEUED))
        .Bind(5, static_cast<int64_t>(options().max_attempts));
    if (auto s = give_up.Run(); !s.ok()) return s;
    // Cancelled or failed here: their partial samples go.
    Stmt d(db_, "DELETE FROM samples WHERE job_id IN (SELECT id FROM jobs WHERE state IN (?, ?))");
    d.Bind(1, static_cast<int64_t>(pb::JOB_STATE_CANCELLED))
        .Bind(2, static_cast<int64_t>(pb::JOB_STATE_FAILED));
    if (auto s = d.Run(); !s.ok()) return s;
  }
  Stmt next(db_, "SELECT id FROM jobs WHERE state = ? ORDER BY rowid LIMIT 1");
  next.Bind(1, static_cast<int64_t>(pb::JOB_STATE_QUEUED));
  auto row = next.Step();
  if (!row.ok()) return row.status();
  if (!*row) {
    if (auto s = txn.Commit(); !s.ok()) return s;
    return std::optional<ClaimedJob>();
  }
  const std::string id = next.Text(0);
  Stmt u(db_,
         "UPDATE jobs SET state = ?, attempts = attempts + 1, lease_owner = ?, "
         "lease_expires_ms = ?, started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END "
         "WHERE id = ?");
  u.Bind(1, static_cast<int64_t>(pb::JOB_STATE_RUNNING))
      .Bind(2, owner)
      .Bind(3, now + absl::ToInt64Milliseconds(lease))
      .Bind(4, now)
      .Bind(5, id);
  if (auto s = u.Run(); !s.ok()) return s;
  auto job = GetLocked(id, true, Visibility::All());
  if (!job.ok()) return job.status();
  // Progress is what the samples table holds (the rows of earlier attempts are kept).
  Stmt c(db_, "SELECT COUNT(*) FROM samples WHERE job_id = ?");
  c.Bind(1, id);
  auto crow = c.Step();
  if (!crow.ok()) return crow.status();
  ClaimedJob out;
  out.done = c.Int(0);
  job->set_done_sequences(out.done);
  out.job = *std::move(job);
  if (auto s = txn.Commit(); !s.ok()) return s;
  return std::optional<ClaimedJob>(std::move(out));
}

absl::Status SqliteJobStore::CheckLeaseLocked(const std::string& id, const std::string& owner) {
  Stmt s(db_, "SELECT state, lease_owner FROM jobs WHERE id = ?");
  s.Bind(1, id);
  auto row = s.Step();
  if (!row.ok()) return row.status();
  if (!*row) return absl::AbortedError(absl::StrCat("lease lost: job ", id, " was removed"));
  if (s.Int(0) != pb::JOB_STATE_RUNNING || s.Text(1) != owner) {
    return absl::AbortedError(absl::StrCat("lease lost: job ", id, " is no longer ours"));
  }
  return absl::OkStatus();
}

absl::StatusOr<bool> SqliteJobStore::AppendSamples(const std::string& id, const std::string& owner,
                                                   absl::Duration lease, int64_t first_index,
                                                   const std::vector<std::string>& samples) {
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  if (auto s = CheckLeaseLocked(id, owner); !s.ok()) return s;
  for (size_t i = 0; i < samples.size(); ++i) {
    Stmt ins(db_, "INSERT OR REPLACE INTO samples(job_id, idx, sample) VALUES(?, ?, ?)");
    ins.Bind(1, id).Bind(2, first_index + static_cast<int64_t>(i)).BindBlob(3, samples[i]);
    if (auto s = ins.Run(); !s.ok()) return s;
  }
  if (first_index >= 0) {
    Stmt u(db_, "UPDATE jobs SET done = ?, lease_expires_ms = ? WHERE id = ?");
    u.Bind(1, first_index + static_cast<int64_t>(samples.size()))
        .Bind(2, NowMs() + absl::ToInt64Milliseconds(lease))
        .Bind(3, id);
    if (auto s = u.Run(); !s.ok()) return s;
  } else {
    Stmt u(db_, "UPDATE jobs SET lease_expires_ms = ? WHERE id = ?");
    u.Bind(1, NowMs() + absl::ToInt64Milliseconds(lease)).Bind(2, id);
    if (auto s = u.Run(); !s.ok()) return s;
  }
  Stmt c(db_, "SELECT cancel_requested FROM jobs WHERE id = ?");
  c.Bind(1, id);
  auto row = c.Step();
  if (!row.ok()) return row.status();
  const bool cancel = *row && c.Int(0) != 0;
  if (auto s = txn.Commit(); !s.ok()) return s;
  return cancel;
}

absl::Status SqliteJobStore::FinishLocked(const std::string& id, const std::string& owner,
                                          pb::JobState state, const std::string& error) {
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  if (auto s = CheckLeaseLocked(id, owner); !s.ok()) return s;
  if (state == pb::JOB_STATE_SUCCEEDED) {
    Stmt c(db_,
           "SELECT (SELECT COUNT(*) FROM samples WHERE job_id = ?1), total FROM jobs "
           "WHERE id = ?1");
    c.Bind(1, id);
    auto row = c.Step();
    if (!row.ok()) return row.status();
    if (!*row || c.Int(0) != c.Int(1)) {
      return absl::FailedPreconditionError(
          absl::StrCat("job ", id, ": ", c.Int(0), " of ", c.Int(1), " samples stored"));
    }
  } else {
    Stmt d(db_, "DELETE FROM samples WHERE job_id = ?");
    d.Bind(1, id);
    if (auto s = d.Run(); !s.ok()) return s;
  }
  Stmt u(db_,
         "UPDATE jobs SET state = ?, error = ?, finished_ms = ?, lease_owner = '', "
         "lease_expires_ms = 0, done = CASE WHEN ? THEN total ELSE done END WHERE id = ?");
  u.Bind(1, static_cast<int64_t>(state))
      .Bind(2, error)
      .Bind(3, NowMs())
      .Bind(4, static_cast<int64_t>(state == pb::JOB_STATE_SUCCEEDED))
      .Bind(5, id);
  if (auto s = u.Run(); !s.ok()) return s;
  return txn.Commit();
}

absl::Status SqliteJobStore::Complete(const std::string& id, const std::string& owner) {
  absl::MutexLock lock(&mu_);
  return FinishLocked(id, owner, pb::JOB_STATE_SUCCEEDED, "");
}

absl::Status SqliteJobStore::Fail(const std::string& id, const std::string& owner,
                                  const std::string& error) {
  absl::MutexLock lock(&mu_);
  return FinishLocked(id, owner, pb::JOB_STATE_FAILED, error);
}

absl::Status SqliteJobStore::FinishCancelled(const std::string& id, const std::string& owner) {
  absl::MutexLock lock(&mu_);
  return FinishLocked(id, owner, pb::JOB_STATE_CANCELLED, "");
}

absl::Status SqliteJobStore::Release(const std::string& id, const std::string& owner) {
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  if (auto s = CheckLeaseLocked(id, owner); !s.ok()) return s;
  Stmt u(db_,
         "UPDATE jobs SET state = ?, attempts = MAX(attempts - 1, 0), lease_owner = '', "
         "lease_expires_ms = 0 WHERE id = ?");
  u.Bind(1, static_cast<int64_t>(pb::JOB_STATE_QUEUED)).Bind(2, id);
  if (auto s = u.Run(); !s.ok()) return s;
  return txn.Commit();
}

absl::StatusOr<std::vector<pb::AugmentedSample>> SqliteJobStore::ReadSamples(const std::string& id,
                                                                             int64_t offset,
                                                                             int64_t limit) {
  absl::MutexLock lock(&mu_);
  auto job = GetLocked(id, false, Visibility::All());
  if (!job.ok()) return job.status();
  if (job->state() != pb::JOB_STATE_SUCCEEDED) {
    return absl::FailedPreconditionError(absl::StrCat(
        "id: job ", id, " is ", pb::JobState_Name(job->state()), ", results need SUCCEEDED"));
  }
  Stmt s(db_, "SELECT sample FROM samples WHERE job_id = ? AND idx >= ? ORDER BY idx LIMIT ?");
  s.Bind(1, id).Bind(2, offset).Bind(3, limit <= 0 ? INT64_MAX : limit);
  std::vector<pb::AugmentedSample> out;
  for (;;) {
    auto row = s.Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    out.emplace_back();
    if (!out.back().ParseFromString(s.Text(0))) {
      return absl::DataLossError(absl::StrCat("job ", id, ": a stored sample does not parse"));
    }
  }
  return out;
}

absl::StatusOr<int> SqliteJobStore::Purge() {
  absl::MutexLock lock(&mu_);
  Transaction txn(db_);
  if (auto s = txn.status(); !s.ok()) return s;
  const int64_t cutoff = NowMs() - absl::ToInt64Milliseconds(options().retention);
  const std::string finished =
      absl::StrCat("state IN (", pb::JOB_STATE_SUCCEEDED, ", ", pb::JOB_STATE_FAILED, ", ",
                   pb::JOB_STATE_CANCELLED, ") AND finished_ms < ?");
  Stmt d(db_, absl::StrCat("DELETE FROM samples WHERE job_id IN (SELECT id FROM jobs WHERE ",
                           finished, ")"));
  d.Bind(1, cutoff);
  if (auto s = d.Run(); !s.ok()) return s;
  Stmt j(db_, absl::StrCat("DELETE FROM jobs WHERE ", finished));
  j.Bind(1, cutoff);
  if (auto s = j.Run(); !s.ok()) return s;
  const int n = sqlite3_changes(db_);
  if (auto s = txn.Commit(); !s.ok()) return s;
  return n;
}

absl::StatusOr<std::map<pb::JobState, int64_t>> SqliteJobStore::CountByState() {
  absl::MutexLock lock(&mu_);
  std::map<pb::JobState, int64_t> out;
  for (int s = pb::JOB_STATE_QUEUED; s <= pb::JOB_STATE_CANCELLED; ++s) {
    out[static_cast<pb::JobState>(s)] = 0;
  }
  Stmt s(db_, "SELECT state, COUNT(*) FROM jobs GROUP BY state");
  for (;;) {
    auto row = s.Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    out[static_cast<pb::JobState>(s.Int(0))] = s.Int(1);
  }
  return out;
}

}  // namespace mixmatch::server::jobs
