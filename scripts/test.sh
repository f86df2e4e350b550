#!/usr/bin/env bash
# Builds the optimised and the sanitizer flavour and runs every test in both.
# The SBU data set is read from $MIXMATCH_SBU_DIR (default: ../shared/data/sbu beside the
# checkout); tests that need it skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
export MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0
for flavour in release asan; do
  echo "== $flavour: build"
  bash scripts/build.sh "$flavour"
  echo "== $flavour: test"
  (cd "build/$flavour" && ctest --output-on-failure -j"$(nproc)" --timeout 600) || status=1
done
exit $status
