#!/usr/bin/env bash
# Augmentation-job benchmark: the paper's 300-sequence set (50 per class) with an offline model,
# and stream latency with and without a running job on the same server.
#   1. trains an offline generator at the reference sizes for one epoch on SBU fold 1 (only its
#      speed matters) into a temporary models folder beside the shipped online model;
#   2. starts mixmatch-server with a jobs database on a free loopback port;
#   3. runs bench/jobs_bench three times (submit to SUCCEEDED, sequences per second, reading);
#   4. alternates three rounds of `mixmatch bench` (4 streams at 15 fps, 15 s) idle and while a
#      9,000-sequence job runs (worker at the default nice +10), printing both latency lines.
# Environment: MIXMATCH_BUILD_DIR (default build/release; needs mixmatch-train, mixmatch-server,
# mixmatch and bench/jobs_bench), MIXMATCH_SBU_DIR (default ../shared/data/sbu).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${MIXMATCH_BUILD_DIR:-build/release}
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
train=$build/tools/mixmatch-train server=$build/server/mixmatch-server
client=$build/client/mixmatch jobs=$build/bench/jobs_bench
for b in "$train" "$server" "$client" "$jobs"; do
  [ -x "$b" ] || { echo "$b not found: build it first" >&2; exit 1; }
done
# shellcheck source=scripts/lib/server.sh
. scripts/lib/server.sh
mm_workdir mixmatch-bench-jobs
tmp=$work

echo "== training a 1-epoch offline model (reference sizes) for the job's speed"
echo '{"epochs": 1, "seed": 1, "validate_every": 1, "checkpoint_every": 1}' > "$tmp/offline.json"
"$train" train --config "$tmp/offline.json" --sbu "$sbu" --fold 1 --out "$tmp/train" --quiet \
  > "$tmp/train.log"
mkdir -p "$tmp/models/sbu-offline/1"
cp "$tmp/train/last.safetensors" "$tmp/models/sbu-offline/1/model.safetensors"
cp -r models/sbu-online "$tmp/models/"

mm_start_server "$client" "$server" --models "$tmp/models" --metrics-port -1 \
  --jobs-db "$tmp/jobs.db" --job-max-sequences 100000 --sbu-dir "$sbu"
addr=127.0.0.1:$port

echo "== the 300-sequence set (offline model, one worker at nice +10)"
for seed in 1 2 3; do "$jobs" --server "$addr" --model sbu-offline --per-class 50 --seed "$seed" --read; done

bench=("$client" --server "$addr" bench --streams 4 --fps 15 --duration 15s --warmup 2s
       --model sbu-online --label pushing)
for round in 1 2 3; do
  echo "== round $round: idle"
  "${bench[@]}" 2>&1 | grep -i latency
  "$jobs" --server "$addr" --model sbu-offline --per-class 1500 --seed $((10 + round)) \
    > "$tmp/bigjob.log" 2>&1 &
  job_pid=$!
  sleep 2
  id=$(grep -o "job-[0-9a-f]*" "$tmp/bigjob.log" | head -1)
  echo "== round $round: with job $id running"
  "${bench[@]}" 2>&1 | grep -i latency
  "$client" --server "$addr" --json augment status "$id" | grep -o '"done_sequences":"[0-9]*"' || true
  "$client" --server "$addr" augment cancel "$id" > /dev/null 2>&1 || true
  wait "$job_pid" || true
done
