#!/usr/bin/env bash
# Learning parity with the reference implementations, side by side on famjoco's own
# compiled models (loaded by the PyPI MuJoCo on the reference side), SEEDS seeds each,
# both evaluated on 10 deterministic episodes of the final policy, both keeping their
# learning curves (the return of every training episode):
#   ppo — famjoco PPO vs Stable-Baselines3 PPO (famjoco's defaults are SB3's) on
#         half_cheetah at its nominal point, STEPS default 1 000 000;
#   sac — famjoco SAC vs Stable-Baselines3 SAC (famjoco's defaults are SB3's, with
#         learning_starts 5 000) on half_cheetah at its nominal point, STEPS default
#         300 000;
#   trpo — famjoco TRPO vs SB3-contrib's TRPO (famjoco's defaults are SB3-contrib's) on
#         half_cheetah at its nominal point, STEPS default 1 000 000;
#   dqn — famjoco DQN vs CleanRL's dqn.py (the reference famjoco's DQN follows; the
#         loop reproduced in reference/cleanrl_dqn_parity.py) on the classic cart-pole
#         (tests/fixtures/cartpole_classic.toml: 10 N), STEPS default 200 000.
# Prints the table (per-seed returns, mean ± sd, 95 % bootstrap interval, Welch t) and
# writes it to OUT/<method>/parity.md; stores the summary with binned learning curves as
# STORE/<method>.json and redraws STORE/curves.png from every stored method
# (scripts/parity_report.py; STORE default measured/parity, the README's figures); the
# reference's per-seed results are kept under STORE/reference/. Usage:
#   bash scripts/bench_parity.sh ppo|sac|trpo|dqn [SEEDS=3] [STEPS] [OUT=/var/tmp/famjoco-parity] [STORE]
# Resumable: famjoco's run resumes (records, checkpoints), each reference seed's result
# is kept once written; famjoco's finished records are kept under STORE/famjoco/ and
# reused while famjoco's code is the one that made them. Cost per seed on one core of
# the 2-core machine: PPO famjoco 7–16 min, SB3 24–45 min; SAC famjoco 50–70 min (75–105
# env-steps/s, by machine), SB3 ≈ 95–105 min of CPU; TRPO famjoco 2–5 min, SB3-contrib
# 18–35 min; DQN famjoco 20 s, CleanRL 2–3 min; two processes at a time.
set -euo pipefail
METHOD="${1:?ppo, sac, trpo or dqn}"; SEEDS="${2:-3}"; OUT="${4:-/var/tmp/famjoco-parity}/$METHOD"
HC="half_cheetah nominal"
case "$METHOD" in
  ppo) STEPS="${3:-1000000}"; FAMILY=(half_cheetah); POINT=nominal; REF="SB3 2.7.1 PPO"; TASK="$HC" ;;
  sac) STEPS="${3:-300000}"; FAMILY=(half_cheetah); POINT=nominal; REF="SB3 2.7.1 SAC"; TASK="$HC" ;;
  trpo) STEPS="${3:-1000000}"; FAMILY=(half_cheetah); POINT=nominal; REF="SB3-contrib 2.7.1 TRPO"; TASK="$HC" ;;
  dqn) STEPS="${3:-200000}"; FAMILY=(--family-file tests/fixtures/cartpole_classic.toml); POINT=0; REF="CleanRL DQN loop"
    TASK="classic cart-pole (10 N)" ;;
  *) echo "bench_parity: METHOD is ppo, sac, trpo or dqn" >&2; exit 2 ;;
esac
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
STORE="${5:-$ROOT/measured/parity}"
if ! "$VENV/bin/python" -c "import stable_baselines3, sb3_contrib, gymnasium" >/dev/null 2>&1; then
  echo "parity: installing stable-baselines3 and sb3-contrib into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "stable-baselines3==2.7.1" "sb3-contrib==2.7.1" "gymnasium>=1.0"
fi
cargo build --release -q
BIN="$CARGO_TARGET_DIR/release/famjoco"
mkdir -p "$OUT"
"$BIN" mjcf "${FAMILY[@]}" --point "$POINT" > "$OUT/model.xml"
# famjoco's finished jobs are kept too (STORE/famjoco/METHOD-STEPS/: the results
# directory without its unfinished jobs — marker, family and model copies, records, the
# finished jobs' specs and policies — and the commit
# that made them), so a measurement split over machines or sessions does not redo them.
# A kept directory is used only while the code that decides a record's numbers (the
# agents, the simulator, families, models, locked dependencies) is that commit's; the
# run itself refuses it if the family or a job's settings differ.
KEPT="$STORE/famjoco/$METHOD-$STEPS"
CODE=(crates/famjoco-agents crates/famjoco-sim crates/famjoco-family models families Cargo.lock)
if [[ ! -e "$OUT/famjoco" && -s "$KEPT/made_at" ]]; then
  if git diff --quiet "$(cat "$KEPT/made_at")" -- "${CODE[@]}"; then
    echo "parity: famjoco's kept records from $(cat "$KEPT/made_at") ($KEPT)"
    mkdir -p "$OUT/famjoco" && cp -r "$KEPT/." "$OUT/famjoco/" && rm "$OUT/famjoco/made_at"
  else
    echo "parity: famjoco's code changed since $KEPT was made ($(cat "$KEPT/made_at")): every seed is measured again"
  fi
fi
keep_famjoco() {
  [[ -d "$OUT/famjoco/records" ]] || return 0
  if [[ ! -s "$KEPT/made_at" ]]; then
    git diff --quiet HEAD -- "${CODE[@]}" || { echo "parity: uncommitted changes to famjoco's code: its records are not kept"; return 0; }
    rm -rf "$KEPT" && mkdir -p "$KEPT/records" && git rev-parse HEAD > "$KEPT/made_at"
  fi
  cp "$OUT/famjoco/.famjoco-results" "$OUT/famjoco/family.toml" "$KEPT/"
  find "$OUT/famjoco" -maxdepth 1 -name '*.xml' -exec cp {} "$KEPT/" \;
  local r k
  for r in "$OUT/famjoco/records/"*.json; do
    [[ -e "$r" ]] || continue
    k="$(basename "$r" .json)"
    cp "$r" "$KEPT/records/"
    # Its spec and saved policy: `famjoco status` and `famjoco replay` work on a restored
    # directory (the state file, larger, is not kept).
    mkdir -p "$KEPT/jobs/$k"
    cp "$OUT/famjoco/jobs/$k/spec.json" "$OUT/famjoco/jobs/$k/policy.safetensors" "$KEPT/jobs/$k/" 2>/dev/null || true
  done
}
# famjoco: one run of SEEDS seeds (resumable; what finished is kept even when the run
# is stopped).
status=0
"$BIN" run "${FAMILY[@]}" --points "$POINT" --methods "$METHOD" --seeds "$SEEDS" --steps "$STEPS" --workers 2 --rerun off --out "$OUT/famjoco" > "$OUT/famjoco.txt" || status=$?
keep_famjoco
[[ $status == 0 ]] || exit "$status"
# The reference: one process per seed, two at a time. Its results do not depend on
# famjoco's code, so each is kept once written, in OUT and in the repository
# (STORE/reference/METHOD-STEPS-sK.json): a later measurement reruns only famjoco.
ref() {
  local s="$1" f="$OUT/ref-s$1.json" kept="$STORE/reference/$METHOD-$STEPS-s$1.json"
  [[ -s "$f" || ! -s "$kept" ]] || cp "$kept" "$f"
  if [[ ! -s "$f" ]]; then
    if [[ "$METHOD" != dqn ]]; then
      "$VENV/bin/python" reference/sb3_parity.py --method "$METHOD" --xml "$OUT/model.xml" --steps "$STEPS" --seed "$s" > "$f.tmp"
    else
      "$VENV/bin/python" reference/cleanrl_dqn_parity.py --xml "$OUT/model.xml" --steps "$STEPS" --seed "$s" > "$f.tmp"
    fi
    mv "$f.tmp" "$f"
  fi
  [[ -s "$kept" ]] || { mkdir -p "$STORE/reference" && cp "$f" "$kept"; }
}
export -f ref; export METHOD OUT STEPS VENV STORE
seq 0 $((SEEDS - 1)) | xargs -P 2 -I{} bash -c 'ref {}'
"$VENV/bin/python" scripts/parity_report.py summarize "$OUT" --method "$METHOD" --ref "$REF" --task "$TASK" \
  --steps "$STEPS" --seeds "$SEEDS" --store "$STORE"
"$VENV/bin/python" scripts/parity_report.py chart "$STORE" --png "$STORE/curves.png"
