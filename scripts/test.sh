#!/usr/bin/env bash
# Set up (idempotent), then the gates and the whole test suite; ends with a one-line
# total. Gates, in order (each fails the run):
#   1. `cargo fmt --check` (rustfmt.toml);
#   2. the crate boundaries (scripts/check_boundaries.sh);
#   3. `cargo clippy --all-targets -- -D warnings` on the workspace, with the lint set
#      of Cargo.toml's [workspace.lints], and on the build without the rerun feature;
#   4. `cargo test` of every crate, with a single-node Slurm cluster started for the
#      Slurm tests (scripts/slurm-test-cluster.sh; stopped afterwards). Under CI
#      (CI set) the cluster must start and the Slurm tests must run; elsewhere they are
#      skipped, saying so, when it cannot start (e.g. not root and no Slurm installed).
# Clippy runs in the release profile so it shares build scripts and proc macros with
# the test build.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
step() { echo "== $*" >&2; }
step "format"
cargo fmt --all --check
step "crate boundaries"
bash scripts/check_boundaries.sh
step "clippy"
cargo clippy --release --workspace --all-targets -- -D warnings
cargo clippy --release -p famjoco --no-default-features --all-targets -- -D warnings
step "slurm test cluster"
slurm_started=0
if conf="$(bash scripts/slurm-test-cluster.sh start)"; then
  eval "$conf"
  export SLURM_CONF
  slurm_started=1
  [[ -n "${CI:-}" ]] && export FAMJOCO_REQUIRE_SLURM=1
elif [[ -n "${CI:-}" ]]; then
  echo "CI: the Slurm test cluster did not start" >&2
  exit 1
else
  echo "no Slurm test cluster: the Slurm tests will say they are skipped" >&2
fi
step "tests"
log="$(mktemp)"
cleanup() {
  rm -f "$log"
  if [[ $slurm_started == 1 ]]; then bash scripts/slurm-test-cluster.sh stop || true; fi
}
trap cleanup EXIT
status=0
cargo test --workspace --release --no-fail-fast "$@" 2>&1 | tee "$log" || status=$?
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
