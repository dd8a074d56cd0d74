# lib-guest.sh: shell helpers for scenarios running inside the emulated-hardware
# VM (build-initramfs.sh copies this file to /lib-guest.sh). Use from a scenario:
#
#     . /lib-guest.sh
#     gadget_create 1209 0001 fovea "fovea mock sensor" EMU-0001
#     my-ffs-device-program /dev/ffs-fovea &    # writes descriptors to ep0
#     wait_for_path /dev/ffs-fovea/ep1 10
#     udc_bind                                 # host side now enumerates it
#     ...
#     udc_unbind                               # hot-unplug; udc_bind again = replug
#
# Functions (all return non-zero with a message on stderr on failure):
#   emu_log MSG...                  print "scenario: MSG"
#   emu_die MSG...                  print "scenario: ERROR: MSG" and exit 1
#   gadget_create VID PID MANUFACTURER PRODUCT SERIAL
#                                   configfs gadget $EMU_GADGET (g1) with configuration c.1
#                                   linking functions/ffs.$EMU_FFS_NAME (fovea); mounts that
#                                   FunctionFS instance on $EMU_FFS_DIR (/dev/ffs-fovea).
#                                   VID/PID are hex, with or without 0x. Does NOT bind the UDC.
#   udc_bind                        bind the gadget to the first UDC in /sys/class/udc
#                                   (dummy_udc.0); needs the FunctionFS descriptors written first
#   udc_unbind                      unbind it (the host side sees a disconnect)
#   gadget_destroy                  unbind, unmount FunctionFS and remove the configfs gadget
#   wait_for_path PATH SECONDS      wait until PATH exists (polls every 0.1 s)
#   usb_host_device VID PID         print the /sys/bus/usb/devices/* dir of VID:PID (host side)

EMU_GADGET=${EMU_GADGET:-g1}
EMU_FFS_NAME=${EMU_FFS_NAME:-fovea}
EMU_FFS_DIR=${EMU_FFS_DIR:-/dev/ffs-fovea}
EMU_GADGET_DIR=/sys/kernel/config/usb_gadget/$EMU_GADGET

emu_log() { echo "scenario: $*"; }
emu_die() { echo "scenario: ERROR: $*" >&2; exit 1; }

_emu_err() { echo "lib-guest: $*" >&2; return 1; }

_emu_hex() { # 1209 / 0x1209 -> 0x1209
    case "$1" in
        0x*|0X*) echo "$1" ;;
        *) echo "0x$1" ;;
    esac
}

_emu_write() { # VALUE FILE
    printf '%s\n' "$1" > "$2" || _emu_err "cannot write '$1' to $2"
}

gadget_create() {
    [ "$#" -eq 5 ] || _emu_err "usage: gadget_create VID PID MANUFACTURER PRODUCT SERIAL" || return 1
    _emu_g=$EMU_GADGET_DIR
    [ -d /sys/kernel/config/usb_gadget ] \
        || _emu_err "/sys/kernel/config/usb_gadget missing (configfs not mounted or libcomposite not loaded)" \
        || return 1
    [ ! -e "$_emu_g" ] || _emu_err "gadget $_emu_g already exists" || return 1
    mkdir "$_emu_g" || _emu_err "mkdir $_emu_g failed" || return 1
    _emu_write "$(_emu_hex "$1")" "$_emu_g/idVendor" || return 1
    _emu_write "$(_emu_hex "$2")" "$_emu_g/idProduct" || return 1
    _emu_write 0x0200 "$_emu_g/bcdUSB" || return 1
    _emu_write 0x0100 "$_emu_g/bcdDevice" || return 1
    mkdir "$_emu_g/strings/0x409" || _emu_err "mkdir strings/0x409 failed" || return 1
    _emu_write "$3" "$_emu_g/strings/0x409/manufacturer" || return 1
    _emu_write "$4" "$_emu_g/strings/0x409/product" || return 1
    _emu_write "$5" "$_emu_g/strings/0x409/serialnumber" || return 1
    mkdir "$_emu_g/configs/c.1" || _emu_err "mkdir configs/c.1 failed" || return 1
    mkdir "$_emu_g/configs/c.1/strings/0x409" || return 1
    _emu_write "fovea" "$_emu_g/configs/c.1/strings/0x409/configuration" || return 1
    _emu_write 250 "$_emu_g/configs/c.1/MaxPower" || return 1
    mkdir "$_emu_g/functions/ffs.$EMU_FFS_NAME" \
        || _emu_err "mkdir functions/ffs.$EMU_FFS_NAME failed (usb_f_fs loaded?)" || return 1
    ln -s "$_emu_g/functions/ffs.$EMU_FFS_NAME" "$_emu_g/configs/c.1/" \
        || _emu_err "linking ffs.$EMU_FFS_NAME into c.1 failed" || return 1
    mkdir -p "$EMU_FFS_DIR" || return 1
    mount -t functionfs "$EMU_FFS_NAME" "$EMU_FFS_DIR" \
        || _emu_err "mount -t functionfs $EMU_FFS_NAME $EMU_FFS_DIR failed" || return 1
    [ -e "$EMU_FFS_DIR/ep0" ] || _emu_err "$EMU_FFS_DIR/ep0 missing after mount" || return 1
}

udc_bind() {
    _emu_udc=$(ls /sys/class/udc 2>/dev/null | head -n 1)
    [ -n "$_emu_udc" ] || _emu_err "no UDC in /sys/class/udc (dummy_hcd loaded?)" || return 1
    [ -d "$EMU_GADGET_DIR" ] || _emu_err "no gadget $EMU_GADGET_DIR (call gadget_create)" || return 1
    printf '%s\n' "$_emu_udc" > "$EMU_GADGET_DIR/UDC" \
        || _emu_err "binding $_emu_udc failed (FunctionFS descriptors written to $EMU_FFS_DIR/ep0 yet?)" \
        || return 1
}

udc_unbind() {
    [ -d "$EMU_GADGET_DIR" ] || _emu_err "no gadget $EMU_GADGET_DIR" || return 1
    printf '\n' > "$EMU_GADGET_DIR/UDC" || _emu_err "unbinding the UDC failed" || return 1
}

gadget_destroy() {
    [ -d "$EMU_GADGET_DIR" ] || return 0
    if [ -n "$(cat "$EMU_GADGET_DIR/UDC" 2>/dev/null)" ]; then udc_unbind || return 1; fi
    umount "$EMU_FFS_DIR" 2>/dev/null || true
    rm -f "$EMU_GADGET_DIR/configs/c.1/ffs.$EMU_FFS_NAME"
    rmdir "$EMU_GADGET_DIR/configs/c.1/strings/0x409" "$EMU_GADGET_DIR/configs/c.1" \
        "$EMU_GADGET_DIR/functions/ffs.$EMU_FFS_NAME" "$EMU_GADGET_DIR/strings/0x409" \
        "$EMU_GADGET_DIR" || _emu_err "removing $EMU_GADGET_DIR failed" || return 1
}

wait_for_path() {
    [ "$#" -eq 2 ] || _emu_err "usage: wait_for_path PATH SECONDS" || return 1
    _emu_n=$(($2 * 10))
    while [ ! -e "$1" ]; do
        [ "$_emu_n" -gt 0 ] || _emu_err "timed out after $2 s waiting for $1" || return 1
        _emu_n=$((_emu_n - 1))
        sleep 0.1
    done
}

usb_host_device() {
    [ "$#" -eq 2 ] || _emu_err "usage: usb_host_device VID PID" || return 1
    _emu_v=$(printf '%s' "${1#0x}" | tr 'A-F' 'a-f')
    _emu_p=$(printf '%s' "${2#0x}" | tr 'A-F' 'a-f')
    for _emu_d in /sys/bus/usb/devices/*; do
        [ -f "$_emu_d/idVendor" ] || continue
        if [ "$(cat "$_emu_d/idVendor")" = "$_emu_v" ] && [ "$(cat "$_emu_d/idProduct")" = "$_emu_p" ]; then
            echo "$_emu_d"
            return 0
        fi
    done
    return 1
}
