#!/usr/bin/env bash
# The thesis's cart-pole study (chapter 5): ARS, PPO, TRPO and DQN on the `cartpole`
# family, against what the thesis reports for the family and for the default point.
#
# The whole family (576 points × 4 methods) does not fit a night on a 2-core machine at
# budgets where the methods learn, so the run takes an M3 selection of K points. K is
# chosen with `famjoco sensitivity` on a proxy score table: the oracle's per-point
# scores (`famjoco points cartpole --csv`), which carry the family's structure (which
# points are hard, which unsolvable). Then the default point — the classic CartPole
# (10 N, tests/fixtures/cartpole_classic.toml: the family's nominal member has 50 N) —
# is trained by every method as the "reported" point score.
#
#   bash scripts/thesis_cartpole.sh [K=40] [STEPS=200000] [OUT=results/thesis_cartpole]
set -euo pipefail
K="${1:-40}"
STEPS="${2:-200000}"
OUT="${3:-results/thesis_cartpole}"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${FAMJOCO:-${CARGO_TARGET_DIR:-/var/tmp/famjoco/target}/release/famjoco}"
mkdir -p "$OUT"

# 1. The oracle's scores as a proxy table, and the selection size it supports.
"$BIN" points cartpole --csv > "$OUT/points.csv"
python3 - "$OUT/points.csv" > "$OUT/oracle_scores.csv" <<'PY'
import csv, sys
print("point,method,seed,score")
for r in csv.DictReader(open(sys.argv[1])):
    print(r["id"] + ",oracle,0," + r["oracle_score"])
PY
"$BIN" sensitivity "$OUT/oracle_scores.csv" --family cartpole --budgets 10,20,40,80,160 --reps 50 > "$OUT/sensitivity_oracle.md"
cat "$OUT/sensitivity_oracle.md"

# 2. An M3 selection of K points, the four methods on it, and the report.
"$BIN" select cartpole --budget "$K" --method m3 --seed 0 --out "$OUT/selection.toml"
"$BIN" run cartpole --selection "$OUT/selection.toml" --methods ars,ppo,trpo,dqn --steps "$STEPS" \
  --eval-episodes 10 --rerun off --out "$OUT/family"
"$BIN" report "$OUT/family" --selection "$OUT/selection.toml" --out "$OUT/report"

# 3. The default point: the classic CartPole, 3 seeds per method.
"$BIN" run --family-file "$ROOT/tests/fixtures/cartpole_classic.toml" --methods ars,ppo,trpo,dqn --steps "$STEPS" \
  --seeds 3 --eval-episodes 10 --rerun off --out "$OUT/default_point"
echo "report: $OUT/report/report.md"
