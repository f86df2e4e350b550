// Where tests find the real SBU data (outside the repository).
#ifndef MIXMATCH_TESTS_DATA_TEST_PATHS_H_
#define MIXMATCH_TESTS_DATA_TEST_PATHS_H_

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace mixmatch::testing {

// $MIXMATCH_SBU_DIR, else the path configured at build time.
inline std::string SbuDir() {
  const char* env = std::getenv("MIXMATCH_SBU_DIR");
  return env != nullptr && *env != '\0' ? env : MIXMATCH_SBU_DIR;
}

inline bool HaveSbu() { return std::filesystem::is_directory(SbuDir() + "/s01s02"); }

// Where the data set must be there, so that a test needing it cannot pass by being skipped:
// under CI ($CI = "true", as CI systems set it) or with MIXMATCH_REQUIRE_SBU=1 (.ci/run).
inline bool SbuRequired() {
  const char* ci = std::getenv("CI");
  const char* req = std::getenv("MIXMATCH_REQUIRE_SBU");
  return (ci != nullptr && std::string(ci) == "true") ||
         (req != nullptr && std::string(req) == "1");
}

// A fresh empty directory under the system temp dir.
inline std::string TempDir(const std::string& name) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  ("mixmatch_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace mixmatch::testing

// Skips a test that needs the SBU data set when it is absent; fails it instead where the data
// is required (SbuRequired).
#define MIXMATCH_REQUIRE_SBU()                                                             \
  do {                                                                                     \
    if (!::mixmatch::testing::HaveSbu()) {                                                 \
      if (::mixmatch::testing::SbuRequired()) {                                            \
        FAIL() << "SBU data set not found at " << ::mixmatch::testing::SbuDir()            \
               << ", and it is required here ($CI or $MIXMATCH_REQUIRE_SBU)";              \
      } else {                                                                             \
        GTEST_SKIP()                                                                       \
            << "SBU data set not found at " << ::mixmatch::testing::SbuDir()               \
            << " (set MIXMATCH_SBU_DIR; the data set comes from its authors, see README)"; \
      }                                                                                    \
    }                                                                                      \
  } while (0)

#endif  // MIXMATCH_TESTS_DATA_TEST_PATHS_H_
