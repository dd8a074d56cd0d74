#!/bin/sh
# scenario-v4l2-hwcrop.sh (guest): fovead's V4L2 driver cropping the ROI in hardware on
# vivid's HDMI input (input 0: crop, compose and scaler through the selection API). vivid is
# given a test pattern that varies in both directions and no on-screen text
# (fovea-v4l2-ctl). fovea-emu-check must get 100 FFoV+ROI pairs, every ROI flagged
# CROP_HARDWARE with the window its plan named (vivid aligns YUYV crops to 2 px: 1 px
# tolerance), and every ROI's pixels equal to the FFoV's inside that window (so the device
# really read that window); `fovea stat` must say `crop hardware`.
# Sequences are not required to be consecutive here (scenario-v4l2.sh requires that of the
# software path): in this TCG guest vivid's capture thread, after a fill that took F ms,
# starts its next tick F ms early, and an ROI fill takes ~20 ms, so the tick after each ROI
# readout comes before the daemon has queued its one buffer again. Each such tick is a
# device frame nobody read, counted as a drop (about one readout in three).
# The checker prints the sequence gaps it saw; `fovea stat` the daemon's drop count.
set -u
. /lib-guest.sh
. /lib-fovea.sh

echo "----- vivid's controls"
fovea-v4l2-ctl /dev/video0 | grep -A30 -E '^(Test Pattern|OSD Text Mode) ='
fovea-v4l2-ctl /dev/video0 "Test Pattern=100% Color Squares" "OSD Text Mode=None" \
    || emu_die "could not set vivid's test pattern"

fovead --config /etc/fovea/v4l2-hwcrop.toml > "$FOVEA_LOGS/fovead.log" 2>&1 &
FOVEAD_PID=$!
wait_for_line "$FOVEA_LOGS/fovead.log" "first frame published" 60 \
    || { cat "$FOVEA_LOGS/fovead.log"; fovea_down; emu_die "fovead did not start streaming"; }
grep -m1 "V4L2 device negotiated" "$FOVEA_LOGS/fovead.log"
grep -m1 "V4L2 hardware windowing" "$FOVEA_LOGS/fovead.log"
grep -m1 "ROI crop path" "$FOVEA_LOGS/fovead.log" | grep -q "crop=hardware" \
    || { grep "ROI crop path" "$FOVEA_LOGS/fovead.log"; fovea_down; emu_die "fovead does not crop in hardware"; }
t0=$(cut -d' ' -f1 /proc/uptime)
fovea-emu-check --camera cam0 --frames 100 --timeout-s 90 --roi-follows-plan \
    --window-tolerance 1 --never-corrupt --expect-crop hardware --roi-matches-ffov 12
rc=$?
emu_log "checker exited $rc after $(awk -v a="$t0" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { printf "%.1f", b - a }') s"
stat=$(fovea stat --camera cam0 --duration 1.5 --interval 1 2>&1)
echo "$stat"
echo "$stat" | grep -q "driver v4l2 format YUYV crop hardware" \
    || { emu_log "fovea stat does not report driver v4l2 / YUYV / crop hardware"; rc=1; }
fovea_down
exit "$rc"
