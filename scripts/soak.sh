#!/usr/bin/env bash
# A soak run: fovead on a configuration for a while, its memory and rates sampled, then one
# table per quarter of the run (RSS, fps, drops, damaged frames, timeouts, state).
#
#   scripts/soak.sh [SECONDS] [CONFIG]      default: 480 s, configs/default.toml (detector on)
#
# Builds the release binaries first; FOVEA_BIN=DIR uses the fovead in DIR instead (e.g.
# target/debug). A client (`fovea stat`) is attached the whole time, as in use. Exits non-zero
# when the daemon dies, RSS grows by more than 10 % from the first to the last quarter, or a
# quarter's FFoV rate is under 90 % of the configured one.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-480}
config=${2:-configs/default.toml}
bin=${FOVEA_BIN:-}
if [[ -z "$bin" ]]; then
  echo "soak: building the release binaries" >&2
  cargo build --release --locked -p fovea_daemon -p fovea_cli >&2
  bin=target/release
fi
work=$(mktemp -d)
trap 'kill "${stat_pid:-}" "${daemon_pid:-}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT
printf '[global]\nroot-path = "%s/iox2/"\nprefix = "soak%s_"\n' "$work" "$$" >"$work/iceoryx2.toml"
mkdir -p "$work/iox2"
# The configuration as given, its iceoryx2 domain replaced by a private one, stats every second.
python3 - "$config" "$work" >"$work/fovead.toml" <<'EOF'
import pathlib, re, sys
src, work = pathlib.Path(sys.argv[1]).resolve(), sys.argv[2]
text = src.read_text()
# Relative paths (models) stay relative to the original file's folder.
text = re.sub(r'"\.\./', '"' + str(src.parent.parent) + '/', text)
text = re.sub(r'(?ms)^\[services\].*?(?=^\[|\Z)', '', text)
text = re.sub(r'(?ms)^\[stats\].*?(?=^\[|\Z)', '', text)
text = re.sub(r'(?ms)^\[logging\].*?(?=^\[|\Z)', '', text)
print(text)
print(f'[services]\niceoryx2-config = "{work}/iceoryx2.toml"\n')
print('[stats]\ninterval-ms = 1000\nprint = true\n')
print('[logging]\nformat = "plain"\n')
EOF
"$bin/fovead" --check-config "$work/fovead.toml" >&2
FOVEA_LOG=info "$bin/fovead" --config "$work/fovead.toml" 2>"$work/daemon.log" &
daemon_pid=$!
sleep 3
"${bin}/fovea" stat --iceoryx2-config "$work/iceoryx2.toml" --interval 10 --json >"$work/stat.jsonl" 2>"$work/stat.err" &
stat_pid=$!
echo "soak: fovead pid $daemon_pid, $seconds s on $config" >&2
start=$SECONDS
: >"$work/rss.tsv"
while (( SECONDS - start < seconds )); do
  kill -0 "$daemon_pid" 2>/dev/null || { echo "soak: fovead died" >&2; tail -20 "$work/daemon.log" >&2; exit 1; }
  rss=$(awk '/^VmRSS/ {print $2}' "/proc/$daemon_pid/status")
  printf '%d\t%s\n' $((SECONDS - start)) "$rss" >>"$work/rss.tsv"
  if (( (SECONDS - start) % 60 == 0 )); then echo "soak: $((SECONDS - start)) s, RSS ${rss} kB" >&2; fi
  sleep 5
done
kill -TERM "$daemon_pid"; wait "$daemon_pid" || true
kill "$stat_pid" 2>/dev/null || true
python3 - "$work" "$seconds" <<'EOF'
import pathlib, re, sys
work, seconds = pathlib.Path(sys.argv[1]), int(sys.argv[2])
rss = [tuple(map(int, l.split())) for l in (work / "rss.tsv").read_text().split("\n") if l.strip()]
lines = [l for l in (work / "daemon.log").read_text().splitlines() if "| ffov " in l]
pat = re.compile(r": (\w+) \|.*ffov ([\d.]+) fps, roi ([\d.]+) fps \| seq (\d+) \| dropped (\d+) corrupt (\d+) timeouts (\d+)")
stats = [m.groups() for m in map(pat.search, lines) if m]
import tomllib
fps_cfg = tomllib.loads((work / "fovead.toml").read_text()).get("sensor", {}).get("fps", 30.0)
q = 4
print(f"| quarter | RSS MB min-max | FFoV fps mean | ROI fps mean | dropped | corrupt | timeouts | states |")
print("| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |")
fail = False
first_rss = last_rss = None
prev = (0, 0, 0)
for i in range(q):
    lo, hi = seconds * i / q, seconds * (i + 1) / q
    r = [kb for t, kb in rss if lo <= t < hi]
    s = stats[int(len(stats) * i / q): int(len(stats) * (i + 1) / q)]
    if not r or not s:
        continue
    ffov = sum(float(x[1]) for x in s) / len(s)
    roi = sum(float(x[2]) for x in s) / len(s)
    end = tuple(int(x) for x in s[-1][4:7])
    d = [e - p for e, p in zip(end, prev)]
    prev = end
    states = ",".join(sorted({x[0] for x in s}))
    print(f"| {i + 1} ({lo:.0f}-{hi:.0f} s) | {min(r) / 1024:.1f}-{max(r) / 1024:.1f} | {ffov:.1f} | {roi:.1f} | {d[0]} | {d[1]} | {d[2]} | {states} |")
    first_rss = first_rss or max(r)
    last_rss = max(r)
    if ffov < 0.9 * fps_cfg:
        fail = True
if first_rss and last_rss > 1.10 * first_rss:
    print(f"RSS grew from {first_rss / 1024:.1f} MB to {last_rss / 1024:.1f} MB")
    fail = True
sys.exit(1 if fail else 0)
EOF
