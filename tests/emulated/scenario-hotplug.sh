#!/bin/sh
# scenario-hotplug.sh (guest): a real hot-unplug. While fovead streams from
# fovea-gadget, the UDC is unbound (the device disappears from the host's USB bus),
# then bound again 1 s later (it enumerates afresh and powers up unconfigured).
# Passes when
#   * fovea-emu-check sees a sequence gap on a frame flagged RECONNECTED, the first frame
#     after the replug within 2 s of it, no corrupt frame, every pixel equal to the scene
#     and every ROI window its plan's, and keeps receiving afterwards (services stay up);
#   * fovead logged the disconnect and the reconnect, and is still running.
set -u
. /lib-guest.sh
. /lib-fovea.sh

fovea_usb_up || { fovea_down; emu_die "USB gadget set-up failed"; }
fovea_daemon_up || { fovea_down; emu_die "fovead did not start streaming"; }
marker=/tmp/replug-uptime
rm -f "$marker"
# shellcheck disable=SC2086 # FOVEA_SCENE is a list of options
fovea-emu-check --camera usb0 --frames 60 --timeout-s 60 --consecutive --allow-reconnect-gap \
    --expect-gap --replug-marker "$marker" --reconnect-within-s 2 --frames-after-gap 20 \
    --match-scene --roi-follows-plan --never-corrupt --pixel-format rgb24 $FOVEA_SCENE \
    > "$FOVEA_LOGS/check.log" 2>&1 &
check=$!
sleep 6   # ~30 frames at 5 fps
emu_log "hot-unplug: unbinding the UDC"
udc_unbind || emu_die "udc_unbind failed"
sleep 1
# The replug time on the checker's clock: /proc/uptime is CLOCK_BOOTTIME, which equals
# CLOCK_MONOTONIC in a guest that never suspends (10 ms resolution).
cut -d' ' -f1 /proc/uptime > "$marker"
udc_bind || emu_die "udc_bind (replug) failed"
emu_log "replug: UDC bound again at uptime $(cat "$marker") s"
wait "$check"
rc=$?
cat "$FOVEA_LOGS/check.log"
fail=0
if [ "$rc" != 0 ]; then
    emu_log "checker failed (rc=$rc)"; fail=1
    # What the next reader needs when the device did not come back: the kernel's view of the
    # replug, the bus, and where the gadget's threads sleep.
    echo "----- dmesg (last 30 lines)"; dmesg 2>/dev/null | tail -n 30
    echo "----- USB devices"; ls /sys/bus/usb/devices/ 2>/dev/null | tr '\n' ' '; echo
    echo "----- UDC state: $(cat /sys/class/udc/*/state 2>/dev/null)"
    for _t in /proc/"$GADGET_PID"/task/*; do
        [ -d "$_t" ] && echo "gadget thread $(cat "$_t/comm" 2>/dev/null): $(cat "$_t/wchan" 2>/dev/null) $(awk '{print $3}' "$_t/stat" 2>/dev/null)"
    done
    echo "----- gadget log ($(wc -l < "$FOVEA_LOGS/gadget.log" 2>/dev/null) lines)"
fi
if grep -q "sensor disconnected; reconnecting" "$FOVEA_LOGS/fovead.log"; then
    emu_log "fovead logged the disconnect"
else
    emu_log "ERROR: no disconnect line in the fovead log"; fail=1
fi
line=$(grep "sensor reconnected" "$FOVEA_LOGS/fovead.log" | tail -n 1)
if [ -n "$line" ]; then
    emu_log "fovead logged the reconnect: $line"
else
    emu_log "ERROR: no reconnect line in the fovead log"; fail=1
fi
if kill -0 "$FOVEAD_PID" 2>/dev/null; then
    emu_log "fovead still running"
else
    emu_log "ERROR: fovead is gone"; fail=1
fi
fovea_down
[ "$fail" = 0 ] || exit 1
exit 0
