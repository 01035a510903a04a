#!/usr/bin/env bash
# The crate boundaries, checked on the dependency graph (what each crate may build
# with): the family, results and aggregation crates never depend on torch, MuJoCo or
# the CLI; the simulation crate never on torch; only the simulation crate builds the
# MuJoCo bindings (bindgen); the build helper and the atomic writes use std only. A
# change that imports them fails here (and in the build, since a crate can only use
# what its manifest names).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
fail=0
check() { # crate, forbidden package regex
  local hits
  hits="$(cargo tree -p "$1" -e normal,build --prefix none --format '{p}' 2>/dev/null | awk '{print $1}' | grep -vx "$1" | grep -E "^($2)\$" | sort -u || true)"
  if [ -n "$hits" ]; then
    echo "boundary: $1 depends on $(echo $hits | tr '\n' ' ')(forbidden: $2)"; fail=1
  fi
}
check famjoco-family 'tch|torch-sys|famjoco-sim|famjoco-agents|famjoco-aggregate|famjoco-results|clap|rerun|bindgen|linfa|plotters'
check famjoco-results 'tch|torch-sys|famjoco-sim|famjoco-agents|famjoco-aggregate|clap|rerun|bindgen|linfa|plotters'
check famjoco-aggregate 'famjoco-sim|famjoco-agents|torch-sys|tch|clap|rerun|bindgen'
check famjoco-sim 'tch|torch-sys|famjoco-agents|famjoco-aggregate|famjoco-results|clap|rerun'
check famjoco-agents 'famjoco-aggregate|clap|rerun'
check famjoco-py 'tch|torch-sys|famjoco-agents|clap|rerun'
# Its own build script's dependencies (not its dependencies' build scripts).
own_build() { # crate, forbidden package regex
  local hits
  hits="$(cargo tree -p "$1" -e build --depth 1 --prefix none --format '{p}' 2>/dev/null | awk '{print $1}' | grep -vx "$1" | grep -E "^($2)\$" || true)"
  if [ -n "$hits" ]; then
    echo "boundary: the build script of $1 depends on $hits (only famjoco-sim generates bindings)"; fail=1
  fi
}
own_build famjoco-agents 'bindgen'
own_build famjoco 'bindgen'
check famjoco-atomic '.+' # std only
check famjoco-build '.+' # std only
[ "$fail" = 0 ] && echo "boundaries: ok (family, results, aggregate: no torch/MuJoCo/CLI; sim and the Python package: no torch; bindgen only for sim)"
exit "$fail"
