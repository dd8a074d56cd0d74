#!/usr/bin/env bash
# Installs what building (and, with `test`, testing) fovea needs on Debian 12. Idempotent:
# installs only what is missing. Rust itself (cargo, rustc) must already be there.
set -euo pipefail

command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust first (https://rustup.rs)" >&2; exit 1; }

need=()
command -v cc >/dev/null || need+=(gcc libc6-dev)           # iceoryx2's and libusb's C parts
# The v4l crate's bindings are made by bindgen at build time, which loads libclang (not
# libclang-cpp, which LLVM's own packages install and bindgen cannot use).
compgen -G '/usr/lib/llvm-*/lib/libclang.so*' >/dev/null || compgen -G '/usr/lib/x86_64-linux-gnu/libclang-[0-9]*.so*' >/dev/null || need+=(libclang-dev)
if [[ "${1:-}" == "test" ]]; then
  command -v systemd-analyze >/dev/null || need+=(systemd)   # systemd-analyze/-sysusers/-tmpfiles
  command -v python3 >/dev/null || need+=(python3)
  python3 -c 'import venv, ensurepip' 2>/dev/null || need+=(python3-venv)  # Python client test
  command -v ffmpeg >/dev/null || need+=(ffmpeg)             # converts the PETS09 footage (replay test)
  command -v useradd >/dev/null || need+=(passwd)            # tests/other_user.rs creates two users
  command -v ip >/dev/null || need+=(iproute2)               # tests/bridge.rs: network namespaces
  command -v setpriv >/dev/null && command -v nsenter >/dev/null || need+=(util-linux)  # and switches to them
  # The GStreamer element (gst/): headers and pkg-config files to build it, gst-launch-1.0,
  # videoconvert, pngenc and multifilesink for tests/gstreamer_src.rs.
  command -v pkg-config >/dev/null || need+=(pkg-config)
  pkg-config --exists gstreamer-video-1.0 2>/dev/null || need+=(libgstreamer1.0-dev libgstreamer-plugins-base1.0-dev)
  command -v gst-launch-1.0 >/dev/null || need+=(gstreamer1.0-tools)
  [[ -e /usr/lib/x86_64-linux-gnu/gstreamer-1.0/libgstvideoconvertscale.so || -e /usr/lib/x86_64-linux-gnu/gstreamer-1.0/libgstvideoconvert.so ]] || need+=(gstreamer1.0-plugins-base)
  [[ -e /usr/lib/x86_64-linux-gnu/gstreamer-1.0/libgstpng.so && -e /usr/lib/x86_64-linux-gnu/gstreamer-1.0/libgstmultifile.so ]] || need+=(gstreamer1.0-plugins-good)
fi

if ((${#need[@]})); then
  sudo=""
  [[ $(id -u) -ne 0 ]] && sudo="sudo"
  echo "setup: installing ${need[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}"
fi

[[ -d /dev/shm && -w /dev/shm ]] || { echo "setup: /dev/shm must exist and be writable (iceoryx2 shared memory)" >&2; exit 1; }
