#!/usr/bin/env bash
# Stages what the runtime image holds (run in the Dockerfile's build stage):
#   scripts/image-stage.sh BUILD_DIR STAGE
# STAGE/bin: mixmatch-server, mixmatch, mixmatch-train (stripped); STAGE/models: the bundled
# models; STAGE/runtime-packages.txt: the Debian packages that own the shared libraries the
# binaries load (ldd), so the runtime stage installs those and nothing else.
set -euo pipefail
build=$1
stage=$2
mkdir -p "$stage/bin" "$stage/models"
bins=("$build/server/mixmatch-server" "$build/client/mixmatch" "$build/tools/mixmatch-train")
for b in "${bins[@]}"; do
  install -m 0755 -s "$b" "$stage/bin/"
done
cp -a models/. "$stage/models/"
# ldd prints "libfoo.so.1 => /lib/x86_64-linux-gnu/libfoo.so.1 (0x...)"; dpkg knows the files
# by their /usr path on a merged-/usr system, so look each up by both names.
libs=$(ldd "${bins[@]}" | awk '$2 == "=>" && $3 ~ /^\// {print $3}' | sort -u)
packages=()
for lib in $libs; do
  real=$(readlink -f "$lib")
  owner=""
  for path in "$lib" "$real" "/usr$lib" "/usr$real"; do
    owner=$(dpkg-query -S "$path" 2>/dev/null | head -1 | cut -d: -f1) && [ -n "$owner" ] && break
  done
  if [ -z "$owner" ]; then
    echo "image-stage: no Debian package owns $lib" >&2
    exit 1
  fi
  packages+=("$owner")
done
printf '%s\n' "${packages[@]}" | sort -u >"$stage/runtime-packages.txt"
echo "image-stage: $(wc -l <"$stage/runtime-packages.txt") runtime packages:" \
  "$(tr '\n' ' ' <"$stage/runtime-packages.txt")"
