#!/usr/bin/env bash
# gRPC's own cost per frame in the server, without the model: bench/stream_echo (a Reaction
# service whose StreamReaction answers every frame at once) in each of the given
# configurations, driven by `mixmatch bench` as scripts/bench-server.sh drives mixmatch-server
# (N streams at 90 fps, the lean HTTP/2 load generator with a 250 us tick). One row per run:
# the configuration, end-to-end p99, the echo server's CPU microseconds per frame and cores
# used, its thread count. Alternates the configurations MIXMATCH_BENCH_REPS times.
#
#   scripts/bench-echo.sh ["STREAM_ECHO FLAGS" ...]
#   default configurations: "--api callback" (both of gRPC's callback threads),
#   "--api callback --callback-threads 1" (what mixmatch-server does on up to 4 cores) and
#   "--api async --cq-threads 1" (one completion-queue thread)
#
# Environment: MIXMATCH_BUILD_DIR (build/release), MIXMATCH_BENCH_STREAMS (256),
# MIXMATCH_BENCH_DURATION (6 s measured after 2 s warm-up), MIXMATCH_BENCH_REPS (2).
# Linux only (CPU time from /proc).
set -euo pipefail
cd "$(dirname "$0")/.."

build=${MIXMATCH_BUILD_DIR:-build/release}
streams=${MIXMATCH_BENCH_STREAMS:-256}
duration=${MIXMATCH_BENCH_DURATION:-6}
reps=${MIXMATCH_BENCH_REPS:-2}
echo_bin=$build/bench/stream_echo
client_bin=$build/client/mixmatch
for b in "$echo_bin" "$client_bin"; do
  [ -x "$b" ] || { echo "$b not found: build it (ninja -C $build stream_echo mixmatch)" >&2; exit 1; }
done
if [ $# -eq 0 ]; then
  set -- "--api callback" "--api callback --callback-threads 1" "--api async --cq-threads 1"
fi

work=$(mktemp -d "${TMPDIR:-/tmp}/mixmatch-echo.XXXXXX")
pid=""
cleanup() {
  [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

printf "%-44s %8s %9s %9s %8s\n" configuration p99_ms srv_us/f srv_cpu threads
for _ in $(seq 1 "$reps"); do
  for config in "$@"; do
    # shellcheck disable=SC2086
    "$echo_bin" $config >"$work/echo.log" 2>&1 &
    pid=$!
    port=""
    for _ in $(seq 1 100); do
      port=$(sed -n 's/^listening on 127.0.0.1:\([0-9]*\)$/\1/p' "$work/echo.log")
      [ -n "$port" ] && break
      kill -0 "$pid" 2>/dev/null || { cat "$work/echo.log" >&2; exit 1; }
      sleep 0.1
    done
    [ -n "$port" ] || { echo "stream_echo $config did not start" >&2; exit 1; }
    cpu0=$(awk '{ print $14 + $15 }' "/proc/$pid/stat")
    t0=$(date +%s.%N)
    json=$("$client_bin" --server "127.0.0.1:$port" --json bench --streams "$streams" --fps 90 \
      --duration "$duration" --warmup 2 --engine http2 --pace-tick 250us 2>"$work/bench.err") || true
    t1=$(date +%s.%N)
    cpu1=$(awk '{ print $14 + $15 }' "/proc/$pid/stat")
    threads=$(ls "/proc/$pid/task" | wc -l)
    kill "$pid"
    wait "$pid" 2>/dev/null || true
    pid=""
    sent=$(sed -n 's/.*"frames_sent":\([0-9]*\).*/\1/p' <<<"$json")
    p99=$(grep -o '"latency_ms":{[^}]*}' <<<"$json" | sed -n 's/.*"p99":\([0-9.]*\).*/\1/p')
    if [ -z "$sent" ] || [ "$sent" -eq 0 ]; then
      echo "bench against stream_echo $config failed:" >&2
      cat "$work/bench.err" >&2
      continue
    fi
    awk -v c="$config" -v p="$p99" -v a="$cpu0" -v b="$cpu1" -v t="$(getconf CLK_TCK)" -v f="$sent" \
      -v w0="$t0" -v w1="$t1" -v n="$threads" \
      'BEGIN { printf "%-44s %8.2f %9.1f %9.2f %8d\n", c, p, (b - a) / t * 1e6 / f, (b - a) / t / (w1 - w0), n }'
  done
done
