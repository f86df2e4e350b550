#!/usr/bin/env bash
# The ThreadSanitizer flavour: the server and client tests built with -fsanitize=thread
# (build/tsan), run against Debian's abseil rebuilt with TSan (scripts/tsan-absl.sh) so that
# absl::Mutex is seen. Any report fails the run (halt_on_error). Debian's gRPC, protobuf and
# civetweb are not instrumented: their own accesses are ignored (ignore_noninstrumented_modules)
# and tests/tsan.supp names the handovers inside them that TSan cannot see. Extra arguments go
# to both test binaries (e.g. --gtest_filter=ServerFixture.* or --gtest_repeat=3).
set -euo pipefail
cd "$(dirname "$0")/.."
export MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
bash scripts/tsan-absl.sh
bash scripts/build.sh tsan server_tests client_tests mixmatch-server mixmatch mixmatch-train
export LD_LIBRARY_PATH=$(pwd)/build/tsan-absl/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1 ignore_noninstrumented_modules=1 second_deadlock_stack=1 history_size=4 suppressions=$(pwd)/tests/tsan.supp}
status=0
for t in build/tsan/tests/server/server_tests build/tsan/tests/client/client_tests; do
  echo "== tsan: $t"
  "$t" "$@" || status=1
done
exit $status
