#!/usr/bin/env bash
# The main job: mixmatch-server with the models of models/ on a free port, one SBU leader
# sequence streamed through StreamReaction with the client at 90 fps, the latency and
# smoothness summary, then a graceful stop (SIGTERM). What was streamed is written as the viewer
# page out/main-job.html (leader, recorded follower and generated follower in 3D; a GIF,
# out/main-job.gif, where the build has no viewer script), whose path it prints.
#
# Without a bundled default model in models/ (models/<name>/<version>/*.safetensors), the script
# trains a small online model quickly with `mixmatch-train train` and says so: that model is a
# smoke-test stand-in, not the shipped quality.
#
# Environment: MIXMATCH_SBU_DIR (default ../shared/data/sbu beside the checkout),
# MIXMATCH_BUILD_DIR (default build/release; built here when the binaries are missing),
# MIXMATCH_SEQUENCE (default s01s02/04/001, a push), MIXMATCH_LABEL (default: the class of
# the sequence), MIXMATCH_QUICK_EPOCHS (default 60).
set -euo pipefail
cd "$(dirname "$0")/.."

build=${MIXMATCH_BUILD_DIR:-build/release}
sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
sequence=${MIXMATCH_SEQUENCE:-s01s02/04/001}
epochs=${MIXMATCH_QUICK_EPOCHS:-60}
server_bin=$build/server/mixmatch-server
client_bin=$build/client/mixmatch
train_bin=$build/tools/mixmatch-train

if [ ! -d "$sbu" ]; then
  echo "SBU data set not found at $sbu: get it from its authors (see README) and set MIXMATCH_SBU_DIR" >&2
  exit 1
fi
if [ ! -x "$server_bin" ] || [ ! -x "$client_bin" ] || [ ! -x "$train_bin" ]; then
  echo "== building mixmatch-server, mixmatch, mixmatch-train in $build"
  cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release ${MIXMATCH_CMAKE_ARGS:-} >/dev/null
  ninja -C "$build" -j"$(nproc)" mixmatch-server mixmatch mixmatch-train
fi

# shellcheck source=scripts/lib/server.sh
. scripts/lib/server.sh
mm_workdir mixmatch-main-job

# The models: the bundled default if there is one, else a quickly trained stand-in.
models_dir=models
model_name=""
if [ -d "$models_dir" ]; then
  for ckpt in "$models_dir"/*/*/*.safetensors; do
    [ -e "$ckpt" ] || continue
    model_name=$(basename "$(dirname "$(dirname "$ckpt")")")
    break
  done
fi
if [ -z "$model_name" ]; then
  echo "== NOTE: no bundled default model in models/ yet; training a small stand-in model"
  echo "   ($epochs epochs of a tiny online generator on SBU fold 1: a smoke test of the service,"
  echo "   not the quality of the shipped model)"
  models_dir=$work/models
  model_name=sbu-online-quick
  cat >"$work/quick.json" <<EOF
{"generator": {"causal": true, "stream_hidden": 16, "stream_dense_extra": 8, "window": 8,
               "lookahead": 0, "init_decoder_from_encoder": false},
 "discriminator": {"hidden": 16, "layers": 1},
 "epochs": $epochs, "validate_every": 0, "checkpoint_every": 0}
EOF
  "$train_bin" train --sbu "$sbu" --fold 1 --out "$work/train" --config "$work/quick.json" --quiet |
    grep -E "^(epoch $epochs/|test AFD|wrote)" || true
  mkdir -p "$models_dir/$model_name/1"
  cp "$work/train/last.safetensors" "$models_dir/$model_name/1/model.safetensors"
  cat >"$models_dir/$model_name/1/card.md" <<EOF
# $model_name (stand-in trained by scripts/run-main-job.sh)
Tiny online generator (causal LSTM 16 per stream, window 8), $epochs epochs on SBU fold 1.
Recreate: mixmatch-train train --sbu SBU --fold 1 --config quick.json (see the script).
EOF
fi
echo "== models: $models_dir (streaming with model \"$model_name\")"

# One SBU leader in metres, as the client's input.
"$train_bin" data export --sbu "$sbu" --id "$sequence" --format json --units metres \
  --out "$work/leader.json"
class=$(echo "$sequence" | cut -d/ -f2)
case "$class" in
  03) default_label=kicking ;; 04) default_label=pushing ;; 05) default_label=shaking_hands ;;
  06) default_label=hugging ;; 07) default_label=exchanging ;; 08) default_label=punching ;;
  *) default_label=pushing ;;
esac
label=${MIXMATCH_LABEL:-$default_label}

# The server on a free port (--port 0: it logs the port it chose), once its models are loaded.
mm_start_server "$client_bin" "$server_bin" --metrics-host 127.0.0.1 --metrics-port 0 \
  --models "$models_dir"
echo "== mixmatch-server on 127.0.0.1:$port"
"$client_bin" --server "127.0.0.1:$port" health
"$client_bin" --server "127.0.0.1:$port" models
echo "== streaming $sequence (label $label) in real time at 90 fps, as a VR client (the 15 fps"
echo "   model's frames resampled by the server's default, forecast blending)"
mkdir -p out
view=out/main-job.html
if ! grep -q "mixmatchViewer" "$build/viz/viewer.bundle.js" 2>/dev/null; then view=out/main-job.gif; fi
"$client_bin" --server "127.0.0.1:$port" stream --in "$work/leader.json" --model "$model_name" \
  --label "$label" --out "$view" --realtime --fps 90
echo "== wrote $(pwd)/$view: what was streamed (leader blue, recorded follower green, generated"
echo "   follower orange); open it in a browser"

echo "== stopping the server (SIGTERM: drain, then exit)"
mm_stop_server
grep -E "session (start|end)|server stopped" "$work/server.log" | sed 's/^/   server: /'
echo "== done"
