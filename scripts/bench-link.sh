#!/usr/bin/env bash
# fovea-bridge over an emulated radio link, side by side with the full-resolution frames a user
# would send without foveation (issue 16, item 3). Two network namespaces joined by a veth pair,
# `tc netem` on both ends; the daemon and the camera-side bridge in one, the remote bridge and a
# `fovea stat` client in the other. One row per configuration: the remote client's fps and
# capture-to-receipt latency, and the bytes the link carried.
#
#   sudo scripts/bench-link.sh [SECONDS]        default 20 s per configuration
#
# Link: RATE (default 20mbit), DELAY (40ms), LOSS (1%) in the environment. With a kernel that
# lacks netem: the rate through tbf, the loss through nftables (`nft`, Debian's nftables), the
# delay through scripts/delay-relay.py, and the output says so (nftables and ethtool are
# Debian's packages of those names). Needs root, iproute2
# and the debug binaries (FOVEA_BIN, default target/debug; `cargo build --workspace --bins`).
# Only the namespaces' own addresses are used; both are removed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
rate=${RATE:-20mbit} delay=${DELAY:-40ms} loss=${LOSS:-1%}
bin=${FOVEA_BIN:-target/debug}
[[ $(id -u) -eq 0 ]] || { echo "bench-link: needs root (network namespaces)" >&2; exit 1; }
for b in fovead fovea-bridge fovea; do
  [[ -x "$bin/$b" ]] || { echo "bench-link: $bin/$b missing: cargo build --workspace --bins" >&2; exit 1; }
done
a=fovea-bench-a b=fovea-bench-b
work=$(mktemp -d)
cleanup() {
  pkill -f "$work" 2>/dev/null || true
  sleep 0.5
  ip netns del "$a" 2>/dev/null || true
  ip netns del "$b" 2>/dev/null || true
  rm -f /dev/shm/bench_a_* /dev/shm/bench_b_*
  rm -rf "$work"
}
trap cleanup EXIT
ip netns add "$a"; ip netns add "$b"
ip link add veth-fa netns "$a" type veth peer name veth-fb netns "$b"
ip -n "$a" addr add 10.231.9.1/24 dev veth-fa; ip -n "$b" addr add 10.231.9.2/24 dev veth-fb
for ns in "$a" "$b"; do ip -n "$ns" link set lo up; done
ip -n "$a" link set veth-fa up; ip -n "$b" link set veth-fb up
shaping="rate $rate, delay $delay each way, loss $loss each way (netem)"
relay=""
if ! tc -n "$a" qdisc add dev veth-fa root netem rate "$rate" delay "$delay" loss "$loss" limit 1000 2>/dev/null; then
  # Kernels built without sch_netem (this project's 2-core machines: 6.18-fc): the rate through
  # a token bucket (tbf) on both ends, the loss as packets dropped at random by nftables on both
  # ends, the delay by a userspace relay (scripts/delay-relay.py) that holds every chunk of the
  # TCP stream for DELAY in each direction. The table's heading says which.
  tc -n "$a" qdisc add dev veth-fa root tbf rate "$rate" burst 64kbit latency 400ms
  tc -n "$b" qdisc add dev veth-fb root tbf rate "$rate" burst 64kbit latency 400ms
  shaping="rate $rate each way (tbf; no netem in this kernel)"
  per_mille=$(python3 -c 'import sys; print(round(float(sys.argv[1].rstrip("%")) * 10))' "$loss")
  if command -v nft >/dev/null && ((per_mille > 0)); then
    for side in "$a:veth-fa" "$b:veth-fb"; do
      ns=${side%%:*} dev=${side#*:}
      # Dropped where they arrive, one rule decision per wire packet: without receive offload
      # (GRO) nothing merges the packets before the input hook.
      ip netns exec "$ns" ethtool -K "$dev" tso off gso off gro off >/dev/null 2>&1 ||
        echo "bench-link: ethtool missing or refused: the loss applies to offload super-packets" >&2
      ip netns exec "$ns" nft add table inet fovea_loss
      ip netns exec "$ns" nft add chain inet fovea_loss in '{ type filter hook input priority 0; }'
      ip netns exec "$ns" nft add rule inet fovea_loss in iifname "$dev" numgen random mod 1000 lt "$per_mille" counter drop
    done
    shaping="$shaping, loss $loss each way (nftables drops arriving packets at random)"
  else
    shaping="$shaping, no loss (nft missing: apt-get install nftables)"
  fi
  delay_ms=$(python3 -c 'import sys; print(float(sys.argv[1].rstrip("ms")))' "$delay")
  relay="tcp/127.0.0.1:7448"
  shaping="$shaping, delay $delay each way (a userspace TCP relay: TCP sees only its own hop's round trip)"
else
  tc -n "$b" qdisc add dev veth-fb root netem rate "$rate" delay "$delay" loss "$loss" limit 1000
fi
for side in a b; do
  mkdir -p "$work/$side/iox2"
  printf '[global]\nroot-path = "%s/%s/iox2/"\nprefix = "bench_%s_"\n' "$work" "$side" "$side" >"$work/$side/iceoryx2.toml"
done

run() { # name, daemon [streams] section, camera-side bridge options
  local name=$1 streams=$2 opts=$3
  printf '[camera]\nname = "mock0"\n[stats]\nprint = false\n%s\n[services]\niceoryx2-config = "%s/a/iceoryx2.toml"\n' \
    "$streams" "$work" >"$work/fovead.toml"
  ip netns exec "$a" "$bin/fovead" --config "$work/fovead.toml" 2>"$work/daemon.log" &
  local d=$!
  sleep 2
  # shellcheck disable=SC2086
  ip netns exec "$a" "$bin/fovea-bridge" --iceoryx2-config "$work/a/iceoryx2.toml" --listen tcp/10.231.9.1:7447 --report 1000 $opts 2>"$work/send.log" &
  local s=$!
  local q=""
  if [[ -n "$relay" ]]; then
    ip netns exec "$b" python3 scripts/delay-relay.py 127.0.0.1:7448 10.231.9.1:7447 "$delay_ms" "$work" 2>"$work/relay.log" &
    q=$!
    sleep 0.5
  fi
  ip netns exec "$b" "$bin/fovea-bridge" --to-shm --iceoryx2-config "$work/b/iceoryx2.toml" --connect "${relay:-tcp/10.231.9.1:7447}" --report 1000 2>"$work/recv.log" &
  local r=$!
  sleep 4
  local tx0; tx0=$(ip -n "$a" -s -j link show dev veth-fa | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["stats64"]["tx"]["bytes"])')
  ip netns exec "$b" "$bin/fovea" stat --camera mock0 --iceoryx2-config "$work/b/iceoryx2.toml" \
    --interval "$seconds" --duration "$seconds" --json >"$work/stat.json" 2>"$work/stat.err" || true
  local tx1; tx1=$(ip -n "$a" -s -j link show dev veth-fa | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["stats64"]["tx"]["bytes"])')
  [[ -n "${KEEP_LOGS:-}" ]] && { mkdir -p "$KEEP_LOGS/$name"; cp "$work"/*.log "$work"/stat.* "$KEEP_LOGS/$name/" 2>/dev/null || true; }
  kill "$r" "$s" "$d" $q 2>/dev/null || true
  wait "$r" "$s" "$d" $q 2>/dev/null || true
  python3 - "$name" "$work/stat.json" "$tx0" "$tx1" "$seconds" <<'EOF'
import json, sys
name, path, tx0, tx1, secs = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
lines = [l for l in open(path).read().splitlines() if l.strip()]
r = json.loads(lines[-1]) if lines else {"streams": []}
cells = []
for want in ("ffov", "roi"):
    s = next((s for s in r["streams"] if s["stream"] == want), None)
    if s is None or not s.get("frames"):
        cells.append("-")
    else:
        p50, p99 = s.get("latency_p50_ms"), s.get("latency_p99_ms")
        cells.append(f"{s['fps']:.1f} fps, {p50:.0f} / {p99:.0f} ms")
mbps = (tx1 - tx0) * 8 / secs / 1e6
print(f"| {name} | {cells[0]} | {cells[1]} | {mbps:.2f} |", flush=True)
EOF
}

echo "link: $shaping; $seconds s per row; fovea stat on the remote host"
echo
echo "| what is sent | remote FFoV: fps, latency p50 / p99 | remote ROI: fps, latency p50 / p99 | link Mbit/s |"
echo "| --- | --- | --- | ---: |"
full='[streams]
mode = "spatial"
ffov-scale = 1.0'
run "foveated (FFoV 480x270 + ROI 480x270, 1/8), raw" "" ""
run "foveated, JPEG 85" "" "--jpeg 85"
run "full resolution 1920x1080, JPEG 85" "$full" "--jpeg 85"
run "full resolution 1920x1080, raw" "$full" ""
if [[ -n "$relay" ]] && command -v nft >/dev/null; then
  for side in "$a:veth-fa" "$b:veth-fb"; do
    ns=${side%%:*} dev=${side#*:}
    dropped=$(ip netns exec "$ns" nft list chain inet fovea_loss in 2>/dev/null | grep -o 'packets [0-9]*' | awk '{s += $2} END {print s + 0}')
    got=$(ip -n "$ns" -s -j link show dev "$dev" | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["stats64"]["rx"]["packets"])')
    echo "loss into $dev: nftables dropped $dropped of the $got packets that arrived"
  done
fi
