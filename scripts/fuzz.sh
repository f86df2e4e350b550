#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, clang with ASan + UBSan) in build/fuzz, prepares their
# seed corpora and runs each for a fixed time.
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]   default 20 s (CI), every target
#   scripts/fuzz.sh 600                                a long run
# Prints one line per target: executions, corpus size, result (ok, or the crash file, which
# then becomes a regression test in tests/). Exits 1 if any target found a crash, a leak, a
# timeout (-timeout=10 s per input) or ran out of memory (-rss_limit_mb=2048).
#
# Seed corpora go to build/fuzz/corpus/<target>/ (and grow with what the runs find): the
# hand-written seeds of fuzz/seeds/<target>/, seeds the targets write themselves
# (MIXMATCH_FUZZ_WRITE_SEEDS: tiny checkpoints, serialised requests), a few SBU sequences from
# $MIXMATCH_SBU_DIR (default ../shared/data/sbu; never copied into the repository), the BVH
# files of Debian's assimp-testmodels (cut to their first frames) and the shipped model's files.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
shift || true
case "$seconds" in
  '' | *[!0-9]*) echo "usage: $0 [SECONDS_PER_TARGET] [TARGET...]" >&2; exit 2 ;;
esac

dir=build/fuzz
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$(pwd)}
export CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
cmake -S . -B "$dir" -G Ninja -DMIXMATCH_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo ${MIXMATCH_CMAKE_ARGS:-} >/dev/null
mapfile -t all < "$dir/fuzz/targets.txt"
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then targets=("${all[@]}"); fi
for t in "${targets[@]}"; do
  case " ${all[*]} " in
    *" $t "*) ;;
    *) echo "fuzz: unknown target $t (${all[*]})" >&2; exit 2 ;;
  esac
done
ninja -C "$dir" -j"$(nproc)" "${targets[@]}"

sbu=${MIXMATCH_SBU_DIR:-../shared/data/sbu}
bvh_dir=/usr/share/assimp/models/BVH
ship=models/sbu-online/6

# A BVH file cut to its hierarchy and first 5 frames (the real files are megabytes, which would
# make every execution slow).
bvh_head() {
  awk 'm == 0 { if ($1 == "Frames:") { print "Frames: 5"; m = 1 } else print; next }
       m == 1 { print; m = 2; n = 0; next }
       n < 5 { print; n++ }' "$1"
}
# The JSON header of a safetensors file (8-byte little-endian length, then the header).
safetensors_header() {
  local n
  n=$(od -An -t u8 -N8 "$1" | tr -d ' ')
  dd if="$1" iflag=skip_bytes,count_bytes skip=8 count="$n" status=none
}
# Copies $1 to corpus $2 with one byte appended (the targets that read an option from the last
# byte: motion's format, generator_config's base checkpoint).
with_byte() { { cat "$1"; printf "\\$(printf '%03o' "$3")"; } > "$2"; }

prepare() {
  local t=$1 c=$dir/corpus/$1 f i
  mkdir -p "$c"
  if [ -d "fuzz/seeds/$t" ]; then cp fuzz/seeds/"$t"/* "$c"/ 2>/dev/null || true; fi
  MIXMATCH_FUZZ_WRITE_SEEDS="$c" "$dir/fuzz/$t" -runs=0 >/dev/null 2>&1 || true
  case "$t" in
    sbu_fuzz)
      for f in "$sbu"/s01s02/0[1-8]/001/skeleton_pos.txt; do
        [ -f "$f" ] && cp "$f" "$c/sbu-$(basename "$(dirname "$(dirname "$f")")")"
      done ;;
    bvh_fuzz)
      for f in "$bvh_dir"/*.bvh; do [ -f "$f" ] && bvh_head "$f" > "$c/$(basename "$f")"; done ;;
    motion_fuzz)
      i=0
      for f in "$bvh_dir"/*.bvh; do
        [ -f "$f" ] && { bvh_head "$f" > "$c/.bvh.tmp"; with_byte "$c/.bvh.tmp" "$c/bvh-$i" 3; }
        i=$((i + 1))
      done
      rm -f "$c/.bvh.tmp"
      f=$sbu/s01s02/04/001/skeleton_pos.txt
      if [ -f "$f" ]; then with_byte "$f" "$c/sbu-two-person" 0; fi ;;
    skeleton_fuzz)
      cp model/data/skeletons/*.txt "$c"/ ;;
    json_fuzz)
      cp "$ship/card.json" "$c/shipped-card.json"
      cp "$ship/train_config.json" "$c/shipped-train-config.json"
      safetensors_header "$ship/model.safetensors" > "$c/shipped-safetensors-header.json" ;;
    checkpoint_fuzz)
      cp "$ship/model.safetensors" "$c/shipped.safetensors" ;;
  esac
}

declare -a summary
failed=0
mkdir -p "$dir/fuzz-logs"
for t in "${targets[@]}"; do
  prepare "$t"
  art=$dir/crashes/$t/
  mkdir -p "$art"
  log=$dir/fuzz-logs/$t.log
  set +e
  "$dir/fuzz/$t" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="$art" -print_final_stats=1 "$dir/corpus/$t" > "$log" 2>&1
  rc=$?
  set -e
  runs=$(sed -n 's/^Done \([0-9]*\) runs in .*/\1/p' "$log" | tail -1)
  if [ -z "$runs" ]; then  # a crash ends the run without the summary: the last status line
    runs=$(sed -n 's/^#\([0-9]*\)[[:space:]].*/\1/p' "$log" | tail -1)
  fi
  size=$(find "$dir/corpus/$t" -type f | wc -l)
  result=ok
  if [ $rc -ne 0 ]; then
    failed=1
    result=$(sed -n 's/.*Test unit written to \(.*\)$/\1/p' "$log" | tail -1)
    result="${result:-exit $rc} (log $log)"
  fi
  summary+=("$(printf '%-24s %10s execs %6s inputs  %s' "$t" "${runs:-0}" "$size" "$result")")
  echo "${summary[-1]}"
done
echo "fuzz: ${seconds} s per target"
printf '%s\n' "${summary[@]}"
exit $failed
