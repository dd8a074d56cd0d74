#!/bin/sh
# scenario-v4l2.sh (guest): fovead's V4L2 driver on vivid's /dev/video0 (a real kernel V4L2
# capture device, webcam input). fovea-emu-check must get 100 FFoV+ROI pairs with
# consecutive sequence numbers, every ROI window the one its plan named; `fovea stat` must
# report the driver and the negotiated format; the device classes the systemd unit's
# DeviceAllow= names (char-video4linux, char-usb_device) must exist. Exit: 0 when all hold.
set -u
. /lib-guest.sh
. /lib-fovea.sh

for class in video4linux usb_device; do
    grep -q " $class\$" /proc/devices || emu_die "/proc/devices has no $class class (DeviceAllow=char-$class)"
done
emu_log "device classes for DeviceAllow=: $(grep -E ' (video4linux|usb_device)$' /proc/devices | tr '\n' ' ')"

fovead --config /etc/fovea/v4l2.toml > "$FOVEA_LOGS/fovead.log" 2>&1 &
FOVEAD_PID=$!
wait_for_line "$FOVEA_LOGS/fovead.log" "first frame published" 60 \
    || { cat "$FOVEA_LOGS/fovead.log"; fovea_down; emu_die "fovead did not start streaming"; }
grep -m1 "V4L2 device negotiated" "$FOVEA_LOGS/fovead.log"
t0=$(cut -d' ' -f1 /proc/uptime)
fovea-emu-check --camera cam0 --frames 100 --timeout-s 90 --consecutive --roi-follows-plan \
    --never-corrupt
rc=$?
emu_log "checker exited $rc after $(awk -v a="$t0" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { printf "%.1f", b - a }') s"
stat=$(fovea stat --camera cam0 --duration 1.5 --interval 1 2>&1)
echo "$stat"
echo "$stat" | grep -q "driver v4l2 format YUYV crop software" || { emu_log "fovea stat does not report driver v4l2 / YUYV / crop software"; rc=1; }
fovea_down
exit "$rc"
