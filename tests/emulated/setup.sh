#!/bin/sh
# setup.sh [CACHE_DIR]
#
# Prepares the host for the emulated-hardware tests (see tests/emulated/README.md):
#   * installs qemu-system-x86, busybox-static and cpio with apt-get, but only
#     when one of qemu-system-x86_64 / busybox / cpio is missing (apt-get update
#     is run only if the first install attempt fails);
#   * looks up the current Debian kernel package that linux-image-amd64 depends
#     on (apt-cache depends; the version is never hard-coded), downloads it into
#     CACHE_DIR and extracts it with dpkg -x into CACHE_DIR/kernel.
# Idempotent: nothing is downloaded or extracted twice.
#
# CACHE_DIR defaults to <repo root>/target/emulated.
# Needs root (for apt-get) only when packages are missing.
set -eu

die() { echo "setup.sh: error: $*" >&2; exit 1; }
log() { echo "setup.sh: $*"; }

here=$(cd "$(dirname "$0")" && pwd)
repo_root=$(cd "$here/../.." && pwd)

case "${1:-}" in
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
esac
[ "$#" -le 1 ] || die "usage: setup.sh [CACHE_DIR]"
cache_dir=${1:-"$repo_root/target/emulated"}
mkdir -p "$cache_dir" || die "cannot create cache dir $cache_dir"
cache_dir=$(cd "$cache_dir" && pwd)

# --- host tools --------------------------------------------------------------
busybox_ok() {
    # We need a *static* busybox: it is copied into the initramfs as is.
    for b in /bin/busybox /usr/bin/busybox; do
        if [ -x "$b" ] && ! ldd "$b" >/dev/null 2>&1; then return 0; fi
    done
    return 1
}
missing=""
command -v qemu-system-x86_64 >/dev/null 2>&1 || missing="$missing qemu-system-x86_64"
command -v cpio >/dev/null 2>&1 || missing="$missing cpio"
busybox_ok || missing="$missing busybox(static)"
command -v dpkg >/dev/null 2>&1 || die "dpkg not found: this script needs a Debian-based host"
command -v apt-get >/dev/null 2>&1 || die "apt-get not found: this script needs a Debian-based host"

if [ -n "$missing" ]; then
    log "missing:$missing -> installing qemu-system-x86 busybox-static cpio"
    sudo=""
    if [ "$(id -u)" != 0 ]; then
        command -v sudo >/dev/null 2>&1 || die "installing packages needs root or sudo (missing:$missing)"
        sudo="sudo"
    fi
    pkgs="qemu-system-x86 busybox-static cpio"
    # shellcheck disable=SC2086
    if ! $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $pkgs; then
        log "apt-get install failed; running apt-get update and retrying"
        $sudo apt-get update || die "apt-get update failed"
        # shellcheck disable=SC2086
        $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $pkgs \
            || die "apt-get install $pkgs failed"
    fi
    command -v qemu-system-x86_64 >/dev/null 2>&1 || die "qemu-system-x86_64 still missing after install"
    busybox_ok || die "no static busybox after installing busybox-static"
else
    log "host tools present: qemu-system-x86_64, static busybox, cpio"
fi

# --- kernel package ---------------------------------------------------------
kpkg_lookup() {
    apt-cache depends linux-image-amd64 2>/dev/null \
        | sed -n 's/^ *Depends: *\(linux-image-[0-9][^ ]*\).*/\1/p' | head -n 1
}
kpkg=$(kpkg_lookup)
if [ -z "$kpkg" ]; then
    log "apt-cache knows no linux-image-amd64 dependency; running apt-get update"
    apt-get update || die "apt-get update failed"
    kpkg=$(kpkg_lookup)
fi
[ -n "$kpkg" ] || die "could not determine the kernel package from 'apt-cache depends linux-image-amd64'"
log "kernel package: $kpkg"

kernel_dir="$cache_dir/kernel"
stamp="$kernel_dir/.extracted-from"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$kpkg" ] \
        && ls "$kernel_dir"/boot/vmlinuz-* >/dev/null 2>&1; then
    log "already extracted: $kernel_dir ($kpkg)"
else
    deb=$(ls "$cache_dir/${kpkg}"_*.deb 2>/dev/null | head -n 1 || true)
    if [ -z "$deb" ]; then
        log "downloading $kpkg into $cache_dir"
        if ! (cd "$cache_dir" && apt-get download "$kpkg"); then
            log "apt-get download failed; running apt-get update and retrying"
            apt-get update || die "apt-get update failed"
            (cd "$cache_dir" && apt-get download "$kpkg") || die "apt-get download $kpkg failed"
        fi
        deb=$(ls "$cache_dir/${kpkg}"_*.deb 2>/dev/null | head -n 1 || true)
        [ -n "$deb" ] || die "downloaded package file for $kpkg not found in $cache_dir"
    else
        log "using cached $deb"
    fi
    log "extracting $deb into $kernel_dir"
    rm -rf "$kernel_dir"
    mkdir -p "$kernel_dir"
    dpkg -x "$deb" "$kernel_dir" || die "dpkg -x $deb failed"
    ls "$kernel_dir"/boot/vmlinuz-* >/dev/null 2>&1 || die "no boot/vmlinuz-* in $deb"
    echo "$kpkg" > "$stamp"
fi
log "kernel: $(ls "$kernel_dir"/boot/vmlinuz-* | head -n 1)"
log "modules: $(ls -d "$kernel_dir"/lib/modules/* | head -n 1)"
log "done (cache: $cache_dir)"
