#!/usr/bin/env bash
# Augmentation-job throughput against the number of servers sharing one queue: K jobs of P
# sequences per class (default 50: the paper's 300-sequence set; an offline model at the
# reference sizes, trained for one epoch: only its speed matters) submitted at once, round robin over the servers, each
# watched to SUCCEEDED; the wall time from the first submission to the last success and the
# sequences per second of the whole batch. Rows: 1 server on SQLite, then 1, 2 and 3 servers on
# one PostgreSQL database (a throwaway server this script starts: initdb and pg_ctl, as the user
# postgres when run as root). Each server has one job worker (--job-workers 1, nice +10).
#
# Environment: MIXMATCH_BUILD_DIR (default build/release: mixmatch-train, mixmatch-server,
# mixmatch, bench/jobs_bench), MIXMATCH_SBU_DIR (default ../shared/data/sbu), MIXMATCH_JOBS
# (K, default 6), MIXMATCH_PER_CLASS (P, default 50), MIXMATCH_REPLICAS (default "1 2 3"), MIXMATCH_PG_BIN (default the newest
# /usr/lib/postgresql/*/bin).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${MIXMATCH_BUILD_DIR:-build/release}
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
k=${MIXMATCH_JOBS:-6}
per_class=${MIXMATCH_PER_CLASS:-50}
replicas=${MIXMATCH_REPLICAS:-1 2 3}
train=$build/tools/mixmatch-train server=$build/server/mixmatch-server
client=$build/client/mixmatch jobs=$build/bench/jobs_bench
for b in "$train" "$server" "$client" "$jobs"; do
  [ -x "$b" ] || { echo "$b not found: build it first" >&2; exit 1; }
done
pgbin=${MIXMATCH_PG_BIN:-$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)}
[ -x "$pgbin/initdb" ] || { echo "no PostgreSQL (apt-get install postgresql)" >&2; exit 1; }

work=$(mktemp -d "${TMPDIR:-/tmp}/mixmatch-bench-replicas.XXXXXX")
chmod 755 "$work"
pids=()
as_pg() { if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [ -d "$work/pg" ] && as_pg "$pgbin/pg_ctl" -D "$work/pg" stop -m immediate -w >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT

echo "== training a 1-epoch offline model (reference sizes) for the jobs' speed"
echo '{"epochs": 1, "seed": 1, "validate_every": 1, "checkpoint_every": 1}' >"$work/offline.json"
"$train" train --config "$work/offline.json" --sbu "$sbu" --fold 1 --out "$work/train" --quiet \
  >"$work/train.log"
mkdir -p "$work/models/sbu-offline/1"
cp "$work/train/last.safetensors" "$work/models/sbu-offline/1/model.safetensors"

echo "== PostgreSQL $("$pgbin/postgres" --version | awk '{print $3}') in $work/pg (Unix socket only)"
mkdir -p "$work/pg" "$work/sock"
[ "$(id -u)" = 0 ] && chown postgres "$work/pg" "$work/sock"
user=$( [ "$(id -u)" = 0 ] && echo postgres || id -un)
as_pg "$pgbin/initdb" -D "$work/pg" -A trust -U "$user" >"$work/initdb.log"
as_pg "$pgbin/pg_ctl" -D "$work/pg" -l "$work/sock/pg.log" -w \
  -o "-k $work/sock -c listen_addresses='' -p 5499" start >/dev/null

start_servers() {  # N DB: starts N servers on DB; sets addrs
  addrs=()
  for i in $(seq 1 "$1"); do
    log=$work/server-$i.log
    "$server" --models "$work/models" --host 127.0.0.1 --port 0 --metrics-port -1 \
      --jobs-db "$2" --job-workers 1 --job-max-sequences 100000 --sbu-dir "$sbu" >"$log" 2>&1 &
    pids+=($!)
    for _ in $(seq 1 600); do
      p=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$log" | head -1)
      if [ -n "$p" ] && "$client" --server "127.0.0.1:$p" --retries 1 --timeout 1 health >/dev/null 2>&1; then
        break
      fi
      sleep 0.1
    done
    [ -n "$p" ] || { cat "$log"; exit 1; }
    addrs+=("127.0.0.1:$p")
  done
}
stop_servers() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  pids=()
}
run_row() {  # NAME N DB
  start_servers "$2" "$3"
  local t0 t1 ok=0
  t0=$(date +%s.%N)
  local bench=()
  for j in $(seq 1 "$k"); do
    addr=${addrs[$(((j - 1) % $2))]}
    "$jobs" --server "$addr" --model sbu-offline --per-class "$per_class" --seed "$((100 + j))" \
      >"$work/job-$j.log" 2>&1 &
    bench+=($!)
  done
  for b in "${bench[@]}"; do wait "$b" && ok=$((ok + 1)); done
  t1=$(date +%s.%N)
  stop_servers
  awk -v name="$1" -v n="$2" -v k="$k" -v ok="$ok" -v t0="$t0" -v t1="$t1" -v p="$per_class" '
    BEGIN { printf "%-12s servers %d  jobs %d (succeeded %d)  wall %7.1f s  %6.1f sequences/s\n",
            name, n, k, ok, t1 - t0, k * 6 * p / (t1 - t0) }'
  [ "$ok" = "$k" ] || { tail -5 "$work"/job-*.log; exit 1; }
}

echo "== $k jobs of $((6 * per_class)) sequences, one worker per server ($(nproc) cores; load: $(cut -d' ' -f1-3 /proc/loadavg))"
run_row sqlite 1 "$work/jobs.db"
for n in $replicas; do
  PGOPTIONS="-c client_min_messages=warning" as_pg "$pgbin/psql" -h "$work/sock" -p 5499 -U "$user" -d postgres -qc "DROP DATABASE IF EXISTS bench_$n" \
    -c "CREATE DATABASE bench_$n" >/dev/null
  run_row postgresql "$n" "postgresql:///bench_$n?host=$work/sock&port=5499&user=$user"
done
