#!/usr/bin/env bash
# Runs each cargo-fuzz target (fuzz/) for a fixed time and prints, per target, the executions
# and the crashes found:
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     (default 60 s; every target)
#
# Targets: usb_packet (the USB protocol's decoders), config (the daemon's configuration parser),
# replay_y4m and replay_image (the replay sensor on a .y4m file, on a PNG or JPEG frame). Each
# starts from its committed seeds (fuzz/seeds/TARGET) and what earlier runs kept
# (fuzz/corpus/TARGET, not committed). A crash leaves its input in fuzz/artifacts/TARGET/ and
# makes the script exit 1: turn each into a regression test next to the code it broke.
#
# Needs the nightly toolchain (rustup) and cargo-fuzz 0.13.2 (installed when missing). Not part
# of scripts/test.sh: fuzzing for a fixed time is a campaign, not a test.
set -euo pipefail
cd "$(dirname "$0")/.."

secs=${1:-60}
[[ $# -gt 0 ]] && shift
case "$secs" in ''|*[!0-9]*) echo "fuzz.sh: SECONDS_PER_TARGET must be a whole number, got '$secs'" >&2; exit 2 ;; esac
all=(usb_packet config replay_y4m replay_image)
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || targets=("${all[@]}")
for t in "${targets[@]}"; do
  [[ " ${all[*]} " == *" $t "* ]] || { echo "fuzz.sh: unknown target '$t' (${all[*]})" >&2; exit 2; }
done

rustup toolchain list | grep -q '^nightly' \
  || { echo "fuzz.sh: needs the nightly toolchain: rustup toolchain install nightly" >&2; exit 2; }
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz.sh: installing cargo-fuzz 0.13.2" >&2
  cargo install cargo-fuzz --version 0.13.2 --locked
fi

echo "fuzz.sh: building the targets (nightly, AddressSanitizer, optimised)" >&2
(cd fuzz && cargo +nightly fuzz build -O)

logs=fuzz/target/logs
mkdir -p "$logs"
crashed=0
rows=()
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  before=$(find "fuzz/artifacts/$t" -type f | wc -l)
  echo "fuzz.sh: $t for $secs s (log $logs/$t.log)" >&2
  rc=0
  (cd fuzz && cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
      -max_total_time="$secs" -print_final_stats=1 -artifact_prefix="artifacts/$t/") \
      >"$logs/$t.log" 2>&1 || rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$logs/$t.log" | grep -o '[0-9]*$' | tail -1)
  per_s=$(grep -o 'exec/s: *[0-9]*' "$logs/$t.log" | grep -o '[0-9]*$' | tail -1)
  corpus=$(find "fuzz/corpus/$t" -type f | wc -l)
  found=$(( $(find "fuzz/artifacts/$t" -type f | wc -l) - before ))
  if ((rc != 0 || found > 0)); then
    crashed=1
    echo "fuzz.sh: $t: exit $rc, $found new input(s) in fuzz/artifacts/$t/; the log's end:" >&2
    tail -n 30 "$logs/$t.log" >&2
  fi
  rows+=("| $t | $secs | ${execs:-?} | ${per_s:-?} | $corpus | $found |")
done

echo
echo "| target | seconds | executions | exec/s (last) | corpus files | crashes |"
echo "| --- | ---: | ---: | ---: | ---: | ---: |"
printf '%s\n' "${rows[@]}"
exit "$crashed"
