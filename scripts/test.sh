#!/usr/bin/env bash
# The README's test command (CI runs it through .ci/run). Installs the test tools, then checks
# formatting and clippy and runs the tests of the chosen tier:
#
#   scripts/test.sh          all: every test of every tier (what CI runs)
#   scripts/test.sh quick    fmt, clippy and every test outside the slow tiers
#   scripts/test.sh TIER     fmt, clippy and only the tests of one slow tier
#
# Slow tiers are the features of tests/Cargo.toml; a test target that requires one belongs to
# it (`scripts/test.sh --list` prints them). `--no-fail-fast` everywhere: one failing test
# binary does not hide the results of the others.
#
# The fresh-clone check (the tests in a clone of HEAD with nothing beside it) is
# scripts/fresh-clone-test.sh, not a step here: it added 695 s to a 988 s run on 2026-12-17,
# which would take CI's clean clone past its 40 minutes (CI's own checkout is a clean clone).
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}

# Slow tiers and their test targets, from the test crate's manifest (cargo metadata).
tiers_json=$(cargo metadata --no-deps --format-version 1 --locked | python3 -c '
import json, sys
pkg = next(p for p in json.load(sys.stdin)["packages"] if p["name"] == "fovea_system_tests")
tiers = {f: [] for f in pkg["features"] if f != "default"}
for t in pkg["targets"]:
    for f in t.get("required-features", []):
        tiers.setdefault(f, []).append(t["name"])
print(json.dumps(tiers))')
tier_names=$(python3 -c 'import json, sys; print(" ".join(sorted(json.loads(sys.argv[1]))))' "$tiers_json")
all_features=$(for t in $tier_names; do printf 'fovea_system_tests/%s,' "$t"; done)
all_features=${all_features%,}

tier=${1:-all}
[[ $# -le 1 ]] || usage
case "$tier" in
  -h|--help) usage ;;
  --list)
    python3 -c '
import json, sys
for tier, targets in sorted(json.loads(sys.argv[1]).items()):
    print(tier + ": " + " ".join(targets))' "$tiers_json"
    exit 0 ;;
  all|quick) ;;
  *) [[ " $tier_names " == *" $tier "* ]] || { echo "test.sh: unknown tier '$tier' (all, quick, $tier_names)" >&2; exit 2; } ;;
esac

start=$SECONDS
step() { printf '\ntest.sh [%s, %d s]: %s\n' "$tier" $((SECONDS - start)) "$*" >&2; }

step "installing the test tools"
scripts/setup.sh test
step "cargo fmt --check"
cargo fmt --all -- --check
# Clippy sees every target, the slow tiers' included, whatever tier runs. It runs beside the
# build and the tests, at the lowest CPU priority (nice 19), so it takes only the CPU they leave
# idle: a clean build spends long stretches on one crate at a time (tract-core), and most tests
# wait on frames. It has a target folder of its own ($target_dir/clippy): its check-mode
# artifacts are not the build's, and one shared folder would make the two wait on its lock.
# Its result is awaited at the end and fails the run like a failing test.
target_dir=${CARGO_TARGET_DIR:-target}
mkdir -p "$target_dir"
clippy_log="$target_dir/clippy.log"
step "cargo clippy (every target, every tier): started in the background, log $clippy_log"
# A process group of its own (job control, just for this job) lets an early exit stop its
# rustc processes too. Not a session of its own (setsid): with the kernel's autogroup
# scheduling each session gets an equal share of the CPU whatever its nice value, and clippy
# then slowed the build down as much as a foreground job would.
set -m
CARGO_TARGET_DIR="$target_dir/clippy" nice -n 19 \
  cargo clippy --workspace --all-targets --locked ${all_features:+--features "$all_features"} -- -D warnings \
  </dev/null >"$clippy_log" 2>&1 &
clippy_pid=$!
set +m
stop_clippy() {
  [[ -n "${clippy_pid:-}" ]] || return 0
  local pgid
  pgid=$(ps -o pgid= -p "$clippy_pid" | tr -d ' ') || return 0
  [[ -n "$pgid" && "$pgid" != "$(ps -o pgid= -p $$ | tr -d ' ')" ]] && kill -- "-$pgid" 2>/dev/null
  return 0
}
trap stop_clippy EXIT

case "$tier" in
  all)   features=$all_features; select=(--workspace) ;;
  quick) features=""; select=(--workspace) ;;
  *)     features="fovea_system_tests/$tier"
         mapfile -t targets < <(python3 -c 'import json, sys; print("\n".join(json.loads(sys.argv[1])[sys.argv[2]]))' "$tiers_json" "$tier")
         select=(-p fovea_system_tests)
         for t in "${targets[@]}"; do select+=(--test "$t"); done ;;
esac
feature_args=()
[[ -n "$features" ]] && feature_args=(--features "$features")

# The system tests start the real binaries: build them first (same features as the tests, so
# nothing is built twice).
step "cargo build --workspace --bins"
cargo build --workspace --bins --locked "${feature_args[@]}"
step "cargo test ${select[*]} ${feature_args[*]}"
tests_rc=0
cargo test "${select[@]}" --locked --no-fail-fast "${feature_args[@]}" || tests_rc=$?

step "waiting for clippy"
clippy_rc=0
wait "$clippy_pid" || clippy_rc=$?
clippy_pid=""
if ((clippy_rc)); then
  cat "$clippy_log" >&2
  echo "test.sh: cargo clippy failed (exit $clippy_rc; log above, also in $clippy_log)" >&2
else
  tail -n 1 "$clippy_log" >&2
fi
failed=()
((tests_rc)) && failed+=("tests (exit $tests_rc)")
((clippy_rc)) && failed+=("clippy (exit $clippy_rc)")
if ((${#failed[@]})); then
  step "FAILED: ${failed[*]}"
  exit 1
fi
step "passed"
