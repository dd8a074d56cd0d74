#!/bin/bash
# run.sh usb|hotplug|v4l2|v4l2-hwcrop|all: builds what the emulated-hardware scenarios need,
# packs one initramfs per scenario (build-initramfs.sh) and boots it (run-qemu.sh); one boot each.
#   usb          scenario-usb.sh: fovead (rusb) <- dummy_hcd/FunctionFS <- fovea-gadget
#   hotplug      scenario-hotplug.sh: the same with a UDC unbind/bind (hot-unplug, replug)
#   v4l2         scenario-v4l2.sh: fovead against vivid's /dev/video0 (webcam input, software crop)
#   v4l2-hwcrop  scenario-v4l2-hwcrop.sh: the same on vivid's HDMI input, cropping in hardware
#   all          the four in turn
# Binaries: built with `cargo build --workspace --bins` (the same build as scripts/test.sh,
# fovea_system_tests` into $CARGO_TARGET_DIR (default <repo>/target) and taken from its
# debug/ folder, unless FOVEA_BIN_DIR names a folder that already holds fovead,
# fovea-gadget, fovea-emu-check and fovea-v4l2-ctl (then nothing is built).
# Every tests/emulated/fovead-NAME.toml is installed as /etc/fovea/NAME.toml, configs/ as
# /etc/fovea/configs, lib-fovea.sh as /lib-fovea.sh.
# Environment: FOVEA_EMU_CACHE (kernel cache and logs, default <repo>/target/emulated).
# Exit status: 0 when every scenario passed, else that of the first failing run-qemu.sh
# (1 FAIL, 2 no result, 3 setup error).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo_root=$(cd "$here/../.." && pwd)
cache_dir=${FOVEA_EMU_CACHE:-"$repo_root/target/emulated"}

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 3; }
[ "$#" -eq 1 ] || usage
case "$1" in
    usb|hotplug|v4l2|v4l2-hwcrop) scenarios=("$1") ;;
    all) scenarios=(usb hotplug v4l2 v4l2-hwcrop) ;;
    *) usage ;;
esac

if [ -n "${FOVEA_BIN_DIR:-}" ]; then
    bin_dir=$FOVEA_BIN_DIR
else
    (cd "$repo_root" && cargo build --workspace --bins)
    bin_dir=${CARGO_TARGET_DIR:-"$repo_root/target"}/debug
fi
for b in fovead fovea fovea-gadget fovea-emu-check fovea-v4l2-ctl; do
    [ -x "$bin_dir/$b" ] || { echo "run.sh: error: $bin_dir/$b missing" >&2; exit 3; }
done
# The guest runs no udevd: a libusb built with its udev backend would never see the replugged
# gadget (the hot-plug scenario then waits out its timeout). .cargo/config.toml keeps libudev
# out of every build; say so plainly if a binary links it anyway.
if ldd "$bin_dir/fovead" 2>/dev/null | grep -q 'libudev'; then
    echo "run.sh: error: $bin_dir/fovead links libudev: its libusb was built with the udev backend," \
        "which learns of plugged devices only from udevd (see .cargo/config.toml, LIBUDEV_NO_PKG_CONFIG)" >&2
    exit 3
fi

"$here/setup.sh" "$cache_dir"
mkdir -p "$cache_dir/logs" "$cache_dir/bin"
# Debug builds carry ~600 MB of debug info (fovead links tract): strip copies, or the
# initramfs does not fit the guest's memory.
for b in fovead fovea fovea-gadget fovea-emu-check fovea-v4l2-ctl; do
    strip --strip-debug -o "$cache_dir/bin/$b" "$bin_dir/$b"
done

extra=(--file "$here/lib-fovea.sh:/lib-fovea.sh" --file "$repo_root/configs:/etc/fovea/configs")
for cfg in "$here"/fovead-*.toml; do
    [ -f "$cfg" ] || continue
    name=$(basename "$cfg" .toml); name=${name#fovead-}
    extra+=(--file "$cfg:/etc/fovea/$name.toml")
done

status=0
for s in "${scenarios[@]}"; do
    script=$here/scenario-$s.sh
    [ -f "$script" ] || { echo "run.sh: error: $script missing" >&2; exit 3; }
    initrd=$cache_dir/$s.cpio
    # A hot-unplug boot takes 27-40 s; if its guest hangs at the UDC unbind (the FunctionFS
    # deadlock fixed in fovea-gadget, tests/emulated/README.md) nothing more comes, so it is
    # given up sooner than the others.
    scenario_timeout=150 boot_timeout=240
    [ "$s" = hotplug ] && scenario_timeout=100 boot_timeout=120
    # The V4L2 scenario wants vivid's webcam input first (input 0, the one opened by default:
    # it takes frame rates through VIDIOC_S_PARM) and an HDMI input second; v4l2-hwcrop wants
    # one S-Video input (crop, compose and scaler, PAL at 25 frames/s: HDMI's 720p60 is more
    # readouts than a TCG guest serves with one buffer in flight).
    vivid=()
    [ "$s" = v4l2 ] && vivid=(--vivid-opts "n_devs=1 node_types=0x1 num_inputs=2 input_types=0x0c")
    [ "$s" = v4l2-hwcrop ] && vivid=(--vivid-opts "n_devs=1 node_types=0x1 num_inputs=1 input_types=0x02")
    "$here/build-initramfs.sh" --cache "$cache_dir" --out "$initrd" --scenario "$script" \
        --bin "$cache_dir/bin/fovead" --bin "$cache_dir/bin/fovea-gadget" \
        --bin "$cache_dir/bin/fovea-emu-check" --bin "$cache_dir/bin/fovea" \
        --bin "$cache_dir/bin/fovea-v4l2-ctl" \
        "${vivid[@]}" "${extra[@]}" --scenario-timeout "$scenario_timeout"
    start=$(date +%s.%N)
    set +e
    "$here/run-qemu.sh" --cache "$cache_dir" --initrd "$initrd" --timeout "$boot_timeout" \
        --log "$cache_dir/logs/$s.log"
    rc=$?
    set -e
    echo "run.sh: $s: run-qemu.sh exited $rc after $(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (log $cache_dir/logs/$s.log)"
    [ "$rc" = 0 ] || [ "$status" != 0 ] || status=$rc
done
exit "$status"
