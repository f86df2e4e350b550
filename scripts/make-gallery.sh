#!/usr/bin/env bash
# Regenerates docs/gallery/ from the default model (the newest version of models/sbu-online):
# GIFs and PNG strips of its followers on the validation leaders (subject 1), one per class
# beside the recorded follower, plus a mix, a negative label and other classes on one leader.
# Also the viewer screenshot in client/README.md (docs/screenshots/viewer.png; needs chromium
# and viz/web's node modules). Run it again whenever the default model changes.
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

# The viewer screenshot in client/README.md: one hugging leader of subject 1 with its recorded
# follower and the followers for hugging, shaking hands + hugging and hugging = -1 (the
# model's classes in order: kicking, pushing, shaking hands, hugging, exchanging, punching).
shots=${MIXMATCH_SCREENSHOT_DIR:-docs/screenshots}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
id=s01s02/06/001
"$build/tools/mixmatch-train" data export --sbu "$sbu" --id "$id" --format json --units metres \
  --out "$tmp/real.json"
for l in hug:0,0,0,1,0,0 mix:0,0,1,1,0,0 neg:0,0,0,-1,0,0; do
  "$build/tools/mixmatch-train" generate --checkpoint "models/sbu-online/$version/model.safetensors" \
    --sbu "$sbu" --id "$id" --label "${l#*:}" --out "$tmp/${l%%:*}.json"
done
"$build/client/mixmatch" render --in "$tmp/real.json,$tmp/hug.json,$tmp/mix.json,$tmp/neg.json" \
  --names "real,hugging,shaking hands + hugging,hugging = -1" \
  --title "$id, models/sbu-online/$version" --out "$tmp/viewer.html"
node scripts/lib/screenshot.mjs "$tmp/viewer.html" "$shots/viewer.png" 1200x480
