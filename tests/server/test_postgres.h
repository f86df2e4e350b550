// A throwaway PostgreSQL server for tests: initdb into a temporary folder, pg_ctl start
// listening on a Unix socket in that folder only (no TCP), stopped and removed at destruction.
// PostgreSQL refuses to run as root, so as root the server runs as the user "postgres" that
// Debian's package creates (runuser), owning the folder.
//
// Found through MIXMATCH_PG_BIN, else the newest /usr/lib/postgresql/*/bin with initdb.
// Tests call MIXMATCH_REQUIRE_POSTGRES(pg) to skip without PostgreSQL, or fail where it is
// required: where the SBU data is (SbuRequired: $CI = "true" or MIXMATCH_REQUIRE_SBU=1).
#ifndef MIXMATCH_TESTS_SERVER_TEST_POSTGRES_H_
#define MIXMATCH_TESTS_SERVER_TEST_POSTGRES_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tests/data/test_paths.h"

namespace mixmatch::testing {

class TestPostgres {
 public:
  // The server shared by the tests of this process, started at the first call (nullptr with
  // *why set when PostgreSQL is not installed or does not start).
  static TestPostgres* Shared(std::string* why);
  static absl::StatusOr<std::unique_ptr<TestPostgres>> Start();
  ~TestPostgres();

  // A new empty database; its URL (postgresql:///NAME?host=SOCKET_DIR&port=PORT&user=...).
  absl::StatusOr<std::string> CreateDatabase(const std::string& name);
  std::string Url(const std::string& db) const;
  // pg_ctl stop -m fast (connections end) and start again on the same folder and port.
  absl::Status Stop();
  absl::Status Restart();

 private:
  TestPostgres() = default;
  absl::Status Run(const std::string& command) const;  // as the server's user; logs to log_

  std::string bin_, dir_, user_;
  int port_ = 0;
};

}  // namespace mixmatch::testing

#define MIXMATCH_REQUIRE_POSTGRES(pg)                                                           \
  std::string pg##_why;                                                                         \
  ::mixmatch::testing::TestPostgres* pg = ::mixmatch::testing::TestPostgres::Shared(&pg##_why); \
  do {                                                                                          \
    if (pg == nullptr) {                                                                        \
      if (::mixmatch::testing::SbuRequired()) {                                                 \
        FAIL() << "PostgreSQL is required here ($CI or $MIXMATCH_REQUIRE_SBU): " << pg##_why;   \
      } else {                                                                                  \
        GTEST_SKIP() << "no PostgreSQL: " << pg##_why;                                          \
      }                                                                                         \
    }                                                                                           \
  } while (0)

#endif  // MIXMATCH_TESTS_SERVER_TEST_POSTGRES_H_
