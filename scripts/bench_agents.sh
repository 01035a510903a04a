#!/usr/bin/env bash
# Training throughput against Stable-Baselines3 (installed into .venv here) and the
# --workers scaling of `famjoco run`, measured in one run: cargo bench --bench agents.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
if ! "$VENV/bin/python" -c "import stable_baselines3, gymnasium" >/dev/null 2>&1; then
  echo "bench: installing stable-baselines3 into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "stable-baselines3==2.7.1" "gymnasium>=1.0"
fi
cargo bench --bench agents "$@"
