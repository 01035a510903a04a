#!/usr/bin/env bash
# Set up (idempotent), then the gates and the whole test suite; ends with a one-line
# total. Gates, in order (each fails the run):
#   1. `cargo fmt --check` (rustfmt.toml);
#   2. the crate boundaries (scripts/check_boundaries.sh);
#   3. the lints, in the same compilation that builds the tests: every target of the
#      workspace (libraries, the binary, the tests, the benches) is built once in the
#      release profile with clippy as the workspace's compiler (RUSTC_WORKSPACE_WRAPPER,
#      as `cargo clippy` itself runs it), the lint set of Cargo.toml's
#      [workspace.lints] as errors (-D warnings) — no second compilation for linting;
#      then clippy on the binary built without the `rerun` feature (its code only);
#   4. `cargo test` of every crate, with a single-node Slurm cluster started for the
#      Slurm tests (scripts/slurm-test-cluster.sh; stopped afterwards). Under CI
#      (CI set) the cluster must start and the Slurm tests must run; elsewhere they are
#      skipped, saying so, when it cannot start (e.g. not root and no Slurm installed).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
step() { echo "== $*" >&2; }
step "format"
cargo fmt --all --check
step "crate boundaries"
bash scripts/check_boundaries.sh
step "build and lint every target"
# clippy-driver lints the workspace's crates while it compiles them; the dependencies
# are compiled by rustc as in any build. CLIPPY_ARGS is how cargo-clippy passes flags.
export RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
cargo test --workspace --release --all-targets --no-run
unset RUSTC_WORKSPACE_WRAPPER CLIPPY_ARGS
cargo clippy --release -p famjoco --no-default-features --lib --bins -- -D warnings
step "python package"
famjoco_python_package
export RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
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
# The same wrapper and flags as the build above: nothing is compiled again.
cargo test --workspace --release --no-fail-fast "$@" 2>&1 | tee "$log" || status=$?
step "python tests"
# The package's tests (pytest) compare with the CLI built above.
FAMJOCO_BIN="$CARGO_TARGET_DIR/release/famjoco" "$VENV/bin/python" -m pytest -q -p no:cacheprovider crates/famjoco-py/tests 2>&1 | tee -a "$log" || status=$?
step "python wheel in a clean venv"
# The manylinux wheel `maturin build` makes (auditwheel repair: Debian's libmujoco
# 2.2.2 and its libraries vendored, so it runs on any glibc >= 2.34 Linux) installs into
# a new venv (its dependencies from the package index) and passes the package's tests
# there, imported from the wheel, not the source tree (Stable-Baselines3's test skips:
# not a dependency; one test checks that the wheel's own MuJoCo is the one loaded).
wheel_dir="$(mktemp -d)"
# wheel_tests PYTHON NAME: a new venv of PYTHON with the wheel, the package's tests run there.
wheel_tests() {
  "$1" -m venv "$wheel_dir/$2" &&
    "$wheel_dir/$2/bin/pip" install -q --disable-pip-version-check "$wheel_dir"/dist/famjoco-*.whl "pytest==9.2.0" &&
    (mkdir -p "$wheel_dir/run-$2" && cd "$wheel_dir/run-$2" && FAMJOCO_BIN="$CARGO_TARGET_DIR/release/famjoco" "$wheel_dir/$2/bin/python" -m pytest -q -p no:cacheprovider \
      -c "$ROOT/crates/famjoco-py/pyproject.toml" --rootdir "$ROOT/crates/famjoco-py" "$ROOT/crates/famjoco-py/tests")
}
# The wheel is abi3 (CPython >= 3.10): also tested under the oldest it supports and the
# newest CPython, where the machine has them (pyenv's interpreters; Debian has 3.11 only).
other_pythons=()
for v in 3.10 "$(ls "${PYENV_ROOT:-$HOME/.pyenv}/versions" 2>/dev/null | grep -E '^3\.1[2-9]\.[0-9]+$' | sort -V | tail -1)"; do
  exe="$(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/$v*/bin/python 2>/dev/null | sort -V | tail -1)"
  [[ -n $v && -x $exe ]] && other_pythons+=("$exe")
done
{ famjoco_wheel "$wheel_dir" && wheel_tests python3 venv; } 2>&1 | tee -a "$log" || status=$?
for exe in "${other_pythons[@]}"; do
  step "python wheel in a clean venv of $("$exe" -V)"
  wheel_tests "$exe" "venv-$(basename "$(dirname "$(dirname "$exe")")")" 2>&1 | tee -a "$log" || status=$?
done
[[ ${#other_pythons[@]} == 0 ]] && echo "python wheel: no other CPython (3.10, 3.12+) on this machine: tested under $(python3 -V) only" >&2
rm -rf "$wheel_dir"
# cargo's `test result: ok. N passed; M failed; …` lines and pytest's `N passed, M failed … in Ts`.
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     /^[0-9]+ (passed|failed).* in [0-9.]+s/ { for (i = 1; i < NF; i++) { w = $(i+1); gsub(/,/, "", w); if (w == "passed") p += $i; if (w == "failed") f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
