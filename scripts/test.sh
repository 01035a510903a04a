#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
cargo test --release "$@"
