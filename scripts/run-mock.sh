#!/usr/bin/env bash
# Builds fovead and fovea (release) and runs the daemon on its built-in mock sensor
# (1920x1080 at 30 fps, FFoV 0.25x, ROI 1/16 of the field of view at full resolution),
# printing live statistics every second. Ctrl-C stops it. Extra arguments go to fovead.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --locked -p fovea_daemon -p fovea_cli
echo "fovead on the mock sensor; in another terminal: target/release/fovea stat | list | snapshot --out DIR" >&2
exec target/release/fovead --config configs/default.toml "$@"
