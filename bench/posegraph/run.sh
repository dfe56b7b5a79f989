#!/usr/bin/env bash
# Pose-graph benchmark: GTSAM 4.3 LM vs seachange-graph on ../shared/data/posegraph.
# usage: bench/posegraph/run.sh [--repeat N] [--rel-tol X]   (from anywhere; --rel-tol: our stopping rule)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
data="$root/../shared/data/posegraph"
if [ ! -d "$data" ]; then
  echo "skip: $data not found (see ../shared/README.md)" >&2
  exit 0
fi
if ! python3 -c "import gtsam" 2>/dev/null; then
  echo "installing gtsam 4.3.0 from PyPI" >&2
  python3 -m pip install --quiet "gtsam==4.3.0"
fi
target="${CARGO_TARGET_DIR:-/work/targets/graph}"
(cd "$root" && CARGO_TARGET_DIR="$target" cargo build --release -p seachange-graph --example g2o_solve)
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
python3 "$here/compare.py" "$target/release/examples/g2o_solve" "$data" "$@"
