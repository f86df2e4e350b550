#!/usr/bin/env bash
# Builds the optimised and the sanitizer flavour and runs every test in both.
# The SBU data set is read from $MIXMATCH_SBU_DIR (default: ../shared/data/sbu beside the
# checkout); tests that need it skip with a message when it is absent.
#
# A test that fails is run once more (ctest --repeat until-pass:2): it fails the script only if
# it fails twice. Every failed attempt, passed on the retry or not, is listed at the end with
# the last lines of its output, so that a log's tail says what failed and a flaky test shows.
set -euo pipefail
cd "$(dirname "$0")/.."
export MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
attempts=${MIXMATCH_TEST_ATTEMPTS:-2}
status=0
for flavour in release asan; do
  echo "== $flavour: build"
  bash scripts/build.sh "$flavour"
  echo "== $flavour: test"
  (cd "build/$flavour" &&
    ctest --output-on-failure -j"$(nproc)" --timeout 600 --repeat until-pass:"$attempts") ||
    status=1
done
# ctest's LastTest.log holds every attempt's output; a block ends with "Test Passed." or
# "Test Failed." (a timeout or a crash too).
for flavour in release asan; do
  log=build/$flavour/Testing/Temporary/LastTest.log
  [ -f "$log" ] || continue
  awk -v flavour="$flavour" '
    /^[0-9]+\/[0-9]+ Test: / { name = $0; sub(/^[0-9]+\/[0-9]+ Test: /, "", name); n = 0; next }
    { lines[++n] = $0 }
    /^Test Failed/ {
      printf "== %s: FAILED attempt of %s (its last 40 lines)\n", flavour, name
      for (i = (n > 40 ? n - 39 : 1); i <= n; ++i) print lines[i]
      failed[name] = 1
    }
    END { for (t in failed) printf "== %s: failed at least once: %s\n", flavour, t }' "$log"
done
exit $status
