#!/bin/sh
# The files of the image, from a built `raceline` binary: what the final
# stage of docker/Dockerfile copies onto `scratch`.
#
# usage: docker/rootfs.sh RACELINE_BINARY OUT_DIR   (run from anywhere)
#
# OUT_DIR/rootfs/ gets
#   /usr/local/bin/raceline               the binary (stripped when `strip` exists)
#   /usr/local/bin/raceline-healthcheck   docker/healthcheck.rs, built by rustc alone
#   the shared libraries `ldd` lists for both, at the paths the loader looks in
#   /etc/passwd, /etc/group               root and the user raceline (10001)
#   /tmp (1777), /var/lib (empty)         /usr/share/raceline/tracks (the track files)
# OUT_DIR/data/raceline/ is the empty database folder, which the Dockerfile
# copies to /var/lib/raceline owned by the user raceline.
# Both docker/Dockerfile's build stage (registry path) and docker/test.sh
# (the checkout's binary, no registry) call this, so both images hold the same.
set -eu
bin=$1
out=$2
root=$(cd "$(dirname "$0")/.." && pwd)
rm -rf "$out"
fs=$out/rootfs
mkdir -p "$fs/usr/local/bin" "$fs/etc" "$fs/tmp" "$fs/var/lib" "$fs/usr/share/raceline" \
  "$out/data/raceline"
chmod 1777 "$fs/tmp"
cp "$bin" "$fs/usr/local/bin/raceline"
rustc --edition 2021 -O -C target-cpu=x86-64 -o "$fs/usr/local/bin/raceline-healthcheck" \
  "$root/docker/healthcheck.rs"
if command -v strip >/dev/null 2>&1; then
  strip "$fs/usr/local/bin/raceline" "$fs/usr/local/bin/raceline-healthcheck"
fi
# `ldd` prints `libm.so.6 => /lib/x86_64-linux-gnu/libm.so.6 (0x...)` and the
# loader as `/lib64/ld-linux-x86-64.so.2 (0x...)`; a static binary has none.
for exe in "$fs/usr/local/bin/raceline" "$fs/usr/local/bin/raceline-healthcheck"; do
  ldd "$exe" 2>/dev/null | tr ' \t' '\n\n' | grep '^/' || true
done | sort -u | while read -r lib; do
  mkdir -p "$fs$(dirname "$lib")"
  cp -L "$lib" "$fs$lib"
done
printf 'root:x:0:0:root:/root:/sbin/nologin\nraceline:x:10001:10001:raceline:/var/lib/raceline:/sbin/nologin\n' \
  >"$fs/etc/passwd"
printf 'root:x:0:\nraceline:x:10001:\n' >"$fs/etc/group"
cp -R "$root/tracks" "$fs/usr/share/raceline/tracks"
