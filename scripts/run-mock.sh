#!/usr/bin/env bash
# Builds fovead (release) and runs the daemon on its built-in mock sensor (1920x1080 at
# 30 fps, FFoV 0.25x, ROI 1/16 of the field of view at full resolution), printing live
# statistics every second. Ctrl-C stops it. Extra arguments go to fovead.
# Only the daemon is built, so that it starts sooner (the client tools' binary alone takes
# 2.5 min on 2 cores): build those with `cargo build --release -p fovea_cli`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --locked -p fovea_daemon --bin fovead
if [[ -x target/release/fovea ]]; then
    echo "fovead on the mock sensor; in another terminal: target/release/fovea stat | list | snapshot --out DIR" >&2
else
    echo "fovead on the mock sensor; for the client tools (fovea stat | list | snapshot): cargo build --release -p fovea_cli" >&2
fi
exec target/release/fovead --config configs/default.toml "$@"
