#!/bin/bash
# run-qemu.sh: boot Debian's stock kernel (from setup.sh) with an initramfs from
# build-initramfs.sh under qemu (TCG: KVM hangs on these hosts), stream the
# serial console to stdout and to a log file, and turn the guest's result line
# into an exit status.
#
# Usage:
#   run-qemu.sh --initrd FILE [--timeout SECONDS] [--log FILE] [--mem MB] [--smp N]
#               [--cache DIR] [--append "KERNEL ARGS"] [-- EXTRA QEMU ARGS...]
#     --timeout  wall-clock limit for qemu, default 240 s (then qemu is killed)
#     --log      console log, default <cache>/logs/qemu-<date>-<pid>.log
#     --mem/--smp  guest RAM (default 1024 MB) and CPUs (default 2)
#     --cache    where setup.sh put the kernel, default <repo>/target/emulated
#     --append   extra kernel command-line arguments
#
# Exit status: 0 when the log has the line "FOVEA-EMU-RESULT: PASS",
#              1 when it has "FOVEA-EMU-RESULT: FAIL rc=N",
#              2 when no result line was seen (timeout, kernel panic, qemu crash),
#              3 on usage or setup errors.
set -eu

die() { echo "run-qemu.sh: error: $*" >&2; exit 3; }
log() { echo "run-qemu.sh: $*"; }
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 3; }

here=$(cd "$(dirname "$0")" && pwd)
repo_root=$(cd "$here/../.." && pwd)

initrd="" timeout_s=240 logfile="" mem=1024 smp=2 cache_dir="$repo_root/target/emulated" append=""
extra=()
while [ "$#" -gt 0 ]; do
    case "$1" in
        --initrd) [ "$#" -ge 2 ] || die "--initrd needs a value"; initrd=$2; shift 2 ;;
        --timeout) [ "$#" -ge 2 ] || die "--timeout needs a value"; timeout_s=$2; shift 2 ;;
        --log) [ "$#" -ge 2 ] || die "--log needs a value"; logfile=$2; shift 2 ;;
        --mem) [ "$#" -ge 2 ] || die "--mem needs a value"; mem=$2; shift 2 ;;
        --smp) [ "$#" -ge 2 ] || die "--smp needs a value"; smp=$2; shift 2 ;;
        --cache) [ "$#" -ge 2 ] || die "--cache needs a value"; cache_dir=$2; shift 2 ;;
        --append) [ "$#" -ge 2 ] || die "--append needs a value"; append=$2; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        -h|--help) usage ;;
        *) echo "run-qemu.sh: error: unknown argument: $1" >&2; usage ;;
    esac
done
[ -n "$initrd" ] || die "--initrd FILE is required"
[ -f "$initrd" ] || die "initrd not found: $initrd"
for v in "$timeout_s" "$mem" "$smp"; do
    case "$v" in ''|*[!0-9]*) die "--timeout, --mem and --smp take whole numbers (got '$v')" ;; esac
done
command -v qemu-system-x86_64 >/dev/null 2>&1 || die "qemu-system-x86_64 not found (run tests/emulated/setup.sh)"
command -v timeout >/dev/null 2>&1 || die "timeout (coreutils) not found"

mapfile -t kernels < <(ls "$cache_dir"/kernel/boot/vmlinuz-* 2>/dev/null)
[ "${#kernels[@]}" -ge 1 ] || die "no kernel in $cache_dir/kernel/boot (run tests/emulated/setup.sh first)"
[ "${#kernels[@]}" -eq 1 ] || die "several kernels in $cache_dir/kernel/boot: ${kernels[*]}"
kernel=${kernels[0]}

if [ -z "$logfile" ]; then
    mkdir -p "$cache_dir/logs"
    logfile="$cache_dir/logs/qemu-$(date +%Y%m%d-%H%M%S)-$$.log"
fi
mkdir -p "$(dirname "$logfile")"
: > "$logfile" || die "cannot write log $logfile"

cmd=(qemu-system-x86_64 -accel tcg -m "$mem" -smp "$smp"
     -kernel "$kernel" -initrd "$initrd"
     -append "console=ttyS0 quiet panic=-1${append:+ $append}"
     -display none -serial stdio -monitor none -no-reboot
     ${extra[@]+"${extra[@]}"})
log "kernel: $kernel"
log "initrd: $initrd"
log "log: $logfile (timeout ${timeout_s}s)"
log "exec: ${cmd[*]}"

start=$(date +%s.%N)
set +e
# stdin from /dev/null: qemu must not put the caller's terminal into raw mode.
timeout -k 5 "$timeout_s" "${cmd[@]}" < /dev/null 2>&1 | tee -a "$logfile"
statuses=("${PIPESTATUS[@]}")
set -e
end=$(date +%s.%N)
qemu_rc=${statuses[0]}
elapsed=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')

clean=$(tr -d '\r' < "$logfile")
if printf '%s\n' "$clean" | grep -a -q -E '^FOVEA-EMU-RESULT: PASS[[:space:]]*$'; then
    log "PASS in ${elapsed}s (qemu start to exit)"
    exit 0
fi
fail_line=$(printf '%s\n' "$clean" | grep -a -E '^FOVEA-EMU-RESULT: FAIL' | tail -n 1 || true)
if [ -n "$fail_line" ]; then
    log "FAIL: guest reported '$fail_line' after ${elapsed}s; log: $logfile"
    exit 1
fi
case "$qemu_rc" in
    124|137) log "NO RESULT: qemu killed at the ${timeout_s}s timeout; log: $logfile" ;;
    *) if printf '%s\n' "$clean" | grep -a -q 'Kernel panic'; then
           log "NO RESULT: kernel panic (qemu rc=$qemu_rc, ${elapsed}s); log: $logfile"
       else
           log "NO RESULT: qemu exited with rc=$qemu_rc after ${elapsed}s without a FOVEA-EMU-RESULT line; log: $logfile"
       fi ;;
esac
exit 2
