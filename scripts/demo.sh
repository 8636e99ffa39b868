#!/usr/bin/env bash
# Runs the simulated rig demo: the main job until real hardware is attached.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo run --release --bin vrparity -- demo "$@"
