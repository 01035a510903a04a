#!/usr/bin/env bash
# Set up (idempotent), then the gates and the whole test suite; ends with a one-line
# total. Gates, in order (each fails the run):
#   1. `cargo fmt --check` (rustfmt.toml);
#   2. the crate boundaries (scripts/check_boundaries.sh);
#   3. `cargo clippy --all-targets -- -D warnings` on the workspace, with the lint set
#      of Cargo.toml's [workspace.lints], and on the build without the rerun feature;
#   4. `cargo test` of every crate.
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
step "tests"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
cargo test --workspace --release --no-fail-fast "$@" 2>&1 | tee "$log" || status=$?
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
