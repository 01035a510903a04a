#!/usr/bin/env bash
# Learning parity with Stable-Baselines3, side by side on the same model: famjoco's PPO
# and SB3's PPO (famjoco's defaults are SB3's) trained on famjoco's compiled half_cheetah
# at a point (default: nominal), SEEDS seeds × STEPS env-steps each, both evaluated on 10
# deterministic episodes. Prints per-seed final returns and the means, and writes
# OUT/parity.json and OUT/parity.md. Usage:
#   bash scripts/bench_parity.sh [SEEDS=3] [STEPS=1000000] [OUT=/var/tmp/famjoco-parity] [POINT=nominal]
# Cost on one core: famjoco ≈ 2.5 min per 1M-step seed, SB3 ≈ 15 min; two seeds run at a time.
set -euo pipefail
SEEDS="${1:-3}"; STEPS="${2:-1000000}"; OUT="${3:-/var/tmp/famjoco-parity}"; POINT="${4:-nominal}"
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
if ! "$VENV/bin/python" -c "import stable_baselines3, gymnasium" >/dev/null 2>&1; then
  echo "parity: installing stable-baselines3 into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "stable-baselines3==2.7.1" "gymnasium>=1.0"
fi
cargo build --release -q
BIN="$CARGO_TARGET_DIR/release/famjoco"
mkdir -p "$OUT"
"$BIN" mjcf half_cheetah --point "$POINT" > "$OUT/half_cheetah-$POINT.xml"
# famjoco: one run, SEEDS seeds on 2 workers (resumable).
"$BIN" run half_cheetah --points "$POINT" --methods ppo --seeds "$SEEDS" --steps "$STEPS" --workers 2 --rerun off --out "$OUT/famjoco" > "$OUT/famjoco.txt"
# SB3: one process per seed, two at a time.
seq 0 $((SEEDS - 1)) | xargs -P 2 -I{} sh -c \
  "[ -s '$OUT/sb3-ppo-s{}.json' ] || '$VENV/bin/python' benches/sb3_parity.py --method ppo --xml '$OUT/half_cheetah-$POINT.xml' --steps $STEPS --seed {} > '$OUT/sb3-ppo-s{}.json.tmp' && mv '$OUT/sb3-ppo-s{}.json.tmp' '$OUT/sb3-ppo-s{}.json'"
"$VENV/bin/python" - "$OUT" "$SEEDS" "$STEPS" "$POINT" <<'PY'
import glob, json, statistics, sys
out, seeds, steps, point = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
fam = []
for f in sorted(glob.glob(f"{out}/famjoco/records/*-ppo-s*.json")):
    r = json.load(open(f)); fam.append((r["seed"], r["mean_return"], r["train_seconds"]))
sb3 = [json.load(open(f"{out}/sb3-ppo-s{s}.json")) for s in range(seeds)]
m = lambda v: statistics.mean(v)
sd = lambda v: statistics.stdev(v) if len(v) > 1 else 0.0
fr, sr = [x[1] for x in fam], [x["eval_mean"] for x in sb3]
rows = ["| seed | famjoco PPO | SB3 PPO |", "|---|---|---|"]
for s in range(seeds):
    rows.append(f"| {s} | {fr[s]:.0f} | {sr[s]:.0f} |")
rows.append(f"| mean ± sd | {m(fr):.0f} ± {sd(fr):.0f} | {m(sr):.0f} ± {sd(sr):.0f} |")
rows.append(f"| training time per seed | {m([x[2] for x in fam]):.0f} s | {m([x['seconds'] for x in sb3]):.0f} s |")
md = f"PPO on famjoco's half_cheetah, point {point}, {steps} env-steps, {seeds} seeds, 10 deterministic evaluation episodes each\n\n" + "\n".join(rows) + "\n"
open(f"{out}/parity.md", "w").write(md)
json.dump({"famjoco": fam, "sb3": sb3}, open(f"{out}/parity.json", "w"))
print(md)
PY
