// MIXMATCH_REQUIRE_SBU: a test that needs the SBU data set fails, instead of skipping, where
// the data must be there (CI), so that a run without the data cannot look green.
#include "tests/data/test_paths.h"

#include <cstdlib>
#include <optional>
#include <string>

#include "gtest/gtest-spi.h"
#include "gtest/gtest.h"

namespace mixmatch::testing {
namespace {

void NeedsSbu() { MIXMATCH_REQUIRE_SBU(); }

// Sets an environment variable for the scope, restoring the old value after.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name); old != nullptr) old_ = old;
    setenv(name, value, 1);
  }
  ~ScopedEnv() {
    if (old_) {
      setenv(name_, old_->c_str(), 1);
    } else {
      unsetenv(name_);
    }
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

TEST(TestPaths, MissingSbuFailsWhereItIsRequired) {
  const ScopedEnv dir("MIXMATCH_SBU_DIR", "/nonexistent/sbu");
  ASSERT_FALSE(HaveSbu());
  {
    const ScopedEnv require("MIXMATCH_REQUIRE_SBU", "1");
    EXPECT_FATAL_FAILURE(NeedsSbu(), "required here");
  }
  {
    const ScopedEnv ci("CI", "true");
    const ScopedEnv require("MIXMATCH_REQUIRE_SBU", "0");
    EXPECT_FATAL_FAILURE(NeedsSbu(), "required here");
  }
  const ScopedEnv ci("CI", "false");
  const ScopedEnv require("MIXMATCH_REQUIRE_SBU", "0");
  EXPECT_FALSE(SbuRequired());
}

}  // namespace
}  // namespace mixmatch::testing
