#!/usr/bin/env bash
# Builds the mixmatch image from the Dockerfile, then smoke-tests it: health SERVING through the
# image's HEALTHCHECK and from outside, a stream and a short bench answered by the host's CLI
# from outside the container, SIGTERM drains and the container exits 0. Prints the image size.
#
#   scripts/build-image.sh              build, then smoke-test
#   scripts/build-image.sh --build      build only
#   scripts/build-image.sh --smoke      smoke-test an image built before
#
# Engines: docker where a Docker engine answers (`docker info`); otherwise buildah and podman
# (Debian packages) without a daemon: storage driver vfs, chroot isolation, no registry. The
# base image `debian:bookworm` is then made here from a debootstrapped bookworm root
# (build/image/rootfs, from deb.debian.org) unless the store already has one.
# The smoke test needs the host's CLI: build/release/client/mixmatch (built when missing).
#
# Environment: MIXMATCH_IMAGE (default localhost/mixmatch:dev), MIXMATCH_CA_BUNDLE (CA
# certificates npm trusts in the build, default the host's /etc/ssl/certs/ca-certificates.crt),
# MIXMATCH_SBU_DIR (the stream's leader is SBU's s01s02/04/001 when the data set is there; the
# bench's is the CLI's synthetic one).
set -euo pipefail
cd "$(dirname "$0")/.."

mode=${1:-all}
case "$mode" in all | --build | --smoke) ;; *) echo "usage: $0 [--build|--smoke]" >&2; exit 2 ;; esac
image=${MIXMATCH_IMAGE:-localhost/mixmatch:dev}
base=docker.io/library/debian:bookworm
work=build/image
mkdir -p "$work"

if docker info >/dev/null 2>&1; then
  engine=docker
  build_cmd=(docker build)
  run_cmd=(docker)
  run_flags=(--pull never)
else
  for tool in buildah podman debootstrap; do
    if ! command -v "$tool" >/dev/null; then
      echo "build-image: no Docker engine and no $tool (apt-get install buildah podman debootstrap)" >&2
      exit 1
    fi
  done
  engine=buildah
  # No --layers: vfs stores every layer as a full copy of the tree, so a cached build stage took
  # some 5 GB per build (44 GB after eight); without it only the final image stays.
  build_cmd=(buildah --storage-driver vfs build --isolation chroot --pull-never --format docker)
  run_cmd=(podman --storage-driver vfs)
  run_flags=(--pull never)
fi

make_base() {
  # A stand-in for the registry's debian:bookworm: the same suites and sources, no extras.
  if buildah --storage-driver vfs inspect --type image "$base" >/dev/null 2>&1; then return; fi
  local rootfs=$work/rootfs
  if [ ! -x "$rootfs/usr/bin/apt-get" ]; then
    echo "== debootstrap bookworm into $rootfs"
    rm -rf "$rootfs.tmp"
    debootstrap --variant=minbase bookworm "$rootfs.tmp" http://deb.debian.org/debian >"$work/debootstrap.log"
    mv "$rootfs.tmp" "$rootfs"
  fi
  rm -f "$rootfs/etc/apt/sources.list" "$rootfs"/var/cache/apt/archives/*.deb
  cat >"$rootfs/etc/apt/sources.list.d/debian.sources" <<'SOURCES'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://deb.debian.org/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SOURCES
  echo "== base image $base from $rootfs"
  local ctr mnt
  ctr=$(buildah --storage-driver vfs from scratch)
  mnt=$(buildah --storage-driver vfs mount "$ctr")
  tar -C "$rootfs" -cf - . | tar -C "$mnt" -xf -
  buildah --storage-driver vfs umount "$ctr" >/dev/null
  buildah --storage-driver vfs config --env PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    --cmd bash "$ctr"
  buildah --storage-driver vfs commit --quiet "$ctr" "$base" >/dev/null
  buildah --storage-driver vfs rm "$ctr" >/dev/null
}

image_size() {
  "${run_cmd[@]}" image inspect --format '{{.Size}}' "$image"
}

if [ "$mode" != --smoke ]; then
  if [ "$engine" = buildah ]; then make_base; fi
  echo "== building $image with $engine (the build stage compiles mixmatch: many minutes)"
  start=$(date +%s)
  # The host's CA bundle, for npm's HTTPS in the build stage (networks that intercept TLS).
  ca_bundle=${MIXMATCH_CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
  secret=()
  if [ -s "$ca_bundle" ]; then secret=(--secret "id=ca-bundle,src=$ca_bundle"); fi
  if [ "$engine" = docker ]; then export DOCKER_BUILDKIT=1; fi
  "${build_cmd[@]}" "${secret[@]}" -t "$image" -f Dockerfile .
  echo "== built $image in $(($(date +%s) - start)) s"
  if [ "$engine" = buildah ]; then
    # The image this tag named before, now untagged, goes (and any other dangling one).
    buildah --storage-driver vfs rmi --prune >/dev/null
  fi
  size=$(image_size)
  echo "== image size: $size bytes ($(awk -v b="$size" 'BEGIN {printf "%.0f MB", b / 1e6}'))"
fi
[ "$mode" = --build ] && exit 0

# ---- smoke test ------------------------------------------------------------------------------
if [ "$engine" = buildah ] && ! "${run_cmd[@]}" run --rm "$base" true >"$work/podman-probe.log" 2>&1; then
  # Some VMs withhold CAP_SYS_RESOURCE and mount a hybrid cgroup hierarchy: crun then refuses
  # podman's rlimits and cgroups. scripts/lib/crun-shim/crun drops both (its comment says how).
  echo "== podman cannot start a container here as it is ($(tail -1 "$work/podman-probe.log"));"
  echo "   running containers through scripts/lib/crun-shim/crun, without cgroups"
  run_cmd=(podman --storage-driver vfs --runtime "$(pwd)/scripts/lib/crun-shim/crun")
  run_flags=(--pull never --cgroups=disabled)
  "${run_cmd[@]}" run --rm "${run_flags[@]}" "$base" true || { echo "build-image: podman cannot run containers here" >&2; exit 1; }
fi
client=build/release/client/mixmatch
if [ ! -x "$client" ]; then bash scripts/build.sh release mixmatch mixmatch-train; fi
smoke=$(mktemp -d "${TMPDIR:-/tmp}/mixmatch-image.XXXXXX")
name=mixmatch-smoke-$$
cleanup() {
  "${run_cmd[@]}" rm -f "$name" >/dev/null 2>&1 || true
  rm -rf "$smoke"
}
trap cleanup EXIT
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
port=$(free_port)
mport=$(free_port)

# The image's own command (0.0.0.0:50051, metrics on 9464), its ports published on loopback.
# Where the runtime cannot make a network namespace here, the container shares the host's
# network and listens on loopback ports instead (the same binary, flags, user and PID 1).
echo "== running $image"
if "${run_cmd[@]}" run -d "${run_flags[@]}" --name "$name" -p "127.0.0.1:$port:50051" -p "127.0.0.1:$mport:9464" \
     "$image" >"$smoke/run.out" 2>&1; then
  network="published ports 127.0.0.1:$port->50051, 127.0.0.1:$mport->9464"
else
  sed 's/^/   /' "$smoke/run.out"
  "${run_cmd[@]}" rm -f "$name" >/dev/null 2>&1 || true
  "${run_cmd[@]}" run -d "${run_flags[@]}" --name "$name" --network host "$image" --models /opt/mixmatch/models \
    --host 127.0.0.1 --port "$port" --metrics-host 127.0.0.1 --metrics-port "$mport" >/dev/null
  network="host network (no network namespace here), loopback ports $port and $mport"
fi
echo "   $network"

fail() {
  echo "build-image: SMOKE TEST FAILED: $*" >&2
  "${run_cmd[@]}" logs "$name" 2>&1 | tail -40 | sed 's/^/   container: /' >&2
  exit 1
}
ready=""
for _ in $(seq 1 120); do
  if "$client" --server "127.0.0.1:$port" --retries 1 --timeout 1s health >/dev/null 2>&1; then
    ready=yes
    break
  fi
  [ "$("${run_cmd[@]}" inspect --format '{{.State.Running}}' "$name")" = true ] || fail "the container exited"
  sleep 0.5
done
[ -n "$ready" ] || fail "health not SERVING within 60 s"
echo "== health from outside: $("$client" --server "127.0.0.1:$port" health)"
if [ "$engine" = buildah ] && [ "$network" != "${network#published}" ]; then
  # The HEALTHCHECK of the image, run by podman inside the container.
  "${run_cmd[@]}" healthcheck run "$name" || fail "the image's HEALTHCHECK is not healthy"
  echo "== HEALTHCHECK (podman healthcheck run): healthy"
elif [ "$engine" = docker ]; then
  for _ in $(seq 1 30); do
    h=$(docker inspect --format '{{.State.Health.Status}}' "$name")
    [ "$h" = healthy ] && break
    sleep 1
  done
  [ "$h" = healthy ] || fail "HEALTHCHECK status $h"
  echo "== HEALTHCHECK: healthy"
fi
echo "== user in the container: $("${run_cmd[@]}" exec "$name" id -u):$("${run_cmd[@]}" exec "$name" id -g), PID 1: $("${run_cmd[@]}" exec "$name" cat /proc/1/comm)"

sbu=${MIXMATCH_SBU_DIR:-$(cd .. && pwd)/shared/data/sbu}
if [ -d "$sbu" ] && [ -x build/release/tools/mixmatch-train ]; then
  build/release/tools/mixmatch-train data export --sbu "$sbu" --id s01s02/04/001 --format json \
    --units metres --out "$smoke/leader.json" >/dev/null
  echo "== stream: SBU s01s02/04/001 (pushing), 90 fps in real time, from the host's CLI"
  "$client" --server "127.0.0.1:$port" stream --in "$smoke/leader.json" --model sbu-online \
    --label pushing --realtime --fps 90 --out "$smoke/follower.json" || fail "stream failed"
  [ -s "$smoke/follower.json" ] || fail "the stream wrote no follower"
fi
echo "== bench: 4 streams at 90 fps for 3 s (synthetic leader), from the host's CLI"
"$client" --server "127.0.0.1:$port" bench --streams 4 --fps 90 --duration 3s --warmup 1s \
  --model sbu-online --label pushing | tee "$smoke/bench.txt" || fail "bench failed"
metrics_lines=$(curl -fsS "http://127.0.0.1:$mport/metrics" 2>/dev/null | grep -c '^mixmatch_' || true)
[ "${metrics_lines:-0}" -gt 0 ] || fail "no mixmatch_ metrics on :$mport/metrics"
echo "== metrics: $metrics_lines mixmatch_ series on /metrics"

echo "== SIGTERM (stop): the server drains and the container exits"
start=$(date +%s.%N)
"${run_cmd[@]}" stop --time 20 "$name" >/dev/null
code=$("${run_cmd[@]}" inspect --format '{{.State.ExitCode}}' "$name")
echo "   exit code $code after $(awk -v s="$start" -v e="$(date +%s.%N)" 'BEGIN {printf "%.1f", e - s}') s"
"${run_cmd[@]}" logs "$name" 2>&1 | grep -E "SIGTERM|draining|stopped" | sed 's/^/   container: /' || true
[ "$code" = 0 ] || fail "exit code $code after SIGTERM (want 0)"
size=$(image_size)
echo "== smoke test passed: $image, $(awk -v b="$size" 'BEGIN {printf "%.0f MB", b / 1e6}')"
