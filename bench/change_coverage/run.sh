#!/usr/bin/env bash
# Change-volume coverage over seeds: runs the demo site (configs/demo.toml's sessions and pairs)
# with N different noise seeds, evaluates each run against the simulator's truth and prints,
# per pair and method, how often the reported volume uncertainty covers the true removed and
# added volumes (±1σ and ±1.96σ), with detection and false-change rates; then the absolute-σ
# calibration (mean horizontal NEES per method over all sessions) and the merge's worst
# relative offset between sessions (nees.py).
# usage: bench/change_coverage/run.sh [SEEDS=20] [METHODS="dr merged"]   (from anywhere)
# Outputs under bench/out/change_coverage/ (git-ignored); ~1 min per seed on 2 cores. Each
# seed's run is ~0.7 GB: after its evaluation only evaluation*.json and merge/*.csv are kept,
# unless KEEP_OUTPUTS=1 (then the next run of the same seed is cached). SEACHANGE_EXE: a binary
# to use instead of building one (bench/lib.sh).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
seeds="${1:-20}"
methods="${2:-dr merged}"
out="$root/bench/out/change_coverage"
mkdir -p "$out"
source "$root/bench/lib.sh"
exe="$(seachange_exe "$root")"
list=$(printf '"%s",' $methods); list="[${list%,}]"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
start=$(date +%s)
for k in $(seq 0 $((seeds - 1))); do
  dir="$out/seed_$k"
  mkdir -p "$dir"
  cat > "$dir/config.toml" <<TOML
[site]
name = "demo-wreck-seed-$k"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "pre-large"
simulate = { scenario = "demo", session = "pre-large", seed = $((1000 + 3 * k)) }
epoch = "pre"

[[sessions]]
name = "pre-small"
simulate = { scenario = "demo", session = "pre-small", seed = $((1001 + 3 * k)) }
epoch = "pre"

[[sessions]]
name = "post"
simulate = { scenario = "demo", session = "post", seed = $((1002 + 3 * k)) }
epoch = "post"

[[changes]]
from = "pre-large"
to = "pre-small"

[[changes]]
from = "pre-large"
to = "post"

[[changes]]
from_epoch = "pre"
to_epoch = "post"

[grid]
methods = $list

[change]
methods = $list

[output]
dir = "out"
TOML
  # Cached: a rerun after a code change recomputes only the stages whose version changed.
  "$exe" run "$dir/config.toml" --jobs 2 > "$dir/run.log" 2>&1 || { echo "seed $k: run failed (see $dir/run.log)"; continue; }
  "$exe" evaluate "$dir/config.toml" > "$dir/evaluate.log" 2>&1 || { echo "seed $k: evaluate failed"; continue; }
  if [ "${KEEP_OUTPUTS:-0}" != 1 ]; then
    mkdir -p "$dir/merge"
    cp "$dir"/out/merge/*.csv "$dir/merge/" 2>/dev/null || true
    # The budgets (MDC injection check per scale, strong cells) of every pair.
    for b in "$dir"/out/changes/*/budget_*.json; do
      [ -e "$b" ] || continue
      pair=$(basename "$(dirname "$b")"); mkdir -p "$dir/budgets/$pair"; cp "$b" "$dir/budgets/$pair/"
    done
    find "$dir/out" -mindepth 1 -maxdepth 1 ! -name 'evaluation*.json' -exec rm -rf {} +
  fi
  echo "seed $k done ($(( $(date +%s) - start )) s)"
done
python3 "$here/coverage.py" "$out"/seed_*/out/evaluation_change.json
python3 "$here/nees.py" "$out"/seed_*/out
python3 "$here/mdc.py" "$out"/seed_*/budgets
