#!/usr/bin/env bash
# Sets everything up on a fresh Debian bookworm machine and runs the main job.
# Installs packages (needs root or sudo), builds the optimised flavour, prints the data set's
# statistics, then runs the main job (scripts/run-main-job.sh): mixmatch-server with the bundled
# default model on a free loopback port and the mixmatch client streaming an SBU leader sequence
# to it in real time, with the latency summary.
# SBU is read from $MIXMATCH_SBU_DIR (default ../shared/data/sbu beside the checkout).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh release
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
if [ ! -d "$sbu" ]; then
  echo "SBU data set not found at $sbu: get it from its authors (see README) and set MIXMATCH_SBU_DIR" >&2
  exit 1
fi
./build/release/tools/mixmatch-train data stats --sbu "$sbu"
MIXMATCH_SBU_DIR=$sbu MIXMATCH_BUILD_DIR=build/release bash scripts/run-main-job.sh
