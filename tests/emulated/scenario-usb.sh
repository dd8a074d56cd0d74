#!/bin/sh
# scenario-usb.sh (guest): fovead's USB driver (rusb) against fovea-gadget through a
# real kernel USB stack (dummy_hcd + configfs + FunctionFS). fovea-emu-check must get
# 100 FFoV+ROI pairs with consecutive sequences, every pixel equal to the scene, every
# ROI window the one its plan named. Exit status: the checker's.
set -u
. /lib-guest.sh
. /lib-fovea.sh

fovea_usb_up || { fovea_down; emu_die "USB gadget set-up failed"; }
fovea_daemon_up || { fovea_down; emu_die "fovead did not start streaming"; }
t0=$(cut -d' ' -f1 /proc/uptime)
# shellcheck disable=SC2086 # FOVEA_SCENE is a list of options
fovea-emu-check --camera usb0 --frames 100 --timeout-s 60 --consecutive --match-scene \
    --roi-follows-plan --never-corrupt --pixel-format rgb24 $FOVEA_SCENE
rc=$?
emu_log "checker exited $rc after $(awk -v a="$t0" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { printf "%.1f", b - a }') s"
fovea_down
exit "$rc"
