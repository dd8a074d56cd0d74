#!/bin/sh
# smoke-scenario.sh: guest-side smoke test of the emulated hardware (runs as
# /scenario.sh inside the VM; see smoke.sh for the host side). Checks that
#   * vivid created /dev/video0 (and, if /usr/bin/v4l2-probe is in the
#     initramfs, prints its capabilities/formats/crop and captures 3 frames),
#   * dummy_hcd registered the UDC dummy_udc.0 and its host-side root hub,
#   * a configfs + FunctionFS gadget can be created (ep0 appears).
set -eu
. /lib-guest.sh

[ -c /dev/video0 ] || emu_die "/dev/video0 missing (vivid not loaded?)"
emu_log "/dev/video0 present"
[ -e /sys/class/udc/dummy_udc.0 ] || emu_die "/sys/class/udc/dummy_udc.0 missing (dummy_hcd not loaded?)"
emu_log "UDC dummy_udc.0 present"
[ -c /dev/bus/usb/001/001 ] || emu_die "/dev/bus/usb/001/001 (dummy_hcd root hub) missing"
emu_log "usbfs node /dev/bus/usb/001/001 present"

if [ -x /usr/bin/v4l2-probe ]; then
    v4l2-probe /dev/video0 || emu_die "v4l2-probe failed"
fi

gadget_create 1209 0001 fovea "fovea mock sensor" EMU-0001 || emu_die "gadget_create failed"
[ -e /dev/ffs-fovea/ep0 ] || emu_die "/dev/ffs-fovea/ep0 missing"
emu_log "gadget g1 created, FunctionFS mounted: $(ls /dev/ffs-fovea | tr '\n' ' ')"
emu_log "UDC state (unbound, no descriptors yet): '$(cat /sys/kernel/config/usb_gadget/g1/UDC)'"
gadget_destroy || emu_die "gadget_destroy failed"
[ ! -e /sys/kernel/config/usb_gadget/g1 ] || emu_die "g1 still exists after gadget_destroy"
emu_log "gadget removed again"
emu_log "smoke OK"
