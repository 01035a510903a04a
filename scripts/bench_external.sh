#!/usr/bin/env bash
# External methods' overhead (issue: bring your own agent), measured in one run on
# half_cheetah's nominal point, 10 evaluation episodes (10 000 steps), R repeats:
# - per job: the whole `famjoco run` of an external method whose command only copies a
#   TorchScript policy into place, minus the record's own evaluation seconds (plan,
#   model compile and verify, spec, spawn, policy load, record) — target <= 2 s;
# - per evaluation step of the policy-command protocol: a Perl policy command answering
#   zeros against a TorchScript module returning zeros (the same trajectory), the
#   difference of their evaluation seconds per step — target <= 50 us.
#   bash scripts/bench_external.sh [R]
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
source "$ROOT/scripts/setup.sh" >/dev/null
R="${1:-3}"
W="$(mktemp -d)"
trap 'rm -rf "$W"' EXIT
(cd "$ROOT" && cargo build --release --quiet)
# (from a file: TorchScript's compiler reads the classes' source)
cat > "$W/make.py" <<'PY'
import sys, torch
class Mlp(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(17, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256), torch.nn.ReLU(), torch.nn.Linear(256, 6), torch.nn.Tanh())
    def forward(self, x):
        return self.net(x)
class Zero(torch.nn.Module):
    def forward(self, x):
        return torch.zeros(1, 6)
torch.jit.script(Mlp()).save(f"{sys.argv[1]}/mlp.pt")
torch.jit.script(Zero()).save(f"{sys.argv[1]}/zero.pt")
PY
"$VENV/bin/python" "$W/make.py" "$W"
cat > "$W/methods.toml" <<TOML
[copy-mlp]
command = ["cp", "$W/mlp.pt", "{out}/policy.pt"]
action_space = "continuous"
policy = "torchscript"
[copy-zero]
command = ["cp", "$W/zero.pt", "{out}/policy.pt"]
action_space = "continuous"
policy = "torchscript"
[perl-zero]
command = ["true"]
action_space = "continuous"
policy = "command"
policy_command = ["perl", "-ne", "BEGIN { \$| = 1 } print qq(0 0 0 0 0 0\\\\n) if /^obs/"]
TOML
for r in $(seq "$R"); do
  for m in copy-mlp copy-zero perl-zero; do
    rm -rf "$W/out"
    s=$(date +%s.%N)
    "$CARGO_TARGET_DIR/release/famjoco" run half_cheetah --points nominal --methods "$m" --method-file "$W/methods.toml" \
      --steps 1000 --rerun off --out "$W/out" >"$W/log" 2>&1 || { cat "$W/log" >&2; exit 1; }
    e=$(date +%s.%N)
    python3 -c "import json, glob; r = json.load(open(glob.glob('$W/out/records/*.json')[0])); assert r['status'] == 'ok', r; print('$m', $e - $s, r['eval_seconds'])"
  done
done | python3 -c '
import sys, statistics as st
rows = {}
for line in sys.stdin:
    m, wall, ev = line.split()
    rows.setdefault(m, []).append((float(wall), float(ev)))
over = [w - e for w, e in rows["copy-mlp"]]
per_step = [(c[1] - z[1]) / 10000 * 1e6 for c, z in zip(rows["perl-zero"], rows["copy-zero"])]
print(f"per-job overhead (run wall - evaluation), median of {len(over)}: {st.median(over):.3f} s (target 2 s: {st.median(over) / 2:.2f}x of it)")
mlp, zero, perl = (st.median(e for _, e in rows[k]) for k in ("copy-mlp", "copy-zero", "perl-zero"))
print(f"  evaluation of the 256x256 TorchScript MLP, 10 episodes: {mlp:.3f} s")
print(f"policy-command protocol per evaluation step, median: {st.median(per_step):.1f} us (target 50 us: {st.median(per_step) / 50:.2f}x of it)")
print(f"  evaluation seconds, TorchScript zeros {zero:.3f} vs Perl zeros {perl:.3f}")
'
