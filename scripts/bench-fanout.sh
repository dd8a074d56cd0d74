#!/usr/bin/env bash
# One camera host, N remote subscribers (issue 16, item 7): the daemon and one camera-side
# fovea-bridge, then N remote `fovea-bridge --to-shm` sessions, each with its own shared-memory
# domain and a `fovea stat` client, all over loopback TCP. One row per (N, encoding): the worst
# remote's fps and latency, the camera-side bridge's CPU, and the bytes loopback carried.
#
#   scripts/bench-fanout.sh [SECONDS] [N ...]        default 15 s per row, N = 1 2 4
#
# Every process shares this machine's CPUs, so the remote sides compete with the camera side
# for them: the camera bridge's CPU and bytes are what a camera host pays per remote session;
# the remote fps are a lower bound for separate remote hosts. Needs the debug binaries
# (FOVEA_BIN, default target/debug; `cargo build --workspace --bins`). Loopback only.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-15}
shift || true
counts=("$@")
((${#counts[@]})) || counts=(1 2 4)
bin=${FOVEA_BIN:-target/debug}
for b in fovead fovea-bridge fovea; do
  [[ -x "$bin/$b" ]] || { echo "bench-fanout: $bin/$b missing: cargo build --workspace --bins" >&2; exit 1; }
done
work=$(mktemp -d)
port=$((20000 + RANDOM % 20000))
cleanup() {
  pkill -f "$work" 2>/dev/null || true
  sleep 0.5
  rm -f /dev/shm/fanout_*
  rm -rf "$work"
}
trap cleanup EXIT
domain() { # name -> config path
  mkdir -p "$work/$1/iox2"
  printf '[global]\nroot-path = "%s/%s/iox2/"\nprefix = "fanout_%s_"\n' "$work" "$1" "$1" >"$work/$1/iceoryx2.toml"
  echo "$work/$1/iceoryx2.toml"
}
cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
lo_bytes() { awk '$1 == "lo:" {print $10}' /proc/net/dev; }

cam=$(domain cam)
printf '[camera]\nname = "mock0"\n[stats]\nprint = false\n[services]\niceoryx2-config = "%s"\n' "$cam" >"$work/fovead.toml"
"$bin/fovead" --config "$work/fovead.toml" 2>"$work/daemon.log" &
sleep 2

row() { # n, label, camera-side options
  local n=$1 label=$2 opts=$3 pids=()
  port=$((port + 1))
  # shellcheck disable=SC2086
  "$bin/fovea-bridge" --iceoryx2-config "$cam" --listen "tcp/127.0.0.1:$port" --report 1000 $opts 2>"$work/send.log" &
  local s=$!
  for i in $(seq 1 "$n"); do
    local cfg; cfg=$(domain "r$n-$i")
    "$bin/fovea-bridge" --to-shm --iceoryx2-config "$cfg" --connect "tcp/127.0.0.1:$port" --report 1000 2>"$work/recv-$i.log" &
    pids+=($!)
  done
  sleep 4
  local c0 b0; c0=$(cpu_ticks "$s"); b0=$(lo_bytes)
  local stats=()
  for i in $(seq 1 "$n"); do
    "$bin/fovea" stat --camera mock0 --iceoryx2-config "$work/r$n-$i/iceoryx2.toml" \
      --interval "$seconds" --duration "$seconds" --json >"$work/stat-$i.json" 2>"$work/stat-$i.err" &
    stats+=($!)
  done
  wait "${stats[@]}" 2>/dev/null || true
  local c1 b1; c1=$(cpu_ticks "$s"); b1=$(lo_bytes)
  kill "${pids[@]}" "$s" 2>/dev/null || true
  wait "${pids[@]}" "$s" 2>/dev/null || true
  python3 - "$n" "$label" "$work" "$seconds" "$((c1 - c0))" "$(getconf CLK_TCK)" "$((b1 - b0))" <<'EOF'
import json, sys
n, enc, work, secs, ticks, hz, lo = int(sys.argv[1]), sys.argv[2], sys.argv[3], float(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]), int(sys.argv[7])
worst = {"ffov": [1e9, 0, 0], "roi": [1e9, 0, 0]}
for i in range(1, n + 1):
    lines = [l for l in open(f"{work}/stat-{i}.json").read().splitlines() if l.strip()]
    r = json.loads(lines[-1]) if lines else {"streams": []}
    for want in worst:
        s = next((s for s in r["streams"] if s["stream"] == want), None)
        w = worst[want]
        if s is None or not s.get("frames"):
            w[0] = 0.0
            continue
        w[0] = min(w[0], s["fps"])
        w[1] = max(w[1], s.get("latency_p50_ms") or 0)
        w[2] = max(w[2], s.get("latency_p99_ms") or 0)
cells = [f"{w[0]:.1f} fps, {w[1]:.0f} / {w[2]:.0f} ms" for w in worst.values()]
cpu = ticks / hz / secs * 100
print(f"| {n} | {enc} | {cells[0]} | {cells[1]} | {cpu:.0f} % | {lo * 8 / secs / 1e6:.0f} |", flush=True)
EOF
}

echo "loopback, $seconds s per row, $(nproc) CPUs shared by every process; worst remote of N"
echo
echo "| N remote sessions | frames | FFoV: fps, latency p50 / p99 | ROI: fps, latency p50 / p99 | camera bridge CPU (of one core) | loopback Mbit/s |"
echo "| ---: | --- | --- | --- | ---: | ---: |"
for n in "${counts[@]}"; do
  row "$n" raw ""
  row "$n" "JPEG 85" "--jpeg 85"
done
