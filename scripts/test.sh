#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite; ends with a one-line total.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
cargo test --workspace --release "$@" 2>&1 | tee "$log"
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
