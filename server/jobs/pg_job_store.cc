#include "server/jobs/pg_job_store.h"

#include <libpq-fe.h>

#include <algorithm>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server::jobs {
namespace {

constexpr int kSchemaVersion = 1;  // of the PostgreSQL schema (the SQLite file has its own)
// pg_advisory_xact_lock key of schema creation: servers opening at once take turns.
constexpr int64_t kSchemaLockKey = 0x6d69786d61746368;  // "mixmatch"

constexpr char kSchema[] = R"sql(
CREATE TABLE IF NOT EXISTS mixmatch_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS mixmatch_jobs(
  seq BIGSERIAL UNIQUE NOT NULL,
  id TEXT PRIMARY KEY,
  request_id TEXT,
  spec BYTEA NOT NULL,
  state INTEGER NOT NULL,
  total BIGINT NOT NULL,
  done BIGINT NOT NULL DEFAULT 0,
  attempts INTEGER NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT '',
  created_ms BIGINT NOT NULL,
  started_ms BIGINT NOT NULL DEFAULT 0,
  finished_ms BIGINT NOT NULL DEFAULT 0,
  model_version TEXT NOT NULL,
  cancel_requested BOOLEAN NOT NULL DEFAULT false,
  lease_owner TEXT NOT NULL DEFAULT '',
  lease_expires_ms BIGINT NOT NULL DEFAULT 0,
  submitter TEXT NOT NULL DEFAULT '');
CREATE INDEX IF NOT EXISTS mixmatch_jobs_by_state ON mixmatch_jobs(state, seq);
CREATE UNIQUE INDEX IF NOT EXISTS mixmatch_jobs_by_request ON mixmatch_jobs(submitter, request_id);
CREATE TABLE IF NOT EXISTS mixmatch_samples(
  job_id TEXT NOT NULL,
  idx BIGINT NOT NULL,
  sample BYTEA NOT NULL,
  PRIMARY KEY(job_id, idx));
)sql";

constexpr char kJobColumns[] =
    "id, COALESCE(request_id, ''), spec, state, total, done, attempts, error, created_ms, "
    "started_ms, finished_ms, model_version, cancel_requested, submitter";

// A failure of one statement: its SQLSTATE (empty when the connection itself failed) and text.
struct PgError {
  std::string sqlstate;
  std::string message;
};

// Retried (the transaction reruns): the connection is gone or the server is going away or
// starting (class 08, 57P01-57P03), a deadlock (40P01) or a serialisation failure (40001).
bool Retryable(const PgError& e, bool connection_bad) {
  if (connection_bad || e.sqlstate.empty()) return true;
  return e.sqlstate.rfind("08", 0) == 0 || e.sqlstate == "57P01" || e.sqlstate == "57P02" ||
         e.sqlstate == "57P03" || e.sqlstate == "40P01" || e.sqlstate == "40001";
}

// Statement parameters: text values, or bytes sent in binary format (bytea).
class Params {
 public:
  Params& Text(std::string v) {
    values_.push_back(std::move(v));
    binary_.push_back(0);
    null_.push_back(false);
    return *this;
  }
  Params& Int(int64_t v) { return Text(absl::StrCat(v)); }
  Params& Bool(bool v) { return Text(v ? "true" : "false"); }
  Params& Bytes(std::string v) {
    Text(std::move(v));
    binary_.back() = 1;
    return *this;
  }
  Params& Null() {
    Text("");
    null_.back() = true;
    return *this;
  }
  int size() const { return static_cast<int>(values_.size()); }
  // Pointers valid while this object lives unchanged.
  std::vector<const char*> pointers() const {
    std::vector<const char*> p(values_.size());
    for (size_t i = 0; i < values_.size(); ++i) p[i] = null_[i] ? nullptr : values_[i].data();
    return p;
  }
  std::vector<int> lengths() const {
    std::vector<int> n(values_.size());
    for (size_t i = 0; i < values_.size(); ++i) n[i] = static_cast<int>(values_[i].size());
    return n;
  }
  const std::vector<int>& formats() const { return binary_; }

 private:
  std::vector<std::string> values_;
  std::vector<int> binary_;
  std::vector<bool> null_;
};

}  // namespace

// One statement's rows (text format; bytea columns decoded by Bytes), freed on destruction.
class PgResult {
 public:
  explicit PgResult(PGresult* r) : r_(r) {}
  ~PgResult() { PQclear(r_); }
  PgResult(PgResult&& o) noexcept : r_(o.r_) { o.r_ = nullptr; }
  PgResult(const PgResult&) = delete;
  PgResult& operator=(const PgResult&) = delete;

  int rows() const { return PQntuples(r_); }
  // Rows an UPDATE or DELETE changed.
  int64_t changed() const {
    int64_t n = 0;
    return absl::SimpleAtoi(PQcmdTuples(r_), &n) ? n : 0;
  }
  std::string Text(int row, int col) const {
    return std::string(PQgetvalue(r_, row, col), PQgetlength(r_, row, col));
  }
  int64_t Int(int row, int col) const {
    int64_t v = 0;
    (void)absl::SimpleAtoi(Text(row, col), &v);
    return v;
  }
  bool Bool(int row, int col) const { return Text(row, col) == "t"; }
  std::string Bytes(int row, int col) const {
    size_t n = 0;
    unsigned char* p =
        PQunescapeBytea(reinterpret_cast<const unsigned char*>(PQgetvalue(r_, row, col)), &n);
    if (p == nullptr) return std::string();
    std::string out(reinterpret_cast<const char*>(p), n);
    PQfreemem(p);
    return out;
  }

 private:
  PGresult* r_;
};

// A libpq connection. Run answers the rows, or the statement's error (error() then tells
// whether to rerun the transaction).
class PgConnection {
 public:
  explicit PgConnection(std::string url) : url_(std::move(url)) {}
  ~PgConnection() {
    if (conn_ != nullptr) PQfinish(conn_);
  }

  // Connects when not connected or the connection broke. False with error() set on failure.
  bool Ensure() {
    if (conn_ != nullptr && PQstatus(conn_) == CONNECTION_OK) return true;
    if (conn_ != nullptr) PQfinish(conn_);
    conn_ = PQconnectdb(url_.c_str());
    if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) {
      last_ = {"", conn_ != nullptr ? Trimmed(PQerrorMessage(conn_)) : "out of memory"};
      return false;
    }
    // Server notices (e.g. "already exists, skipping") go to the debug log, not stderr.
    PQsetNoticeProcessor(
        conn_, [](void*, const char* message) { spdlog::debug("jobs db: {}", message); }, nullptr);
    // Statements wait at most 30 s for a lock or anything else (a stuck peer is an error).
    PGresult* r = PQexec(conn_, "SET statement_timeout = '30s'; SET lock_timeout = '10s'");
    PQclear(r);
    return true;
  }
  bool bad() const { return conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK; }
  const PgError& error() const { return last_; }

  absl::StatusOr<PgResult> Run(const char* sql, const Params& params = Params()) {
    const std::vector<const char*> values = params.pointers();
    const std::vector<int> lengths = params.lengths();
    PGresult* r = PQexecParams(conn_, sql, params.size(), nullptr, values.data(), lengths.data(),
                               params.formats().data(), 0);
    const ExecStatusType st = PQresultStatus(r);
    if (r != nullptr && (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK)) return PgResult(r);
    const char* state = r != nullptr ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
    last_ = {state != nullptr ? state : "",
             Trimmed(r != nullptr ? PQresultErrorMessage(r) : PQerrorMessage(conn_))};
    if (last_.message.empty()) last_.message = Trimmed(PQerrorMessage(conn_));
    PQclear(r);
    if (last_.sqlstate == "23505") {
      return absl::AlreadyExistsError(absl::StrCat("jobs db: ", last_.message));
    }
    return absl::InternalError(absl::StrCat("jobs db: ", last_.message));
  }
  // Runs several statements without parameters (the schema).
  absl::Status ExecScript(const char* sql) {
    PGresult* r = PQexec(conn_, sql);
    const bool ok = PQresultStatus(r) == PGRES_COMMAND_OK || PQresultStatus(r) == PGRES_TUPLES_OK;
    if (!ok) {
      const char* state = r != nullptr ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
      last_ = {state != nullptr ? state : "", Trimmed(PQerrorMessage(conn_))};
    }
    PQclear(r);
    return ok ? absl::OkStatus() : absl::InternalError(absl::StrCat("jobs db: ", last_.message));
  }
  // Runs a statement that returns nothing of interest.
  absl::Status Exec(const char* sql, const Params& params = Params()) {
    auto r = Run(sql, params);
    return r.ok() ? absl::OkStatus() : r.status();
  }
  void RollbackQuietly() {
    if (!bad()) PQclear(PQexec(conn_, "ROLLBACK"));
  }

 private:
  static std::string Trimmed(const char* s) {
    std::string out = s != nullptr ? s : "";
    while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
    return out;
  }

  const std::string url_;
  PGconn* conn_ = nullptr;
  PgError last_;
};

namespace {

// Reads a job row selected with kJobColumns.
pb::Job JobFromRow(const PgResult& r, int row, bool with_spec, int64_t retention_ms) {
  pb::Job j;
  j.set_id(r.Text(row, 0));
  j.set_request_id(r.Text(row, 1));
  if (with_spec) j.mutable_spec()->ParseFromString(r.Bytes(row, 2));
  j.set_state(static_cast<pb::JobState>(r.Int(row, 3)));
  j.set_total_sequences(r.Int(row, 4));
  j.set_done_sequences(r.Int(row, 5));
  j.set_attempts(static_cast<int32_t>(r.Int(row, 6)));
  j.set_error(r.Text(row, 7));
  j.set_created_unix_ms(r.Int(row, 8));
  j.set_started_unix_ms(r.Int(row, 9));
  j.set_finished_unix_ms(r.Int(row, 10));
  j.set_model_version(r.Text(row, 11));
  j.set_cancel_requested(r.Bool(row, 12));
  j.set_submitted_by(r.Text(row, 13));
  if (IsFinished(j.state())) j.set_expires_unix_ms(j.finished_unix_ms() + retention_ms);
  return j;
}

absl::StatusOr<pb::Job> GetJob(PgConnection& c, const std::string& id, bool with_spec,
                               const Visibility& visible, int64_t retention_ms,
                               bool for_update = false) {
  const std::string sql =
      absl::StrCat("SELECT ", kJobColumns, " FROM mixmatch_jobs WHERE id = $1 AND ($2::boolean OR ",
                   "submitter = $3)", for_update ? " FOR UPDATE" : "");
  auto r = c.Run(sql.c_str(), Params().Text(id).Bool(visible.all).Text(visible.submitter));
  if (!r.ok()) return r.status();
  // Another identity's job answers as an unknown one: its existence is not told either.
  if (r->rows() == 0) return absl::NotFoundError(absl::StrCat("id: no job \"", id, "\""));
  return JobFromRow(*r, 0, with_spec, retention_ms);
}

// OK when `id` is RUNNING with lease_owner = owner; the row stays locked to the transaction.
absl::Status CheckLease(PgConnection& c, const std::string& id, const std::string& owner) {
  auto r = c.Run("SELECT state, lease_owner FROM mixmatch_jobs WHERE id = $1 FOR UPDATE",
                 Params().Text(id));
  if (!r.ok()) return r.status();
  if (r->rows() == 0)
    return absl::AbortedError(absl::StrCat("lease lost: job ", id, " was removed"));
  if (r->Int(0, 0) != pb::JOB_STATE_RUNNING || r->Text(0, 1) != owner) {
    return absl::AbortedError(absl::StrCat("lease lost: job ", id, " is no longer ours"));
  }
  return absl::OkStatus();
}

}  // namespace

PgJobStore::PgJobStore(JobStoreOptions options)
    : JobStore(std::move(options)), conn_(std::make_unique<PgConnection>(this->options().path)) {}

PgJobStore::~PgJobStore() = default;

absl::Status PgJobStore::Transact(const std::function<absl::Status(PgConnection&)>& body) {
  absl::MutexLock lock(&mu_);
  const absl::Time give_up = absl::Now() + options().unavailable_retry;
  absl::Duration backoff = absl::Milliseconds(50);
  for (int attempt = 1;; ++attempt) {
    absl::Status s;
    bool retry = false;
    if (!conn_->Ensure()) {
      s = absl::UnavailableError(conn_->error().message);
      retry = true;
    } else {
      s = conn_->Exec("BEGIN");
      if (s.ok()) s = body(*conn_);
      if (s.ok()) s = conn_->Exec("COMMIT");
      if (!s.ok()) {
        // A status the body made itself (NotFound, Aborted, ...) is its answer; a failed
        // statement (Internal) is retried when the connection or a concurrent transaction
        // caused it.
        retry = s.code() == absl::StatusCode::kInternal && Retryable(conn_->error(), conn_->bad());
        conn_->RollbackQuietly();
      }
    }
    if (s.ok() || !retry) return s;
    const absl::Duration left = give_up - absl::Now();
    if (left <= absl::ZeroDuration()) {
      return absl::UnavailableError(absl::StrCat("jobs db ", Redacted(options().path),
                                                 " unavailable after ", attempt,
                                                 " attempts: ", s.message()));
    }
    if (attempt == 1 || attempt % 10 == 0) {
      spdlog::warn("jobs db: {} (attempt {}; retrying)", std::string(s.message()), attempt);
    }
    absl::SleepFor(std::min(backoff, left));
    backoff = std::min(backoff * 2, absl::Seconds(1));
  }
}

absl::StatusOr<std::unique_ptr<JobStore>> PgJobStore::Open(const JobStoreOptions& options) {
  std::unique_ptr<PgJobStore> store(new PgJobStore(options));
  const absl::Status s = store->Transact([&](PgConnection& c) -> absl::Status {
    if (auto s = c.Exec("SELECT pg_advisory_xact_lock($1)", Params().Int(kSchemaLockKey));
        !s.ok()) {
      return s;
    }
    // The tables first (IF NOT EXISTS: a no-op once they are there), then the version.
    if (auto s = c.Exec("SET LOCAL client_min_messages = warning"); !s.ok()) return s;
    if (auto s = c.ExecScript(kSchema); !s.ok()) return s;
    auto v = c.Run("SELECT value FROM mixmatch_meta WHERE key = 'schema_version'");
    if (!v.ok()) return v.status();
    if (v->rows() == 0) {
      return c.Exec("INSERT INTO mixmatch_meta VALUES('schema_version', $1)",
                    Params().Int(kSchemaVersion));
    }
    int version = 0;
    if (!absl::SimpleAtoi(v->Text(0, 0), &version) || version < 1 || version > kSchemaVersion) {
      return absl::FailedPreconditionError(absl::StrCat(
          "jobs db schema version ", v->Text(0, 0), ", this server knows 1 to ", kSchemaVersion));
    }
    return absl::OkStatus();
  });
  if (!s.ok()) {
    if (s.code() == absl::StatusCode::kUnavailable) return s;
    return absl::Status(s.code(), absl::StrCat(Redacted(options.path), ": ", s.message()));
  }
  return std::unique_ptr<JobStore>(std::move(store));
}

absl::StatusOr<std::pair<pb::Job, bool>> PgJobStore::Create(const std::string& submitter,
                                                            const std::string& request_id,
                                                            const pb::AugmentationSpec& spec,
                                                            int64_t total,
                                                            const std::string& model_version) {
  std::string spec_bytes;
  spec.SerializeToString(&spec_bytes);
  // Chosen once: a rerun after a COMMIT that did happen finds this id and returns it.
  const std::string id = NewJobId();
  const int64_t retention_ms = absl::ToInt64Milliseconds(options().retention);
  std::pair<pb::Job, bool> out;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    if (auto mine = GetJob(c, id, true, Visibility::All(), retention_ms); mine.ok()) {
      out = {*std::move(mine), true};
      return absl::OkStatus();
    } else if (mine.status().code() != absl::StatusCode::kNotFound) {
      return mine.status();
    }
    // The job of this submitter's request id, if there is one (then `out` holds it).
    auto by_request = [&]() -> absl::StatusOr<bool> {
      auto found =
          c.Run("SELECT id, spec FROM mixmatch_jobs WHERE submitter = $1 AND request_id = $2",
                Params().Text(submitter).Text(request_id));
      if (!found.ok()) return found.status();
      if (found->rows() == 0) return false;
      if (found->Bytes(0, 1) != spec_bytes) {
        return absl::AlreadyExistsError(absl::StrCat("request_id: \"", request_id,
                                                     "\" was used for job ", found->Text(0, 0),
                                                     " with a different spec"));
      }
      auto job = GetJob(c, found->Text(0, 0), true, Visibility::All(), retention_ms);
      if (!job.ok()) return job.status();
      out = {*std::move(job), false};
      return true;
    };
    if (!request_id.empty()) {
      auto found = by_request();
      if (!found.ok()) return found.status();
      if (*found) return absl::OkStatus();
    }
    Params p;
    p.Text(id);
    if (request_id.empty()) {
      p.Null();
    } else {
      p.Text(request_id);
    }
    p.Bytes(spec_bytes)
        .Int(pb::JOB_STATE_QUEUED)
        .Int(total)
        .Int(NowMs())
        .Text(model_version)
        .Text(submitter);
    // ON CONFLICT DO NOTHING: another server inserted the same (submitter, request_id) since
    // the check above. The INSERT waited for that transaction to commit, and the next
    // statement's snapshot (READ COMMITTED) sees its job.
    auto ins = c.Run(
        "INSERT INTO mixmatch_jobs(id, request_id, spec, state, total, created_ms, "
        "model_version, submitter) VALUES($1, $2, $3, $4, $5, $6, $7, $8) "
        "ON CONFLICT (submitter, request_id) DO NOTHING",
        p);
    if (!ins.ok()) return ins.status();
    if (ins->changed() == 0) {
      auto found = by_request();
      if (!found.ok()) return found.status();
      if (*found) return absl::OkStatus();
      return absl::InternalError("jobs db: a concurrent submit of the request id vanished");
    }
    auto job = GetJob(c, id, true, Visibility::All(), retention_ms);
    if (!job.ok()) return job.status();
    out = {*std::move(job), true};
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<pb::Job> PgJobStore::Get(const std::string& id, bool with_spec,
                                        const Visibility& visible) {
  pb::Job out;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    auto job = GetJob(c, id, with_spec, visible, absl::ToInt64Milliseconds(options().retention));
    if (!job.ok()) return job.status();
    out = *std::move(job);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<std::vector<pb::Job>> PgJobStore::List(pb::JobState state, int limit,
                                                      const std::string& before_id,
                                                      const Visibility& visible) {
  std::vector<pb::Job> out;
  const int64_t retention_ms = absl::ToInt64Milliseconds(options().retention);
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    out.clear();
    int64_t before_seq = INT64_MAX;
    if (!before_id.empty()) {
      auto r =
          c.Run("SELECT seq FROM mixmatch_jobs WHERE id = $1 AND ($2::boolean OR submitter = $3)",
                Params().Text(before_id).Bool(visible.all).Text(visible.submitter));
      if (!r.ok()) return r.status();
      if (r->rows() == 0) {
        return absl::NotFoundError(absl::StrCat("before_id: no job \"", before_id, "\""));
      }
      before_seq = r->Int(0, 0);
    }
    const std::string sql = absl::StrCat(
        "SELECT ", kJobColumns,
        " FROM mixmatch_jobs WHERE seq < $1::bigint AND ($2::int = 0 OR state = $2::int) AND "
        "($3::boolean OR submitter = $4) ORDER BY seq DESC LIMIT $5::bigint");
    auto r = c.Run(
        sql.c_str(),
        Params().Int(before_seq).Int(state).Bool(visible.all).Text(visible.submitter).Int(limit));
    if (!r.ok()) return r.status();
    for (int i = 0; i < r->rows(); ++i) {
      out.push_back(JobFromRow(*r, i, true, retention_ms));
      if (out.back().spec().has_uploaded()) {
        for (auto& m : *out.back().mutable_spec()->mutable_uploaded()->mutable_motions()) {
          m.clear_frames();
        }
      }
    }
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<pb::Job> PgJobStore::RequestCancel(const std::string& id,
                                                  const Visibility& visible) {
  pb::Job out;
  const int64_t retention_ms = absl::ToInt64Milliseconds(options().retention);
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    auto job = GetJob(c, id, false, visible, retention_ms, /*for_update=*/true);
    if (!job.ok()) return job.status();
    if (job->state() == pb::JOB_STATE_QUEUED) {
      if (auto s = c.Exec("UPDATE mixmatch_jobs SET state = $1, finished_ms = $2 WHERE id = $3",
                          Params().Int(pb::JOB_STATE_CANCELLED).Int(NowMs()).Text(id));
          !s.ok()) {
        return s;
      }
      if (auto s = c.Exec("DELETE FROM mixmatch_samples WHERE job_id = $1", Params().Text(id));
          !s.ok()) {
        return s;
      }
    } else if (job->state() == pb::JOB_STATE_RUNNING) {
      if (auto s = c.Exec("UPDATE mixmatch_jobs SET cancel_requested = true WHERE id = $1",
                          Params().Text(id));
          !s.ok()) {
        return s;
      }
    }
    auto after = GetJob(c, id, true, Visibility::All(), retention_ms);
    if (!after.ok()) return after.status();
    out = *std::move(after);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<std::optional<ClaimedJob>> PgJobStore::Claim(const std::string& owner,
                                                            absl::Duration lease) {
  std::optional<ClaimedJob> out;
  const int64_t retention_ms = absl::ToInt64Milliseconds(options().retention);
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    out.reset();
    const int64_t now = NowMs();
    // Expired leases: the job goes back to the queue (a cancel request ends it instead); jobs
    // out of attempts fail. SKIP LOCKED: rows another server is changing are its business.
    auto back = c.Run(
        "UPDATE mixmatch_jobs SET state = CASE WHEN cancel_requested THEN $1::int ELSE $2::int "
        "END, finished_ms = CASE WHEN cancel_requested THEN $3::bigint ELSE 0 END, "
        "lease_owner = '' WHERE id IN (SELECT id FROM mixmatch_jobs WHERE state = $4::int AND "
        "lease_expires_ms < $3::bigint "
        "FOR UPDATE SKIP LOCKED) RETURNING id, state",
        Params()
            .Int(pb::JOB_STATE_CANCELLED)
            .Int(pb::JOB_STATE_QUEUED)
            .Int(now)
            .Int(pb::JOB_STATE_RUNNING));
    if (!back.ok()) return back.status();
    auto give_up = c.Run(
        "UPDATE mixmatch_jobs SET state = $1, finished_ms = $2, error = $3 "
        "WHERE id IN (SELECT id FROM mixmatch_jobs WHERE state = $4 AND attempts >= $5 "
        "FOR UPDATE SKIP LOCKED) RETURNING id",
        Params()
            .Int(pb::JOB_STATE_FAILED)
            .Int(now)
            .Text(GaveUpError(options().max_attempts))
            .Int(pb::JOB_STATE_QUEUED)
            .Int(options().max_attempts));
    if (!give_up.ok()) return give_up.status();
    // Cancelled or failed here: their partial samples go.
    std::vector<std::string> ended;
    for (int i = 0; i < back->rows(); ++i) {
      if (back->Int(i, 1) == pb::JOB_STATE_CANCELLED) ended.push_back(back->Text(i, 0));
    }
    for (int i = 0; i < give_up->rows(); ++i) ended.push_back(give_up->Text(i, 0));
    for (const std::string& id : ended) {
      if (auto s = c.Exec("DELETE FROM mixmatch_samples WHERE job_id = $1", Params().Text(id));
          !s.ok()) {
        return s;
      }
    }
    auto next = c.Run(
        "SELECT id FROM mixmatch_jobs WHERE state = $1 ORDER BY seq LIMIT 1 "
        "FOR UPDATE SKIP LOCKED",
        Params().Int(pb::JOB_STATE_QUEUED));
    if (!next.ok()) return next.status();
    if (next->rows() == 0) return absl::OkStatus();
    const std::string id = next->Text(0, 0);
    if (auto s = c.Exec(
            "UPDATE mixmatch_jobs SET state = $1, attempts = attempts + 1, lease_owner = $2, "
            "lease_expires_ms = $3, started_ms = CASE WHEN started_ms = 0 THEN $4::bigint ELSE "
            "started_ms END WHERE id = $5",
            Params()
                .Int(pb::JOB_STATE_RUNNING)
                .Text(owner)
                .Int(now + absl::ToInt64Milliseconds(lease))
                .Int(now)
                .Text(id));
        !s.ok()) {
      return s;
    }
    auto job = GetJob(c, id, true, Visibility::All(), retention_ms);
    if (!job.ok()) return job.status();
    // Progress is what the samples table holds (the rows of earlier attempts are kept).
    auto count =
        c.Run("SELECT COUNT(*) FROM mixmatch_samples WHERE job_id = $1", Params().Text(id));
    if (!count.ok()) return count.status();
    ClaimedJob claimed;
    claimed.done = count->Int(0, 0);
    job->set_done_sequences(claimed.done);
    claimed.job = *std::move(job);
    out = std::move(claimed);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<bool> PgJobStore::AppendSamples(const std::string& id, const std::string& owner,
                                               absl::Duration lease, int64_t first_index,
                                               const std::vector<std::string>& samples) {
  bool cancel = false;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    if (auto s = CheckLease(c, id, owner); !s.ok()) return s;
    if (!samples.empty()) {
      // One statement for the batch: ($1, $2, $3), ($1, $4, $5), ...
      Params p;
      p.Text(id);
      std::string sql = "INSERT INTO mixmatch_samples(job_id, idx, sample) VALUES";
      for (size_t i = 0; i < samples.size(); ++i) {
        absl::StrAppend(&sql, i == 0 ? " " : ", ", "($1, $", 2 + 2 * i, "::bigint, $", 3 + 2 * i,
                        ")");
        p.Int(first_index + static_cast<int64_t>(i)).Bytes(samples[i]);
      }
      sql += " ON CONFLICT (job_id, idx) DO UPDATE SET sample = EXCLUDED.sample";
      if (auto s = c.Exec(sql.c_str(), p); !s.ok()) return s;
    }
    // The progress moves only when samples came (a heartbeat passes NULL).
    Params p;
    if (first_index >= 0) {
      p.Int(first_index + static_cast<int64_t>(samples.size()));
    } else {
      p.Null();
    }
    p.Int(NowMs() + absl::ToInt64Milliseconds(lease)).Text(id);
    auto r = c.Run(
        "UPDATE mixmatch_jobs SET done = COALESCE($1::bigint, done), lease_expires_ms = $2 "
        "WHERE id = $3 RETURNING cancel_requested",
        p);
    if (!r.ok()) return r.status();
    cancel = r->rows() > 0 && r->Bool(0, 0);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return cancel;
}

absl::Status PgJobStore::FinishJob(const std::string& id, const std::string& owner,
                                   pb::JobState state, const std::string& error) {
  return Transact([&](PgConnection& c) -> absl::Status {
    if (auto s = CheckLease(c, id, owner); !s.ok()) return s;
    if (state == pb::JOB_STATE_SUCCEEDED) {
      auto r = c.Run(
          "SELECT (SELECT COUNT(*) FROM mixmatch_samples WHERE job_id = $1), total "
          "FROM mixmatch_jobs WHERE id = $1",
          Params().Text(id));
      if (!r.ok()) return r.status();
      if (r->rows() == 0 || r->Int(0, 0) != r->Int(0, 1)) {
        return absl::FailedPreconditionError(
            absl::StrCat("job ", id, ": ", r->rows() ? r->Int(0, 0) : 0, " of ",
                         r->rows() ? r->Int(0, 1) : 0, " samples stored"));
      }
    } else if (auto s = c.Exec("DELETE FROM mixmatch_samples WHERE job_id = $1", Params().Text(id));
               !s.ok()) {
      return s;
    }
    return c.Exec(
        "UPDATE mixmatch_jobs SET state = $1, error = $2, finished_ms = $3, lease_owner = '', "
        "lease_expires_ms = 0, done = CASE WHEN $4::boolean THEN total ELSE done END WHERE id = $5",
        Params()
            .Int(state)
            .Text(error)
            .Int(NowMs())
            .Bool(state == pb::JOB_STATE_SUCCEEDED)
            .Text(id));
  });
}

absl::Status PgJobStore::Complete(const std::string& id, const std::string& owner) {
  return FinishJob(id, owner, pb::JOB_STATE_SUCCEEDED, "");
}

absl::Status PgJobStore::Fail(const std::string& id, const std::string& owner,
                              const std::string& error) {
  return FinishJob(id, owner, pb::JOB_STATE_FAILED, error);
}

absl::Status PgJobStore::FinishCancelled(const std::string& id, const std::string& owner) {
  return FinishJob(id, owner, pb::JOB_STATE_CANCELLED, "");
}

absl::Status PgJobStore::Release(const std::string& id, const std::string& owner) {
  return Transact([&](PgConnection& c) -> absl::Status {
    if (auto s = CheckLease(c, id, owner); !s.ok()) return s;
    return c.Exec(
        "UPDATE mixmatch_jobs SET state = $1, attempts = GREATEST(attempts - 1, 0), "
        "lease_owner = '', lease_expires_ms = 0 WHERE id = $2",
        Params().Int(pb::JOB_STATE_QUEUED).Text(id));
  });
}

absl::StatusOr<std::vector<pb::AugmentedSample>> PgJobStore::ReadSamples(const std::string& id,
                                                                         int64_t offset,
                                                                         int64_t limit) {
  std::vector<pb::AugmentedSample> out;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    out.clear();
    auto job = GetJob(c, id, false, Visibility::All(), 0);
    if (!job.ok()) return job.status();
    if (job->state() != pb::JOB_STATE_SUCCEEDED) {
      return absl::FailedPreconditionError(absl::StrCat(
          "id: job ", id, " is ", pb::JobState_Name(job->state()), ", results need SUCCEEDED"));
    }
    Params p;
    p.Text(id).Int(offset);
    if (limit <= 0) {
      p.Null();  // LIMIT NULL: all
    } else {
      p.Int(limit);
    }
    auto r = c.Run(
        "SELECT sample FROM mixmatch_samples WHERE job_id = $1 AND idx >= $2 ORDER BY idx "
        "LIMIT $3::bigint",
        p);
    if (!r.ok()) return r.status();
    out.resize(r->rows());
    for (int i = 0; i < r->rows(); ++i) {
      if (!out[i].ParseFromString(r->Bytes(i, 0))) {
        return absl::DataLossError(absl::StrCat("job ", id, ": a stored sample does not parse"));
      }
    }
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<int> PgJobStore::Purge() {
  int removed = 0;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    const int64_t cutoff = NowMs() - absl::ToInt64Milliseconds(options().retention);
    const std::string finished =
        absl::StrCat("state IN (", pb::JOB_STATE_SUCCEEDED, ", ", pb::JOB_STATE_FAILED, ", ",
                     pb::JOB_STATE_CANCELLED, ") AND finished_ms < $1");
    const std::string samples = absl::StrCat(
        "DELETE FROM mixmatch_samples WHERE job_id IN (SELECT id FROM mixmatch_jobs WHERE ",
        finished, ")");
    if (auto s = c.Exec(samples.c_str(), Params().Int(cutoff)); !s.ok()) return s;
    const std::string jobs = absl::StrCat("DELETE FROM mixmatch_jobs WHERE ", finished);
    auto r = c.Run(jobs.c_str(), Params().Int(cutoff));
    if (!r.ok()) return r.status();
    removed = static_cast<int>(r->changed());
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return removed;
}

absl::StatusOr<std::map<pb::JobState, int64_t>> PgJobStore::CountByState() {
  std::map<pb::JobState, int64_t> out;
  const absl::Status s = Transact([&](PgConnection& c) -> absl::Status {
    out.clear();
    for (int st = pb::JOB_STATE_QUEUED; st <= pb::JOB_STATE_CANCELLED; ++st) {
      out[static_cast<pb::JobState>(st)] = 0;
    }
    auto r = c.Run("SELECT state, COUNT(*) FROM mixmatch_jobs GROUP BY state");
    if (!r.ok()) return r.status();
    for (int i = 0; i < r->rows(); ++i) out[static_cast<pb::JobState>(r->Int(i, 0))] = r->Int(i, 1);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

}  // namespace mixmatch::server::jobs
