#!/usr/bin/env bash
# Install what famjoco needs on Debian 12, idempotently: MuJoCo 2.2 and clang (for
# bindgen) from Debian, the DejaVu font (chart text), and a project-local Python venv (.venv) with the PyPI MuJoCo
# build used by the tests to load famjoco's MJCF in a second, independent MuJoCo.
# Sourced by quickstart.sh and test.sh.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/famjoco/target}"
VENV="$ROOT/.venv"

need_apt=()
for pkg in libmujoco-dev clang libclang-dev python3-venv fonts-dejavu-core; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${need_apt[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q "${need_apt[@]}"
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c "import mujoco" >/dev/null 2>&1; then
  echo "setup: installing the PyPI mujoco into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "mujoco==4.0.1" numpy
fi
if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
  echo "setup: installing PyPI torch==2.13.0 into $VENV (libtorch for tch; large download)"
  "$VENV/bin/pip" install -q --disable-pip-version-check "torch==2.13.0"
fi
# The Python package's build and test tools (the package itself is built from
# crates/famjoco-py by `famjoco_python_package`, after the Rust build), and
# Stable-Baselines3, which trains on famjoco's environments in the package's tests
# and examples (and is the benchmarks' reference); imageio, which Gymnasium's own
# MuJoCo environments import (the `famjoco mjcf` → `xml_file` example and benchmark).
# (auditwheel and patchelf vendor libmujoco into the portable wheel; Gymnasium 1.2.3,
# the newest Stable-Baselines3 2.7.1 accepts: it requires gymnasium < 1.3.)
if ! "$VENV/bin/python" -c "import maturin, gymnasium, pytest, stable_baselines3, imageio" >/dev/null 2>&1 || [ ! -x "$VENV/bin/maturin" ] || [ ! -x "$VENV/bin/patchelf" ] || [ ! -x "$VENV/bin/auditwheel" ]; then
  echo "setup: installing maturin, patchelf, auditwheel, gymnasium, pytest and stable-baselines3 into $VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "maturin==1.15.0" "patchelf==0.17.2.4" "auditwheel==6.8.2" "gymnasium==1.2.3" \
    "pytest==9.2.0" "stable-baselines3==2.7.1" "imageio==2.38.2"
fi
export FAMJOCO_PYTHON="$VENV/bin/python"
# tch's build finds libtorch through the active Python's torch package
# (LIBTORCH_USE_PYTORCH). torch-sys only checks that the variable is set, and it reruns
# its build script only when the variable's value changes: the value is this venv, so a
# clone at another path sharing the same CARGO_TARGET_DIR rebuilds torch-sys against its
# own venv instead of linking against (and writing a RUNPATH to) another clone's.
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH="$VENV"
# pyo3's build finds the interpreter it builds for here.
export PYO3_PYTHON="$VENV/bin/python"

# Build famjoco's Python package (crates/famjoco-py, a PyO3 extension: no libtorch) and
# install it into the venv, editable: `import famjoco` in .venv/bin/python.
famjoco_python_package() {
  # An extension left by an earlier build under another name (the per-version
  # `.cpython-311-….so` before the wheel was abi3) would be imported first.
  rm -f "$ROOT"/crates/famjoco-py/python/famjoco/_famjoco.*.so
  (cd "$ROOT" && "$VENV/bin/maturin" develop --release --quiet -m crates/famjoco-py/Cargo.toml)
}
# The portable wheel in directory $1: maturin builds it without its own auditwheel step
# (which patches a hard link of cargo's artifact in place, so the next build, with
# nothing to relink, finds a library renamed to the vendored one and fails), then
# PyPA's auditwheel vendors Debian's libmujoco 2.2.2 and its libraries into the copy.
famjoco_wheel() {
  (cd "$ROOT" && "$VENV/bin/maturin" build --release --strip --quiet --auditwheel skip -m crates/famjoco-py/Cargo.toml -o "$1/raw" >/dev/null &&
    "$VENV/bin/auditwheel" repair --plat manylinux_2_34_x86_64 -w "$1/dist" "$1"/raw/famjoco-*.whl >/dev/null 2>&1)
}
