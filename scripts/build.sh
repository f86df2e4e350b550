#!/usr/bin/env bash
# Configures and builds one flavour of mixmatch.
#   scripts/build.sh release   -> build/release   (optimised)
#   scripts/build.sh asan      -> build/asan      (AddressSanitizer + UndefinedBehaviorSanitizer)
#   scripts/build.sh tsan      -> build/tsan      (ThreadSanitizer; see scripts/tsan.sh)
# Further arguments name the targets to build (default: all).
set -euo pipefail
cd "$(dirname "$0")/.."
flavour=${1:-release}
shift || true
case "$flavour" in
  release) args=(-DCMAKE_BUILD_TYPE=Release) ;;
  asan) args=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DMIXMATCH_SANITIZE=ON -DMIXMATCH_BUILD_BENCH=OFF) ;;
  tsan) args=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DMIXMATCH_TSAN=ON -DMIXMATCH_BUILD_BENCH=OFF) ;;
  *) echo "usage: $0 release|asan|tsan [TARGET...]" >&2; exit 2 ;;
esac
# ccache: hash paths relative to the checkout, so another clone (CI's) reuses the cache.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$(pwd)}
export CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
dir=build/$flavour
cmake -S . -B "$dir" -G Ninja "${args[@]}" ${MIXMATCH_CMAKE_ARGS:-} >/dev/null
ninja -C "$dir" -j"$(nproc)" "$@"
