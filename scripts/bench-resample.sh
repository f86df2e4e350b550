#!/usr/bin/env bash
# A 90 fps client against the 15 fps model, per resampling mode: mixmatch-server with the
# models of models/ on a free loopback port, then `mixmatch stream --fps 90 --realtime` of SBU
# leader sequences once per mode (forecast, the default; interpolate; extrapolate). Prints per
# mode the end-to-end latency p50 / p99 / max (frame written -> answer read) over all the
# sequences' frames and the smoothness of what came back: the p99 and max of the per-frame
# largest joint jump and bone-length change, beside the real followers resampled to 90 fps the
# same way. Concurrent streams: scripts/bench-server.sh (MIXMATCH_BENCH_STREAMS="1 64 256").
#
# Environment: MIXMATCH_BUILD_DIR (default build/release), MIXMATCH_SBU_DIR (default
# ../shared/data/sbu), MIXMATCH_BENCH_MODEL (default sbu-online), MIXMATCH_BENCH_VERSION
# (default: the model's default version),
# MIXMATCH_BENCH_SEQUENCES (default: six sequences, one per class, validation subject 1),
# MIXMATCH_BENCH_MODES (default "forecast interpolate extrapolate"), MIXMATCH_SERVER_ARGS
# (extra mixmatch-server flags, e.g. "--forecast-gain 0").
set -euo pipefail
cd "$(dirname "$0")/.."

build=${MIXMATCH_BUILD_DIR:-build/release}
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
model=${MIXMATCH_BENCH_MODEL:-sbu-online}
version_args=()
[ -n "${MIXMATCH_BENCH_VERSION:-}" ] && version_args=(--version "$MIXMATCH_BENCH_VERSION")
sequences=${MIXMATCH_BENCH_SEQUENCES:-s01s02/03/001 s01s02/04/001 s01s02/05/001 s01s02/06/001 s01s02/07/001 s01s02/08/001}
server_bin=$build/server/mixmatch-server
client_bin=$build/client/mixmatch
train_bin=$build/tools/mixmatch-train
for b in "$server_bin" "$client_bin" "$train_bin"; do
  [ -x "$b" ] || { echo "$b not found: build it (ninja -C $build)" >&2; exit 1; }
done

. scripts/lib/server.sh
mm_workdir mixmatch-resample
for s in $sequences; do
  "$train_bin" data export --sbu "$sbu" --id "$s" --format json --units metres \
    --out "$work/$(echo "$s" | tr / _).json"
done
# shellcheck disable=SC2086
mm_start_server "$client_bin" "$server_bin" --metrics-port -1 --models models ${MIXMATCH_SERVER_ARGS:-}
echo "== mixmatch-server on 127.0.0.1:$port (extra flags: ${MIXMATCH_SERVER_ARGS:-none}); model $model ${MIXMATCH_BENCH_VERSION:-(default version)};" \
  "$(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== per mode: stream --fps 90 --realtime of: $sequences"
printf "%-12s %8s %8s %8s %10s %10s %10s %10s %12s %12s\n" mode p50_ms p99_ms max_ms \
  jump_p99 jump_max bone_p99 bone_max real_jump_p99 real_bone_p99
for mode in ${MIXMATCH_BENCH_MODES:-forecast interpolate extrapolate}; do
  : >"$work/$mode.lat"
  : >"$work/$mode.sm"
  for s in $sequences; do
    f=$work/$(echo "$s" | tr / _).json
    "$client_bin" --server "127.0.0.1:$port" --json stream --in "$f" --model "$model" "${version_args[@]}" \
      --label-vector "$(case "$s" in */03/*) echo 1,0,0,0,0,0;; */04/*) echo 0,1,0,0,0,0;;
        */05/*) echo 0,0,1,0,0,0;; */06/*) echo 0,0,0,1,0,0;; */07/*) echo 0,0,0,0,1,0;;
        *) echo 0,0,0,0,0,1;; esac)" --fps 90 --realtime --resample "$mode" >"$work/out.json"
    sed -n 's/.*[{,]"latency_ms":{\([^}]*\)}.*/\1/p' "$work/out.json" >>"$work/$mode.lat"
    sed -n 's/.*"smoothness":{\([^}]*\)}.*/\1/p' "$work/out.json" >>"$work/$mode.sm"
  done
  # Latency: the worst p50 / p99 / max over the sequences; smoothness: the largest per sequence.
  awk -v mode="$mode" -v sm="$work/$mode.sm" '
    function num(s, k,   r) { r = s; if (!sub(".*\"" k "\":", "", r)) return 0; sub(/[,}].*/, "", r); return r + 0 }
    { if (num($0, "p50") > p50) p50 = num($0, "p50"); if (num($0, "p99") > p99) p99 = num($0, "p99")
      if (num($0, "max") > mx) mx = num($0, "max") }
    END {
      while ((getline l < sm) > 0) {
        if (num(l, "joint_jump_p99_m") > jp) jp = num(l, "joint_jump_p99_m")
        if (num(l, "joint_jump_max_m") > jm) jm = num(l, "joint_jump_max_m")
        if (num(l, "bone_change_p99_m") > bp) bp = num(l, "bone_change_p99_m")
        if (num(l, "bone_change_max_m") > bm) bm = num(l, "bone_change_max_m")
        if (num(l, "real_joint_jump_p99_m") > rj) rj = num(l, "real_joint_jump_p99_m")
        if (num(l, "real_bone_change_p99_m") > rb) rb = num(l, "real_bone_change_p99_m")
      }
      printf "%-12s %8.2f %8.2f %8.2f %8.1fcm %8.1fcm %8.2fcm %8.2fcm %10.1fcm %10.2fcm\n",
        mode, p50, p99, mx, 100 * jp, 100 * jm, 100 * bp, 100 * bm, 100 * rj, 100 * rb
    }' "$work/$mode.lat"
done
mm_stop_server
