#!/bin/bash
# build-initramfs.sh: build an uncompressed initramfs (newc cpio) that boots Debian's
# stock kernel (fetched by setup.sh) into a busybox userland with emulated
# hardware loaded -- vivid (V4L2 capture at /dev/video0) and dummy_hcd +
# configfs + FunctionFS (usb_f_fs, libcomposite) -- runs one scenario script
# under a timeout, prints exactly one line
#     FOVEA-EMU-RESULT: PASS          (scenario exited 0)
#     FOVEA-EMU-RESULT: FAIL rc=N     (otherwise)
# and powers the VM off. Boot it with run-qemu.sh.
#
# Usage:
#   build-initramfs.sh --out FILE.cpio --scenario GUEST_SCRIPT
#                      [--bin HOST_PATH[:GUEST_PATH]]...  (default GUEST_PATH /usr/bin/NAME;
#                                                          ldd libraries + loader copied too)
#                      [--file HOST_PATH:GUEST_PATH]...    (file or directory, copied as is)
#                      [--module NAME]...                  (extra kernel modules, deps resolved)
#                      [--vivid-opts "OPTS"]               (default: DEFAULT_VIVID_OPTS below)
#                      [--scenario-timeout SECONDS]        (default 120)
#                      [--cache DIR]                       (default <repo>/target/emulated)
#
# In the guest: the scenario is /scenario.sh (run with /bin/sh), lib-guest.sh is
# /lib-guest.sh, PATH=/usr/sbin:/usr/bin:/sbin:/bin, HOME=/tmp; /dev (devtmpfs,
# including /dev/bus/usb/BBB/DDD), /dev/shm, /tmp, /run (tmpfs), /proc, /sys and
# /sys/kernel/config (configfs) are mounted. Kernel modules are loaded with
# insmod in an order computed from each module's modinfo "depends=" string
# (compressed .ko.xz/.ko.zst/.ko.gz are decompressed on the host).
set -eu

# vivid: one instance, one video-capture node (/dev/video0), two inputs:
#   input 0 = HDMI   (crop/compose/scaler via the selection API, DV timings)
#   input 1 = webcam (discrete frame sizes; vivid refuses selection on webcam inputs)
# input_types has two bits per input: 0=webcam 1=TV 2=S-Video 3=HDMI.
DEFAULT_VIVID_OPTS="n_devs=1 node_types=0x1 num_inputs=2 input_types=0x03"
BASE_MODULES="vivid dummy_hcd usbcore udc_core configfs libcomposite usb_f_fs"

die() { echo "build-initramfs.sh: error: $*" >&2; exit 1; }
log() { echo "build-initramfs.sh: $*"; }
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 2; }

here=$(cd "$(dirname "$0")" && pwd)
repo_root=$(cd "$here/../.." && pwd)

out="" scenario="" cache_dir="$repo_root/target/emulated"
vivid_opts=$DEFAULT_VIVID_OPTS scenario_timeout=120
bins=() files=() extra_modules=()
while [ "$#" -gt 0 ]; do
    case "$1" in
        --out) [ "$#" -ge 2 ] || die "--out needs a value"; out=$2; shift 2 ;;
        --scenario) [ "$#" -ge 2 ] || die "--scenario needs a value"; scenario=$2; shift 2 ;;
        --bin) [ "$#" -ge 2 ] || die "--bin needs a value"; bins+=("$2"); shift 2 ;;
        --file) [ "$#" -ge 2 ] || die "--file needs a value"; files+=("$2"); shift 2 ;;
        --module) [ "$#" -ge 2 ] || die "--module needs a value"; extra_modules+=("$2"); shift 2 ;;
        --vivid-opts) [ "$#" -ge 2 ] || die "--vivid-opts needs a value"; vivid_opts=$2; shift 2 ;;
        --scenario-timeout) [ "$#" -ge 2 ] || die "--scenario-timeout needs a value"
            scenario_timeout=$2; shift 2 ;;
        --cache) [ "$#" -ge 2 ] || die "--cache needs a value"; cache_dir=$2; shift 2 ;;
        -h|--help) usage ;;
        *) echo "build-initramfs.sh: error: unknown argument: $1" >&2; usage ;;
    esac
done
[ -n "$out" ] || die "--out FILE.cpio is required"
[ -n "$scenario" ] || die "--scenario GUEST_SCRIPT is required"
[ -f "$scenario" ] || die "scenario script not found: $scenario"
case "$scenario_timeout" in ''|*[!0-9]*) die "--scenario-timeout must be a whole number of seconds" ;; esac

for tool in cpio gzip find ldd; do
    command -v "$tool" >/dev/null 2>&1 || die "$tool not found (run tests/emulated/setup.sh)"
done

# --- inputs from setup.sh --------------------------------------------------
kernel_dir="$cache_dir/kernel"
[ -d "$kernel_dir/lib/modules" ] || die "no kernel in $kernel_dir (run tests/emulated/setup.sh first)"
mapfile -t moddirs < <(ls -d "$kernel_dir"/lib/modules/*/ 2>/dev/null)
[ "${#moddirs[@]}" -eq 1 ] || die "expected exactly one lib/modules/<version> in $kernel_dir, found ${#moddirs[@]}"
moddir=${moddirs[0]%/}
kver=$(basename "$moddir")

busybox=""
for b in /bin/busybox /usr/bin/busybox /usr/sbin/busybox; do
    if [ -x "$b" ] && ! ldd "$b" >/dev/null 2>&1; then busybox=$b; break; fi
done
[ -n "$busybox" ] || die "no static busybox found (install busybox-static; run tests/emulated/setup.sh)"

stage=$(mktemp -d "${TMPDIR:-/tmp}/fovea-initramfs.XXXXXX")
trap 'rm -rf "$stage"' EXIT

# --- skeleton: merged-/usr layout like the host, busybox and its applets ---
mkdir -p "$stage"/{usr/bin,usr/sbin,usr/lib,usr/lib64,dev,proc,sys,tmp,run,root,etc,mnt,var}
ln -s usr/bin "$stage/bin"
ln -s usr/sbin "$stage/sbin"
ln -s usr/lib "$stage/lib"
ln -s usr/lib64 "$stage/lib64"
chmod 1777 "$stage/tmp"
cp "$busybox" "$stage/usr/bin/busybox"
n_applets=0
while IFS= read -r applet; do
    [ -n "$applet" ] || continue
    mkdir -p "$stage/$(dirname "$applet")"
    if [ ! -e "$stage/$applet" ] && [ ! -L "$stage/$applet" ]; then
        ln -s /usr/bin/busybox "$stage/$applet"
        n_applets=$((n_applets + 1))
    fi
done < <("$busybox" --list-full)
log "busybox: $busybox ($n_applets applet links)"
printf 'root:x:0:0:root:/tmp:/bin/sh\n' > "$stage/etc/passwd"
printf 'root:x:0:\n' > "$stage/etc/group"

# --- kernel modules, in dependency order -----------------------------------
declare -A modpath=() visiting=() done_mod=() builtin=()
norm() { printf '%s' "${1//-/_}"; }
while IFS= read -r f; do
    b=$(basename "$f"); b=${b%.xz}; b=${b%.zst}; b=${b%.gz}; b=${b%.ko}
    modpath[$(norm "$b")]=$f
done < <(find "$moddir" \( -name '*.ko' -o -name '*.ko.xz' -o -name '*.ko.zst' -o -name '*.ko.gz' \) -type f)
[ "${#modpath[@]}" -gt 0 ] || die "no kernel modules found under $moddir"
if [ -f "$moddir/modules.builtin" ]; then
    while IFS= read -r f; do
        b=$(basename "$f" .ko); builtin[$(norm "$b")]=1
    done < "$moddir/modules.builtin"
fi

mkdir -p "$stage/usr/lib/modules/fovea-emu"
order=()
# Copies (decompressing) module $1 into the staging dir; prints its depends=.
stage_module() {
    local name=$1 src=${modpath[$1]} dst="$stage/usr/lib/modules/fovea-emu/$1.ko"
    case "$src" in
        *.xz) command -v xz >/dev/null || die "xz needed to decompress $src"; xz -dc "$src" > "$dst" ;;
        *.zst) command -v zstd >/dev/null || die "zstd needed to decompress $src"; zstd -qdc "$src" > "$dst" ;;
        *.gz) gzip -dc "$src" > "$dst" ;;
        *) cp "$src" "$dst" ;;
    esac
}
resolve() {
    local name dep deps
    name=$(norm "$1")
    [ -z "${done_mod[$name]:-}" ] || return 0
    if [ -z "${modpath[$name]:-}" ]; then
        [ -n "${builtin[$name]:-}" ] && { done_mod[$name]=1; return 0; }
        die "kernel module '$name' not found in $moddir (nor built in)"
    fi
    [ -z "${visiting[$name]:-}" ] || die "dependency cycle at module '$name'"
    visiting[$name]=1
    stage_module "$name"
    deps=$(tr '\0' '\n' < "$stage/usr/lib/modules/fovea-emu/$name.ko" | sed -n 's/^depends=//p' | head -n 1)
    local IFS=,
    for dep in $deps; do
        [ -n "$dep" ] && resolve "$dep"
    done
    unset "visiting[$name]"
    done_mod[$name]=1
    order+=("$name")
}
for m in $BASE_MODULES ${extra_modules[@]+"${extra_modules[@]}"}; do resolve "$m"; done
{
    for m in "${order[@]}"; do
        if [ "$m" = vivid ]; then printf '%s %s\n' "$m" "$vivid_opts"; else printf '%s\n' "$m"; fi
    done
} > "$stage/etc/fovea-emu-modules"
log "modules ($kver, load order): ${order[*]}"
log "vivid options: $vivid_opts"

# --- binaries and their shared libraries -----------------------------------
copy_file() { # HOST GUEST
    local src=$1 dst=$stage$2
    mkdir -p "$(dirname "$dst")"
    rm -f "$dst"   # may be a busybox applet link
    cp -L "$src" "$dst"
}
declare -A libs_done=()
for spec in ${bins[@]+"${bins[@]}"}; do
    host=${spec%%:*}
    if [ "$host" = "$spec" ]; then guest=/usr/bin/$(basename "$host"); else guest=${spec#*:}; fi
    [ -f "$host" ] || die "--bin: file not found: $host"
    [ -x "$host" ] || die "--bin: not executable: $host"
    case "$guest" in /*) ;; *) die "--bin: guest path must be absolute: $guest" ;; esac
    copy_file "$host" "$guest"
    chmod 755 "$stage$guest"
    log "bin: $host -> $guest"
    if ldd_out=$(ldd "$host" 2>&1); then
        if printf '%s\n' "$ldd_out" | grep -q 'not found'; then
            die "--bin $host: missing shared libraries:
$(printf '%s\n' "$ldd_out" | grep 'not found')"
        fi
        while IFS= read -r lib; do
            [ -n "$lib" ] || continue
            [ -z "${libs_done[$lib]:-}" ] || continue
            libs_done[$lib]=1
            copy_file "$lib" "$lib"
            log "  lib: $lib"
        done < <(printf '%s\n' "$ldd_out" | sed -n -e 's/^[[:space:]]*[^ ]* => \(\/[^ ]*\) (0x.*/\1/p' \
                                                  -e 's/^[[:space:]]*\(\/[^ ]*\) (0x.*/\1/p')
    else
        log "  (statically linked)"
    fi
done

for spec in ${files[@]+"${files[@]}"}; do
    case "$spec" in *:*) ;; *) die "--file needs HOST_PATH:GUEST_PATH, got: $spec" ;; esac
    host=${spec%%:*} guest=${spec#*:}
    [ -e "$host" ] || die "--file: not found: $host"
    case "$guest" in /*) ;; *) die "--file: guest path must be absolute: $guest" ;; esac
    mkdir -p "$(dirname "$stage$guest")"
    rm -rf "$stage$guest"
    cp -RL "$host" "$stage$guest"
    log "file: $host -> $guest"
done

# --- scenario, guest library, init -----------------------------------------
cp "$scenario" "$stage/scenario.sh"; chmod 755 "$stage/scenario.sh"
cp "$here/lib-guest.sh" "$stage/lib-guest.sh"; chmod 644 "$stage/lib-guest.sh"
log "scenario: $scenario -> /scenario.sh (timeout ${scenario_timeout}s)"
printf 'SCENARIO_TIMEOUT=%s\n' "$scenario_timeout" > "$stage/etc/fovea-emu.conf"

cat > "$stage/init" <<'INIT'
#!/bin/sh
# /init generated by tests/emulated/build-initramfs.sh
export PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/tmp
. /etc/fovea-emu.conf

finish() {
    sync
    echo
    if [ "$1" = 0 ]; then echo "FOVEA-EMU-RESULT: PASS"; else echo "FOVEA-EMU-RESULT: FAIL rc=$1"; fi
    poweroff -f
    echo o > /proc/sysrq-trigger
    sleep 10
}

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs -o mode=0755 devtmpfs /dev 2>/dev/null || true  # may be automounted already
mkdir -p /dev/shm /dev/pts
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
mount -t tmpfs -o mode=1777 tmpfs /tmp
mount -t tmpfs -o mode=0755 tmpfs /run
mount -t devpts devpts /dev/pts 2>/dev/null || true
ln -sf /proc/self/fd /dev/fd 2>/dev/null || true
echo "init: kernel $(uname -r), $(nproc) cpu(s), $(sed -n 's/MemTotal: *//p' /proc/meminfo) RAM"

mod_fail=""
while read -r name opts; do
    [ -n "$name" ] || continue
    # shellcheck disable=SC2086 # opts is a list of key=value words
    if ! insmod "/lib/modules/fovea-emu/$name.ko" $opts; then
        echo "init: ERROR: insmod $name $opts failed"
        mod_fail="$mod_fail $name"
    fi
done < /etc/fovea-emu-modules
mount -t configfs configfs /sys/kernel/config || echo "init: ERROR: cannot mount configfs"

echo "init: modules: $(cut -d' ' -f1 /proc/modules | tr '\n' ' ')"
echo "init: video nodes: $(ls /dev/video* 2>/dev/null | tr '\n' ' ')"
echo "init: udc: $(ls /sys/class/udc 2>/dev/null | tr '\n' ' ')"
echo "init: usb: $(find /dev/bus/usb -type c 2>/dev/null | tr '\n' ' ')"
if [ -n "$mod_fail" ]; then
    echo "init: ERROR: module(s) failed to load:$mod_fail; not running the scenario"
    finish 254
fi

echo "init: running /scenario.sh (timeout ${SCENARIO_TIMEOUT}s)"
cd /
timeout "$SCENARIO_TIMEOUT" /bin/sh /scenario.sh
rc=$?
[ "$rc" = 143 ] && echo "init: scenario timed out after ${SCENARIO_TIMEOUT}s (or got SIGTERM)"
echo "init: scenario exited with $rc"
finish "$rc"
INIT
chmod 755 "$stage/init"

# --- pack ---------------------------------------------------------------------
mkdir -p "$(dirname "$out")"
tmp_out="$out.tmp.$$"
# Uncompressed: the kernel takes a plain cpio, and inflating ~130 MB costs seconds on the host
# and more in a TCG guest, while the image only travels from a file into the guest's memory.
(cd "$stage" && find . -mindepth 1 | LC_ALL=C sort | cpio --quiet -o -H newc -R 0:0) > "$tmp_out" \
    || { rm -f "$tmp_out"; die "packing the cpio archive failed"; }
mv "$tmp_out" "$out"
log "wrote $out ($(du -h "$out" | cut -f1))"
