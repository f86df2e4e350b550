#!/usr/bin/env bash
# Regenerates docs/gallery/ from the default model (the newest version of models/sbu-online):
# GIFs and PNG strips of its followers on the validation leaders (subject 1), one per class
# beside the recorded follower, plus a mix, a negative label and other classes on one leader.
# Run it again whenever the default model changes.
#
# Environment: MIXMATCH_SBU_DIR (default ../shared/data/sbu beside the checkout),
# MIXMATCH_BUILD_DIR (default build/release), MIXMATCH_GALLERY_DIR (default docs/gallery).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${MIXMATCH_BUILD_DIR:-build/release}
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
out=${MIXMATCH_GALLERY_DIR:-docs/gallery}
version=$(ls models/sbu-online | sort -n | tail -1)
[ -x "$build/tools/mixmatch-train" ] || bash scripts/build.sh release
rm -f "$out"/*.gif "$out"/*.png
"$build/tools/mixmatch-train" gallery --checkpoint "models/sbu-online/$version/model.safetensors" \
  --sbu "$sbu" --out "$out"
