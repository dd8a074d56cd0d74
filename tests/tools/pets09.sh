#!/usr/bin/env bash
# Prepares real footage for the replay test: the PETS09-S2L1 pedestrian sequence, which Debian
# ships as examples/data/vtest.avi in the documentation of its opencv-doc package, converted
# with ffmpeg into a PNG folder (RGB, the test's reference) and a Y4M file (4:2:0).
#
# Usage: tests/tools/pets09.sh OUT_DIR [FRAMES]   (default 120 frames of the 795)
# Idempotent: does nothing when OUT_DIR already holds that many frames. Needs ffmpeg
# (scripts/setup.sh test installs it) and, unless opencv-doc is installed, `apt-get download`
# (only vtest.avi is unpacked from the package, into OUT_DIR).
set -euo pipefail
out=${1:?usage: pets09.sh OUT_DIR [FRAMES]}
frames=${2:-120}
stamp="$out/done-$frames-v2"
[[ -f "$stamp" ]] && exit 0
command -v ffmpeg >/dev/null || { echo "pets09.sh: ffmpeg not found (apt-get install ffmpeg, or scripts/setup.sh test)" >&2; exit 1; }
mkdir -p "$out"
avi=/usr/share/doc/opencv-doc/examples/data/vtest.avi
if [[ ! -f "$avi" ]]; then
  avi="$out/vtest.avi"
  if [[ ! -f "$avi" ]]; then
    tmp=$(mktemp -d)
    trap 'rm -rf "$tmp"' EXIT
    echo "pets09.sh: downloading opencv-doc for examples/data/vtest.avi" >&2
    (cd "$tmp" && apt-get download -q opencv-doc >/dev/null 2>&1) \
      || { echo "pets09.sh: apt-get download opencv-doc failed (no Debian mirror reachable?)" >&2; exit 1; }
    dpkg-deb --fsys-tarfile "$tmp"/opencv-doc_*.deb \
      | tar -x -C "$tmp" ./usr/share/doc/opencv-doc/examples/data/vtest.avi
    mv "$tmp/usr/share/doc/opencv-doc/examples/data/vtest.avi" "$avi"
  fi
fi
rm -rf "$out/png" "$out/jpg" "$out/vtest.y4m" "$out"/done-*
mkdir -p "$out/png"
echo "pets09.sh: converting $frames frames of $avi with ffmpeg" >&2
ffmpeg -nostdin -v error -i "$avi" -frames:v "$frames" -pix_fmt rgb24 "$out/png/%04d.png"
ffmpeg -nostdin -v error -i "$avi" -frames:v "$frames" -pix_fmt yuv420p -f yuv4mpegpipe "$out/vtest.y4m"
# A few JPEG frames, for the JPEG decoder (the MJPEG and JPEG-folder path).
mkdir -p "$out/jpg"
ffmpeg -nostdin -v error -i "$avi" -frames:v 5 -q:v 2 "$out/jpg/%04d.jpg"
n=$(find "$out/png" -name '*.png' | wc -l)
[[ "$n" -eq "$frames" ]] || { echo "pets09.sh: ffmpeg wrote $n frames, expected $frames" >&2; exit 1; }
touch "$stamp"
