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

// A fresh empty directory under the system temp dir.
inline std::string TempDir(const std::string& name) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  ("mixmatch_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace mixmatch::testing

#define MIXMATCH_REQUIRE_SBU()                                                  \
  if (!::mixmatch::testing::HaveSbu())                                          \
  GTEST_SKIP() << "SBU data set not found at " << ::mixmatch::testing::SbuDir() \
               << " (set MIXMATCH_SBU_DIR; the data set comes from its authors, see README)"

#endif  // MIXMATCH_TESTS_DATA_TEST_PATHS_H_
