#!/usr/bin/env bash
# Installs the test tools, then runs every check and test: formatting, clippy, the unit and
# integration tests of every crate, and the system tests (daemon and client processes over
# real iceoryx2 shared memory, sd_notify, zero-copy, systemd files, Python client).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh test
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The system tests start the real binaries: build them first.
cargo build --workspace --bins --locked
cargo test --workspace --locked
