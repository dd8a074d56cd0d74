#!/usr/bin/env bash
# Time to first frame: README command 1 (scripts/run-mock.sh) on a fresh clone of this
# checkout's HEAD (or REV), from the clone to fovead's first stats line, then stopped.
# The clone has no target/ (nothing built); crates already in ~/.cargo are not downloaded
# again, Debian packages already installed are not reinstalled (say so when you report it).
#
#   scripts/time-to-first-frame.sh [REV]     # prints "time_to_first_frame_s=N" last
#
# Keeps run-mock.sh's output in target/ttff/run-mock.log.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
rev=${1:-HEAD}
out="$repo/target/ttff"
mkdir -p "$out"
work=$(mktemp -d /tmp/fovea-ttff.XXXXXX)
pid=
cleanup() {
    if [[ -n $pid ]] && kill -0 "$pid" 2>/dev/null; then
        kill -INT -- "-$pid" 2>/dev/null || kill -INT "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT

start=$(date +%s.%N)
git clone -q --no-local "$repo" "$work/fovea"
git -C "$work/fovea" checkout -q "$rev"
echo "fresh clone of $(git -C "$work/fovea" rev-parse --short HEAD) in $work/fovea; running scripts/run-mock.sh ..." >&2
# Its own process group, so that the whole tree (cargo, then fovead) can be stopped.
env -u CARGO_TARGET_DIR -u RUSTC_WORKSPACE_WRAPPER -C "$work/fovea" \
    setsid scripts/run-mock.sh >"$out/run-mock.log" 2>&1 &
pid=$!
last=0
while ! grep -q "streaming |" "$out/run-mock.log" 2>/dev/null; do
    if ! kill -0 "$pid" 2>/dev/null; then
        echo "run-mock.sh ended before a stats line; its log ends:" >&2
        tail -20 "$out/run-mock.log" >&2
        exit 1
    fi
    now=$(date +%s)
    if (( now - last >= 60 )); then
        # Progress: the crate being compiled.
        echo "  $(awk -v s="$start" -v n="$now" 'BEGIN{printf "%4.0f s", n-s}') $(grep -E '^ *Compiling' "$out/run-mock.log" | tail -1 | sed 's/^ *//')" >&2
        last=$now
    fi
    sleep 1
done
end=$(date +%s.%N)
grep -m1 "streaming |" "$out/run-mock.log" | sed 's/\x1b\[[0-9;]*m//g' >&2
awk -v s="$start" -v e="$end" 'BEGIN{printf "time_to_first_frame_s=%.0f\n", e-s}'
