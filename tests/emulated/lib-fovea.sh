# lib-fovea.sh: helpers shared by the fovea USB scenarios (scenario-usb.sh,
# scenario-hotplug.sh); run.sh installs it as /lib-fovea.sh next to /lib-guest.sh.
#
#   fovea_usb_up       gadget_create + fovea-gadget (background) + wait for its line
#                      + udc_bind + wait for the host-side device; logs the host's view
#                      of the interface (endpoint addresses) and sets $GADGET_PID
#   fovea_daemon_up    fovead --config /etc/fovea/usb.toml in the background (log
#                      $FOVEA_LOGS/fovead.log), waits for its first published frame;
#                      sets $FOVEAD_PID
#   fovea_down         SIGTERM to fovead and the gadget, prints the tails of their logs
#                      (fovead's without its periodic stats lines, and the newest of those)
#   wait_for_line FILE TEXT SECONDS
#
# Scene options shared by the gadget and the checker: $FOVEA_SCENE.

FOVEA_LOGS=${FOVEA_LOGS:-/tmp/fovea-logs}
FOVEA_SCENE=${FOVEA_SCENE:-"--width 320 --height 240 --fps 5 --seed 1 --players 14 --referees 1 --text-patches 6"}
GADGET_PID="" FOVEAD_PID=""
mkdir -p "$FOVEA_LOGS"

wait_for_line() { # FILE TEXT SECONDS
    _n=$(($3 * 10))
    while ! grep -q "$2" "$1" 2>/dev/null; do
        [ "$_n" -gt 0 ] || { echo "scenario: timed out after $3 s waiting for '$2' in $1" >&2; return 1; }
        _n=$((_n - 1))
        sleep 0.1
    done
}

fovea_usb_up() {
    gadget_create 1209 0001 fovea "fovea mock sensor" EMU-0001 || return 1
    # shellcheck disable=SC2086 # FOVEA_SCENE is a list of options
    fovea-gadget --ffs "$EMU_FFS_DIR" $FOVEA_SCENE --fps-max 60 > "$FOVEA_LOGS/gadget.log" 2>&1 &
    GADGET_PID=$!
    wait_for_line "$FOVEA_LOGS/gadget.log" "descriptors written, waiting for the host" 20 \
        || { cat "$FOVEA_LOGS/gadget.log"; return 1; }
    emu_log "fovea-gadget (pid $GADGET_PID) is up; binding the UDC"
    udc_bind || return 1
    _n=50
    until _dev=$(usb_host_device 1209 0001); do
        [ "$_n" -gt 0 ] || { echo "scenario: 1209:0001 did not enumerate" >&2; return 1; }
        _n=$((_n - 1)); sleep 0.1
    done
    emu_log "host sees $_dev: $(cat "$_dev/product" 2>/dev/null), speed $(cat "$_dev/speed") Mb/s," \
        "serial $(cat "$_dev/serial" 2>/dev/null), interface endpoints:" \
        "$(ls -d "$_dev"/*:1.0/ep_* 2>/dev/null | sed 's|.*/||' | tr '\n' ' ')"
    for _ep in "$_dev"/*:1.0/ep_*; do
        [ -d "$_ep" ] || continue
        emu_log "  $(basename "$_ep"): type $(cat "$_ep/type"), direction $(cat "$_ep/direction")," \
            "wMaxPacketSize $(cat "$_ep/wMaxPacketSize")"
    done
}

fovea_daemon_up() {
    fovead --config /etc/fovea/usb.toml > "$FOVEA_LOGS/fovead.log" 2>&1 &
    FOVEAD_PID=$!
    wait_for_line "$FOVEA_LOGS/fovead.log" "first frame published" 60 \
        || { cat "$FOVEA_LOGS/fovead.log"; return 1; }
    emu_log "fovead (pid $FOVEAD_PID) streams"
}

fovea_down() {
    # The daemon first (it stops the stream), then the device.
    for _p in $FOVEAD_PID $GADGET_PID; do
        kill -TERM "$_p" 2>/dev/null || true
        wait "$_p" 2>/dev/null || true
    done
    # The periodic stats lines would fill the tail during a long outage: the other lines
    # (warnings, reconnect attempts) first, then the newest stats line.
    echo "----- fovead log (last 25 lines other than stats)"
    grep -v ' | ffov ' "$FOVEA_LOGS/fovead.log" 2>/dev/null | tail -n 25
    echo "----- fovead's newest stats line"
    grep ' | ffov ' "$FOVEA_LOGS/fovead.log" 2>/dev/null | tail -n 1
    echo "----- fovea-gadget log (last 15 lines)"; tail -n 15 "$FOVEA_LOGS/gadget.log" 2>/dev/null
    echo "-----"
}
