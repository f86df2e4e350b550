#!/usr/bin/env bash
# Installs every Debian (bookworm) package that mixmatch's build, tests and tools need.
# Idempotent: safe to rerun; does nothing when everything is already installed.
# Run as root (or with sudo available).
#   scripts/install-deps.sh            everything (CI, scripts/test.sh)
#   scripts/install-deps.sh --build    what building and running need, without the tools only the
#                                      tests and CI use (chromium, blender, clang, prometheus:
#                                      some 700 MB; the Dockerfile)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  libeigen3-dev libabsl-dev libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libgrpc++-dev libgrpc-dev protobuf-compiler protobuf-compiler-grpc libprotobuf-dev
  prometheus-cpp-dev libsqlite3-dev libpq-dev libnghttp2-dev
  libgd-dev libassimp-dev libssl-dev
  assimp-testmodels
  clang-format
)
# What only the tests and CI use: the browser (tests/web), Blender's importers (rigs out),
# clang's libFuzzer and sanitizer runtimes (scripts/fuzz.sh), curl and patch for Debian's
# abseil source (scripts/tsan-absl.sh), promtool (deploy/monitoring's rules), PyYAML
# (tests/deploy/k8s_test.py), a PostgreSQL server (the shared job queue's tests start their own),
# HAProxy (deploy/proxy's gRPC proxy in tests/deploy/haproxy_test.py),
# buildah, podman and debootstrap (scripts/build-image.sh builds and runs the image without a
# daemon).
if [ "${1:-}" != "--build" ]; then
  PACKAGES+=(chromium blender python3-numpy python3-yaml clang libclang-rt-14-dev curl patch
             prometheus postgresql haproxy buildah podman debootstrap)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

# Node.js and npm for the viewer's three.js bundle and the browser tests: Debian's, unless the
# machine already has a node.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then missing+=(nodejs npm); fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
else
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "install-deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# npm packages pinned by package-lock.json files: in viz/web three.js and esbuild (the viewer
# page's script, bundled at build time) and playwright-core (drives chromium in tests/web); in
# tests/deploy/k8s-schema (tests only) kubernetes-models (deploy/k8s's schema check).
npm_ci() {
  local dir=$1
  if [ ! -f "$dir/package-lock.json" ]; then
    echo "install-deps: no $dir/package-lock.json here; skipping its npm packages"
  elif [ ! -f "$dir/node_modules/.package-lock.json" ] ||
     ! cmp -s "$dir/package-lock.json" "$dir/node_modules/.package-lock.json.source" 2>/dev/null; then
    echo "install-deps: npm ci in $dir"
    (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error)
    cp "$dir/package-lock.json" "$dir/node_modules/.package-lock.json.source"
  else
    echo "install-deps: $dir npm packages present"
  fi
}
root="$(cd "$(dirname "$0")/.." && pwd)"
npm_ci "$root/viz/web"
if [ "${1:-}" != "--build" ]; then npm_ci "$root/tests/deploy/k8s-schema"; fi
