#!/usr/bin/env bash
# Builds Debian's own abseil (the installed libabsl-dev version, with Debian's patches) with
# ThreadSanitizer into build/tsan-absl/lib, once. The TSan flavour (scripts/tsan.sh) runs with
# that directory first on LD_LIBRARY_PATH, so that absl::Mutex and absl::Notification, in
# mixmatch and inside Debian's gRPC alike, are seen by TSan: Debian's libabsl is not
# instrumented, and TSan then takes every absl::Mutex for no lock at all (a two-thread counter
# under one absl::Mutex is reported as a race). The sources come from Debian's archive and are
# checked against the SHA-256 sums of the version this script knows.
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(pwd)/build/tsan-absl
version=$(dpkg-query -W -f='${Version}' libabsl-dev)
case "$version" in
  20220623.1-1+deb12u2)
    orig_sha=abfe2897f3a30edaa74bc34365afe3c2a3cd012091a97dc7e008f7016adcd5fe
    debian_sha=e08490fc7b6f3beca1925953b0c4fb92df2de5e2a01295e4641e2a3d4e528eeb ;;
  *)
    echo "tsan-absl: libabsl-dev $version is not one this script knows (add its sums)" >&2
    exit 2 ;;
esac
stamp=$out/lib/.built-$version
if [ -f "$stamp" ]; then exit 0; fi
upstream=${version%-*}
pool=http://deb.debian.org/debian/pool/main/a/abseil
orig=abseil_$upstream.orig.tar.gz
debian=abseil_${version//+/%2B}.debian.tar.xz
rm -rf "$out" && mkdir -p "$out/src" && cd "$out/src"
echo "tsan-absl: fetching abseil $version from Debian"
curl -fsS --retry 3 -o orig.tar.gz "$pool/$orig"
curl -fsS --retry 3 -o debian.tar.xz "$pool/$debian"
echo "$orig_sha  orig.tar.gz" | sha256sum -c --quiet
echo "$debian_sha  debian.tar.xz" | sha256sum -c --quiet
tar xf orig.tar.gz
cd "abseil-$upstream"
tar xf ../debian.tar.xz
while read -r p; do
  case "$p" in ''|\#*) continue ;; esac
  patch -p1 -s < "debian/patches/$p"
done < debian/patches/series
# Debian's shared build (debian/rules), plus TSan. Same version, patches and options.h: the
# same ABI and SONAMEs as the system's libraries, which these stand in for at run time.
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_STANDARD=17 \
  -DBUILD_SHARED_LIBS=ON -DBUILD_TESTING=OFF \
  -DCMAKE_CXX_FLAGS="-fsanitize=thread -fno-omit-frame-pointer" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=thread" >/dev/null
echo "tsan-absl: building (a few minutes, once)"
ninja -C build -j"$(nproc)" >/dev/null
mkdir -p "$out/lib"
find build -name 'libabsl_*.so*' -exec cp -P {} "$out/lib/" \;
rm -rf "$out/src"
touch "$stamp"
echo "tsan-absl: $(ls "$out/lib" | grep -c '\.so\.') libraries in $out/lib"
