#!/usr/bin/env bash
# Set up, build, and run the main job on a small default: verify every point of the
# pendulum5 family against its compiled model, then roll out a random and a zero
# policy on its nominal and generic points, with task scores.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
cargo build --release
BIN="$CARGO_TARGET_DIR/release/famjoco"
"$BIN" families
"$BIN" check pendulum5
"$BIN" rollout pendulum5 --point nominal --policy random --episodes 3
"$BIN" rollout pendulum5 --point generic --policy zero --episodes 1
echo "famjoco binary: $BIN"
