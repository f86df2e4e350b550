#!/usr/bin/env bash
# Server load benchmark: mixmatch-server with the models of models/ (the shipped
# models/sbu-online, its newest version the default) on a free loopback port, then
# `mixmatch bench` at a sweep of concurrent stream counts, each stream pacing leader frames in
# real time (like a fleet of VR clients that connected at different times: `mixmatch bench`
# starts the streams over one second, its default --stagger 1s;
# MIXMATCH_BENCH_ARGS="--engine http2 --pace-tick 250us --stagger 0" runs them in lockstep,
# every session's model step due in the same frame).
# Prints one row per stream count: end-to-end latency p50/p95/p99/max (frame due -> answer
# read), the p99s inside the server and of the load generator's pacing lag, frames
# sent/received/dropped (dropped = dropped by the server + never answered),
# the achieved rate, and the server's own batched-step latency and batch size over that run,
# from the deltas of its /metrics histograms (mixmatch_step_duration_seconds,
# mixmatch_step_batch_size; percentiles interpolated within the histogram buckets).
# A row passes when p99 < MIXMATCH_BENCH_P99_MS (default 11 ms), nothing was dropped and no
# stream failed; the last line names the largest passing stream count.
#
# Client and server share the machine: the numbers are for that setup, not for a dedicated
# server; the srv_cpu and cli_cpu columns show how many cores each side used. Before each row,
# while the server is idle, bench/host_check (when built) spins a thread on every CPU for
# 0.5 s: host% is the share of that time the threads were not running (stalls over 20 us; on
# a virtual machine mostly the host's doing), stall/s how many stalls a second. Rows taken
# while the host was busy show there (on the development VM 1-2% and 400-800 stalls/s quiet,
# 3-5% and ~1200/s busy; server/README.md, Performance). To leave the
# server as much of the machine as a fleet of remote clients would, the load generator speaks
# gRPC's protocol through its lean HTTP/2 engine and wakes every 250 us to write the frames
# due and read the answers that came (`--engine http2 --pace-tick 250us`; both delays are
# charged to the latencies, which count from each frame's due time). MIXMATCH_BENCH_ARGS=""
# runs it on gRPC's C++ async API with a wake-up per frame instead. Only bash, curl,
# awk and sed besides the two binaries (Linux: the server's CPU time is read from /proc).
#
# Environment: MIXMATCH_BUILD_DIR (default build/release), MIXMATCH_BENCH_STREAMS (default
# "32 64 128 256 384 512"), MIXMATCH_BENCH_FPS (90), MIXMATCH_BENCH_DURATION (10, seconds
# measured per row), MIXMATCH_BENCH_WARMUP (2), MIXMATCH_BENCH_P99_MS (11),
# MIXMATCH_BENCH_MODELS (models), MIXMATCH_SERVER_ARGS (extra mixmatch-server flags, e.g.
# "--step-priority realtime"), MIXMATCH_BENCH_ARGS (`mixmatch bench` flags; default
# "--engine http2 --pace-tick 250us", or none with MIXMATCH_BENCH_UNIX=1; e.g. "--engine grpc
# --connections 32"), MIXMATCH_BENCH_OUT (a file for the raw JSON lines; default: none),
# MIXMATCH_BENCH_UNIX (1: the load generator connects over a Unix-domain socket, the server's
# --unix-socket, instead of loopback TCP, with the gRPC engine; default 0),
# MIXMATCH_BENCH_SERVER_CPUS / MIXMATCH_BENCH_CLIENT_CPUS (taskset CPU lists, e.g. "0" and
# "1": pin each side to its own cores, to see what the server holds on the cores it is given;
# default: no pinning), MIXMATCH_BENCH_ROWS (a file to append "SETTING STREAMS P99 SRV_P99
# HOST_PERCENT" rows to, SETTING being MIXMATCH_BENCH_SETTING, default "default"; plot
# repeated sweeps of several settings, medians per point, with
# `awk -f scripts/lib/plot-bench.awk ROWS > x.svg`).
set -euo pipefail
cd "$(dirname "$0")/.."

build=${MIXMATCH_BUILD_DIR:-build/release}
counts=${MIXMATCH_BENCH_STREAMS:-32 64 128 256 384 512}
fps=${MIXMATCH_BENCH_FPS:-90}
duration=${MIXMATCH_BENCH_DURATION:-10}
warmup=${MIXMATCH_BENCH_WARMUP:-2}
budget_ms=${MIXMATCH_BENCH_P99_MS:-11}
default_bench_args="--engine http2 --pace-tick 250us"
[ "${MIXMATCH_BENCH_UNIX:-0}" = 1 ] && default_bench_args=""  # the HTTP/2 engine speaks TCP only
bench_args=${MIXMATCH_BENCH_ARGS-$default_bench_args}
models=${MIXMATCH_BENCH_MODELS:-models}
server_bin=$build/server/mixmatch-server
client_bin=$build/client/mixmatch
host_bin=$build/bench/host_check  # optional (MIXMATCH_BUILD_BENCH)
server_pin=() client_pin=()
[ -n "${MIXMATCH_BENCH_SERVER_CPUS:-}" ] && server_pin=(taskset -c "$MIXMATCH_BENCH_SERVER_CPUS")
[ -n "${MIXMATCH_BENCH_CLIENT_CPUS:-}" ] && client_pin=(taskset -c "$MIXMATCH_BENCH_CLIENT_CPUS")
for b in "$server_bin" "$client_bin"; do
  if [ ! -x "$b" ]; then
    echo "$b not found: build it (ninja -C $build mixmatch-server mixmatch)" >&2
    exit 1
  fi
done

# shellcheck source=scripts/lib/server.sh
. scripts/lib/server.sh
mm_workdir mixmatch-bench
# shellcheck disable=SC2086
# MIXMATCH_BENCH_UNIX=1: the load generator connects over a Unix-domain socket instead of TCP.
sock="" unix_args=()
if [ "${MIXMATCH_BENCH_UNIX:-0}" = 1 ]; then
  sock=$work/mixmatch.sock
  unix_args=(--unix-socket "$sock")
fi
mm_start_server "$client_bin" "${server_pin[@]}" "$server_bin" "${unix_args[@]}" --metrics-host 127.0.0.1 \
  --metrics-port 0 --models "$models" ${MIXMATCH_SERVER_ARGS:-}
[ -n "$metrics" ] || { echo "mixmatch-server logged no metrics URL" >&2; exit 1; }

# A number from compact JSON: json_num JSON KEY (top-level keys are unique in the bench output).
json_num() { sed -n "s/.*[{,]\"$2\":\([-0-9.eE+]*\).*/\1/p" <<<"$1"; }
# A latency sub-object: json_obj JSON KEY.
json_obj() { sed -n "s/.*[{,]\"$2\":{\([^}]*\)}.*/{\1}/p" <<<"$1"; }

# Histogram delta between two /metrics scrapes: "count mean p50 p99" of family $3.
hist_delta() {
  awk -v fam="$3" '
    function le_of(line,   s) { s = line; sub(/.*le="/, "", s); sub(/".*/, "", s); return s }
    FNR == 1 { file++ }
    $1 ~ "^" fam "_bucket" { v = $NF; le = le_of($1); if (file == 1) b0[le] = v; else { b1[le] = v; order[++n] = le } }
    $1 ~ "^" fam "_sum" { if (file == 1) s0 = $NF; else s1 = $NF }
    $1 ~ "^" fam "_count" { if (file == 1) c0 = $NF; else c1 = $NF }
    END {
      c = c1 - c0
      if (c <= 0) { print "0 0 0 0"; exit }
      mean = (s1 - s0) / c
      split("0.5 0.99", qs, " ")
      out = ""
      for (qi = 1; qi <= 2; qi++) {
        target = qs[qi] * c; prev_le = 0; prev_cum = 0; val = ""
        for (i = 1; i <= n; i++) {
          le = order[i]; cum = b1[le] - b0[le]
          if (cum >= target) {
            if (le == "+Inf") { val = prev_le } else if (cum == prev_cum) { val = le + 0 }
            else { val = prev_le + (le - prev_le) * (target - prev_cum) / (cum - prev_cum) }
            break
          }
          if (le != "+Inf") { prev_le = le + 0 }; prev_cum = cum
        }
        out = out " " val
      }
      printf "%d %.6g%s\n", c, mean, out
    }' "$1" "$2"
}

target=127.0.0.1:$port
[ -n "$sock" ] && target=unix:$sock
echo "== mixmatch-server on $target (models: $models; extra flags: ${MIXMATCH_SERVER_ARGS:-none})"
echo "== load generator: mixmatch bench ${bench_args:-(its defaults)}"
echo "== CPUs: server ${MIXMATCH_BENCH_SERVER_CPUS:-any}, client ${MIXMATCH_BENCH_CLIENT_CPUS:-any} of $(nproc)"
echo "== $fps fps per stream, ${duration}s measured after ${warmup}s warm-up; pass: p99 < ${budget_ms} ms, no drops"
echo "   end-to-end latency in ms; step = one batched model step (server /metrics); batch = sessions per step"
echo "   cpu = cores used during the run (user + sys over wall time) by the server and by the client;"
echo "   us/f = their CPU microseconds per leader frame sent (the cost of a frame's round trip)"
echo "   srv_p99 = p99 of the latency inside the server (leader frame read -> answer queued)"
echo "   lag_p99 = p99 of the load generator's pacing lag (frame due -> its write started)"
echo "   host% / stall/s = CPU time lost to stalls of a spinning thread just before the row (host_check)"
printf "%7s %7s %7s %7s %8s %8s %8s %9s %9s %7s %9s %9s %9s %9s %6s %7s %7s %8s %8s %5s %7s %s\n" \
  streams p50 p95 p99 max srv_p99 lag_p99 sent received dropped fps/strm step_mean step_p50 step_p99 \
  batch srv_cpu cli_cpu srv_us/f cli_us/f host% stall/s pass
# CPU microseconds per frame: per_frame CPU_SECONDS FRAMES.
per_frame() { awk -v c="$1" -v f="$2" 'BEGIN { printf "%.1f", (f > 0 ? c * 1e6 / f : 0) }'; }
best=0
for n in $counts; do
  host_pct=- host_stalls=-
  if [ -x "$host_bin" ]; then
    read -r host_pct host_stalls _ < <("$host_bin" --seconds 0.5 2>/dev/null || echo "- -")
  fi
  curl -sf "$metrics" >"$work/m0" || { echo "cannot read $metrics" >&2; exit 1; }
  srv0=$(awk '{ print $14 + $15 }' "/proc/$server_pid/stat")
  set +e
  TIMEFORMAT='%U %S %R'
  # shellcheck disable=SC2086
  { time "${client_pin[@]}" "$client_bin" --server "$target" --json bench --streams "$n" --fps "$fps" \
    --duration "$duration" --warmup "$warmup" $bench_args >"$work/bench.json" \
    2>"$work/bench.err"; } 2>"$work/time"
  rc=$?
  set -e
  srv1=$(awk '{ print $14 + $15 }' "/proc/$server_pid/stat")
  json=$(cat "$work/bench.json")
  read -r cu cs wall <"$work/time"
  cli_cpu=$(awk -v u="$cu" -v s="$cs" -v w="$wall" 'BEGIN { printf "%.2f", (u + s) / w }')
  srv_cpu=$(awk -v a="$srv0" -v b="$srv1" -v t="$(getconf CLK_TCK)" -v w="$wall" \
    'BEGIN { printf "%.2f", (b - a) / t / w }')
  srv_sec=$(awk -v a="$srv0" -v b="$srv1" -v t="$(getconf CLK_TCK)" 'BEGIN { print (b - a) / t }')
  curl -sf "$metrics" >"$work/m1" || { echo "cannot read $metrics" >&2; exit 1; }
  if [ -z "$json" ]; then
    echo "bench with $n streams failed (exit $rc):" >&2
    cat "$work/bench.err" >&2
    continue
  fi
  [ -n "${MIXMATCH_BENCH_OUT:-}" ] && echo "$json" >>"$MIXMATCH_BENCH_OUT"
  lat=$(json_obj "$json" latency_ms)
  p50=$(json_num "$lat" p50) p95=$(json_num "$lat" p95) p99=$(json_num "$lat" p99)
  max=$(json_num "$lat" max)
  srv_p99=$(json_num "$(json_obj "$json" server_latency_ms)" p99)
  lag_p99=$(json_num "$(json_obj "$json" send_lag_ms)" p99)
  sent=$(json_num "$json" frames_sent) recv=$(json_num "$json" frames_received)
  dropped=$(($(json_num "$json" frames_dropped) + $(json_num "$json" frames_unanswered)))
  failed=$(json_num "$json" streams_failed)
  rate=$(json_num "$json" achieved_fps_per_stream)
  read -r _ step_mean step_p50 step_p99 < <(hist_delta "$work/m0" "$work/m1" mixmatch_step_duration_seconds)
  read -r _ batch_mean _ _ < <(hist_delta "$work/m0" "$work/m1" mixmatch_step_batch_size)
  pass=$(awk -v p="$p99" -v b="$budget_ms" -v d="$dropped" -v f="$failed" \
    'BEGIN { print (p < b && d == 0 && f == 0) ? "yes" : "no" }')
  [ "$pass" = yes ] && [ "$n" -gt "$best" ] && best=$n
  if [ -n "${MIXMATCH_BENCH_ROWS:-}" ]; then
    setting=${MIXMATCH_BENCH_SETTING:-default}
    echo "${setting// /_} $n $p99 $srv_p99 $host_pct" >>"$MIXMATCH_BENCH_ROWS"
  fi
  printf "%7d %7.2f %7.2f %7.2f %8.2f %8.2f %8.2f %9d %9d %7d %9.2f %9.3f %9.3f %9.3f %6.1f %7s %7s %8s %8s %5s %7s %s\n" \
    "$n" "$p50" "$p95" "$p99" "$max" "$srv_p99" "$lag_p99" "$sent" "$recv" "$dropped" "$rate" \
    "$(awk -v x="$step_mean" 'BEGIN{print x*1e3}')" "$(awk -v x="$step_p50" 'BEGIN{print x*1e3}')" \
    "$(awk -v x="$step_p99" 'BEGIN{print x*1e3}')" "$batch_mean" "$srv_cpu" "$cli_cpu" \
    "$(per_frame "$srv_sec" "$sent")" "$(per_frame "$(awk -v u="$cu" -v s="$cs" 'BEGIN { print u + s }')" "$sent")" \
    "$host_pct" "$host_stalls" "$pass"
  if [ "$failed" -gt 0 ]; then
    echo "        ($failed streams failed: $(sed -n 's/.*"first_error":"\([^"]*\)".*/\1/p' <<<"$json"))"
  fi
done
echo "== largest passing stream count: $best (p99 < ${budget_ms} ms, no dropped frames)"
