#!/usr/bin/env bash
# Set up, build, and run the main job on a small default: SAC trained on every point
# MDP of pendulum5 (10 000 env-steps each, 2 workers on this 2-core machine), each final
# policy evaluated for 10 episodes, then the table of scores per point and method.
# The results directory (results/pendulum5) resumes: rerunning skips finished jobs.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
cargo build --release
famjoco_python_package
BIN="$CARGO_TARGET_DIR/release/famjoco"
"$BIN" families
"$BIN" check pendulum5
"$BIN" run pendulum5 --methods sac --steps 10000 --set sac.learning_starts=1000 --eval-episodes 10 --out results/pendulum5
echo "famjoco binary: $BIN"
echo "recordings: results/pendulum5/jobs/*/recording.rrd (open with the rerun 0.36.3 viewer: rerun FILE.rrd)"
echo "Python: .venv/bin/python -c 'import famjoco' (gymnasium.make(\"famjoco/pendulum5-v0\", point=2), famjoco.evaluate(...))"
