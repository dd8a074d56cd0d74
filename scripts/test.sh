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
# binary does not hide the results of the others. One more slow tier, `training`, is the
# training project's pytest tests (train/tests: a tiny policy training run, its export and
# ONNX-vs-PyTorch parity) in train/.venv, which train/setup-venv.sh fills (torch from PyPI
# with its CUDA libraries, about 3 GB; in the background while cargo builds).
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
cargo_tiers=$(python3 -c 'import json, sys; print(" ".join(sorted(json.loads(sys.argv[1]))))' "$tiers_json")
tier_names="$cargo_tiers training"
all_features=$(for t in $cargo_tiers; do printf 'fovea_system_tests/%s,' "$t"; done)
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
    echo "training: pytest train/tests"
    exit 0 ;;
  all|quick) ;;
  *) [[ " $tier_names " == *" $tier "* ]] || { echo "test.sh: unknown tier '$tier' (all, quick, $tier_names)" >&2; exit 2; } ;;
esac

start=$SECONDS
step() { printf '\ntest.sh [%s, %d s]: %s\n' "$tier" $((SECONDS - start)) "$*" >&2; }

step "installing the test tools"
scripts/setup.sh test
venv_pid=
if [[ $tier == all || $tier == training ]]; then
  mkdir -p target
  step "train/setup-venv.sh test (in the background, log target/setup-venv.log)"
  train/setup-venv.sh test > target/setup-venv.log 2>&1 &
  venv_pid=$!
fi
# The training tier: train/.venv ready, then pytest.
run_pytest() {
  step "waiting for train/setup-venv.sh"
  if ! wait "$venv_pid"; then
    cat target/setup-venv.log >&2
    step "FAILED: train/setup-venv.sh"
    return 1
  fi
  step "pytest train/tests"
  (cd train && .venv/bin/python -m pytest -q tests)
}
step "cargo fmt --check"
cargo fmt --all -- --check
if [[ $tier == training ]]; then
  run_pytest || { step "FAILED: pytest"; exit 1; }
  step "passed"
  exit 0
fi
# Clippy lints the workspace's crates while they are compiled for the build and the tests:
# clippy-driver is the workspace's rustc wrapper (as under `cargo clippy`, which sets the same
# two variables), so its lints and `-D warnings` apply to every target this run compiles, and
# the dependencies are compiled once instead of a second time in check mode (a clean CI run
# spent 36 min on that background check beside a build and tests that took 34). `all` compiles
# every target of every tier; `quick` and a single tier lint the targets they compile. A lint
# fails the build step, before any test runs.
clippy_driver=$(rustup which clippy-driver 2>/dev/null || command -v clippy-driver) ||
  { echo "test.sh: clippy-driver not found (rustup component add clippy)" >&2; exit 1; }
export RUSTC_WORKSPACE_WRAPPER=$clippy_driver
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"

# `tests` selects the test targets: all of them, or the tier's.
case "$tier" in
  all)   features=$all_features; tests=(--tests) ;;
  quick) features=""; tests=(--tests) ;;
  *)     features="fovea_system_tests/$tier"
         mapfile -t targets < <(python3 -c 'import json, sys; print("\n".join(json.loads(sys.argv[1])[sys.argv[2]]))' "$tiers_json" "$tier")
         tests=()
         for t in "${targets[@]}"; do tests+=(--test "$t"); done ;;
esac
feature_args=()
[[ -n "$features" ]] && feature_args=(--features "$features")

# The system tests start the real binaries and load the GStreamer plugin (libgstfovea.so):
# build them first, in the same command as the test executables. One command, the same
# packages (`--workspace`) and the same features as the run below: cargo then resolves one
# set of features, dev-dependencies' included. Built apart, `cargo build --bins --lib` left
# out proptest's regex-syntax features, and the test run rebuilt regex, tracing-subscriber,
# zenoh and fovea_daemon with them (about 265 s of CPU on a clean CI run).
step "cargo build --workspace --bins --lib ${tests[*]} ${feature_args[*]}"
cargo build --workspace --bins --lib "${tests[@]}" --locked "${feature_args[@]}"
select=(--workspace)
[[ $tier == all || $tier == quick ]] || select+=("${tests[@]}")
step "cargo test ${select[*]} ${feature_args[*]}"
tests_rc=0
cargo test "${select[@]}" --locked --no-fail-fast "${feature_args[@]}" || tests_rc=$?
pytest_rc=0
if [[ $tier == all ]]; then
  run_pytest || pytest_rc=$?
fi
if ((tests_rc || pytest_rc)); then
  step "FAILED: tests (cargo exit $tests_rc, pytest exit $pytest_rc)"
  exit 1
fi
step "passed"
