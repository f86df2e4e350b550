#include "tests/server/test_postgres.h"

#include <libpq-fe.h>
#include <pwd.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"

namespace mixmatch::testing {
namespace {

std::string FindBin() {
  if (const char* b = std::getenv("MIXMATCH_PG_BIN"); b != nullptr && *b != '\0') return b;
  std::string best;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/usr/lib/postgresql", ec)) {
    const std::string bin = e.path().string() + "/bin";
    if (std::filesystem::exists(bin + "/initdb") && bin > best) best = bin;
  }
  return best;
}

int FreePortGuess() {
  // The socket is a file in our own folder, so the port only names it: any number works, but
  // a distinct one per process keeps the lock file names apart in the logs.
  return 20000 + static_cast<int>(getpid() % 20000);
}

}  // namespace

TestPostgres* TestPostgres::Shared(std::string* why) {
  static absl::Mutex mu;
  static TestPostgres* shared = nullptr;
  static std::string* failure = nullptr;
  absl::MutexLock lock(&mu);
  if (shared == nullptr && failure == nullptr) {
    auto pg = Start();
    if (pg.ok()) {
      shared = pg->release();  // stopped by the atexit below
      std::atexit([] { delete shared; });
    } else {
      failure = new std::string(pg.status().ToString());
    }
  }
  if (shared == nullptr) *why = *failure;
  return shared;
}

absl::StatusOr<std::unique_ptr<TestPostgres>> TestPostgres::Start() {
  std::unique_ptr<TestPostgres> pg(new TestPostgres());
  pg->bin_ = FindBin();
  if (pg->bin_.empty()) {
    return absl::NotFoundError(
        "no initdb in /usr/lib/postgresql/*/bin (apt-get install postgresql) or MIXMATCH_PG_BIN");
  }
  char tmpl[] = "/tmp/mixmatch-pg.XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return absl::InternalError("mkdtemp failed");
  pg->dir_ = tmpl;
  pg->port_ = FreePortGuess();
  if (geteuid() == 0) {
    const passwd* pw = getpwnam("postgres");
    if (pw == nullptr) return absl::NotFoundError("running as root and there is no user postgres");
    pg->user_ = "postgres";
    if (chown(pg->dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0) {
      return absl::InternalError("chown of the data folder failed");
    }
  } else {
    const passwd* pw = getpwuid(geteuid());
    pg->user_ = pw != nullptr ? pw->pw_name : "postgres";
  }
  if (auto s = pg->Run(absl::StrCat("'", pg->bin_, "/initdb' -D '", pg->dir_,
                                    "/data' -A trust -U '", pg->user_, "' --no-sync -E UTF8"));
      !s.ok()) {
    return s;
  }
  if (auto s = pg->Restart(); !s.ok()) return s;
  return pg;
}

TestPostgres::~TestPostgres() {
  if (!dir_.empty()) {
    (void)Run(absl::StrCat("'", bin_, "/pg_ctl' -D '", dir_, "/data' stop -m immediate -w"));
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
}

absl::Status TestPostgres::Run(const std::string& command) const {
  std::string cmd = command;
  if (geteuid() == 0) cmd = absl::StrCat("runuser -u ", user_, " -- ", command);
  cmd = absl::StrCat("cd / && ", cmd, " >>'", dir_, "/log' 2>&1");
  if (std::system(cmd.c_str()) != 0) {
    std::ifstream in(dir_ + "/log");
    std::string log((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (log.size() > 2000) log = log.substr(log.size() - 2000);
    return absl::InternalError(absl::StrCat("failed: ", command, "\n", log));
  }
  return absl::OkStatus();
}

absl::Status TestPostgres::Stop() {
  return Run(absl::StrCat("'", bin_, "/pg_ctl' -D '", dir_, "/data' stop -m fast -w"));
}

absl::Status TestPostgres::Restart() {
  // Listen on the Unix socket in our folder only; fsync off (a test database).
  return Run(absl::StrCat("'", bin_, "/pg_ctl' -D '", dir_, "/data' -l '", dir_,
                          "/server.log' -w -t 60 -o \"-k ", dir_, " -c listen_addresses='' -p ",
                          port_, " -c fsync=off -c max_connections=200\" start"));
}

std::string TestPostgres::Url(const std::string& db) const {
  return absl::StrCat("postgresql:///", db, "?host=", dir_, "&port=", port_, "&user=", user_);
}

absl::StatusOr<std::string> TestPostgres::CreateDatabase(const std::string& name) {
  PGconn* c = PQconnectdb(Url("postgres").c_str());
  if (PQstatus(c) != CONNECTION_OK) {
    const std::string why = PQerrorMessage(c);
    PQfinish(c);
    return absl::UnavailableError(why);
  }
  PQsetNoticeProcessor(
      c, [](void*, const char*) {}, nullptr);  // "does not exist, skipping"
  for (const std::string& sql : {absl::StrCat("DROP DATABASE IF EXISTS \"", name, "\""),
                                 absl::StrCat("CREATE DATABASE \"", name, "\"")}) {
    PGresult* r = PQexec(c, sql.c_str());
    const bool ok = PQresultStatus(r) == PGRES_COMMAND_OK;
    const std::string why = PQresultErrorMessage(r);
    PQclear(r);
    if (!ok) {
      PQfinish(c);
      return absl::InternalError(absl::StrCat(sql, ": ", why));
    }
  }
  PQfinish(c);
  return Url(name);
}

}  // namespace mixmatch::testing
