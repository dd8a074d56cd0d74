#!/bin/bash
# smoke.sh [CACHE_DIR]: end-to-end check of the emulated-hardware harness on the
# host: setup.sh, builds v4l2-probe (dynamically linked on purpose, so that the
# ldd library copying of build-initramfs.sh --bin is exercised too), builds an
# initramfs around smoke-scenario.sh and boots it with run-qemu.sh.
# Exit status: that of run-qemu.sh (0 = PASS).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo_root=$(cd "$here/../.." && pwd)
cache_dir=${1:-"$repo_root/target/emulated"}

"$here/setup.sh" "$cache_dir"
command -v gcc >/dev/null 2>&1 || { echo "smoke.sh: error: gcc not found" >&2; exit 3; }
mkdir -p "$cache_dir/bin"
gcc -O2 -Wall -Wextra -o "$cache_dir/bin/v4l2-probe" "$here/v4l2-probe.c"
"$here/build-initramfs.sh" --cache "$cache_dir" --out "$cache_dir/smoke.cpio" \
    --scenario "$here/smoke-scenario.sh" --bin "$cache_dir/bin/v4l2-probe"
exec "$here/run-qemu.sh" --cache "$cache_dir" --initrd "$cache_dir/smoke.cpio" --timeout 180 \
    --log "$cache_dir/logs/smoke.log"
