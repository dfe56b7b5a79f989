#!/usr/bin/env bash
# The merge on a second terrain: the tiny scenario (data/scenarios/tiny.toml: a 90° crossing of
# two short sessions over another wreck, one pit field and spoil heap, LBL in `pre` only) over N
# noise seeds (`pre` 100 + 2k, `post` 101 + 2k), each run and evaluated against truth; then
# bench/change_coverage/nees.py over the runs (worst relative offset per method, whole dive
# and over the overlap, NEES, the merge's links and the ground under them).
# usage: bench/merge_tiny/run.sh [SEEDS=10]   (from anywhere; SEACHANGE_EXE as in
# bench/change_coverage/run.sh). Outputs under bench/out/merge_tiny/ (git-ignored).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
seeds="${1:-10}"
out="$root/bench/out/merge_tiny"
mkdir -p "$out"
if [ -n "${SEACHANGE_EXE:-}" ]; then
  exe="$SEACHANGE_EXE"
else
  (cd "$root" && cargo build --release --locked -p seachange-pipeline)
  exe="${CARGO_TARGET_DIR:-$root/target}/release/seachange"
fi
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
for k in $(seq 0 $((seeds - 1))); do
  dir="$out/seed_$k"
  mkdir -p "$dir"
  cat > "$dir/config.toml" <<TOML
[site]
name = "tiny-wreck-seed-$k"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "pre"
simulate = { scenario = "$root/data/scenarios/tiny.toml", session = "pre", seed = $((100 + 2 * k)) }
epoch = "pre"

[[sessions]]
name = "post"
simulate = { scenario = "$root/data/scenarios/tiny.toml", session = "post", seed = $((101 + 2 * k)) }
epoch = "post"

[[changes]]
from = "pre"
to = "post"

[output]
dir = "out"
TOML
  "$exe" run "$dir/config.toml" --jobs 2 > "$dir/run.log" 2>&1 || { echo "seed $k: run failed (see $dir/run.log)"; continue; }
  "$exe" evaluate "$dir/config.toml" > "$dir/evaluate.log" 2>&1 || echo "seed $k: evaluate failed"
  echo "seed $k done"
done
python3 "$root/bench/change_coverage/nees.py" "$out"/seed_*/out
