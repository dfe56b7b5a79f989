#!/usr/bin/env bash
# The merge on a second terrain: the tiny scenario (data/scenarios/tiny.toml: a 90° crossing of
# two short sessions over another wreck, one pit field and spoil heap, LBL in `pre` only) over N
# noise seeds (`pre` 100 + 2k, `post` 101 + 2k), each run and evaluated against truth; then
# bench/change_coverage/nees.py over the runs (worst relative offset per method, whole dive
# and over the overlap, NEES, the merge's links and the ground under them).
# usage: bench/merge_tiny/run.sh [SEEDS=10]   (from anywhere; SEACHANGE_EXE: see
# bench/lib.sh). Outputs under bench/out/merge_tiny/ (git-ignored).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
seeds="${1:-10}"
out="$root/bench/out/merge_tiny"
mkdir -p "$out"
source "$root/bench/lib.sh"
exe="$(seachange_exe "$root")"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
for k in $(seq 0 $((seeds - 1))); do
  dir="$out/seed_$k"
  mkdir -p "$dir"
  # data/tiny.toml (the e2e test's site) with this run's seeds and output folder.
  sed -e "s#\"scenarios/tiny.toml\"#\"$root/data/scenarios/tiny.toml\"#" \
      -e "s#session = \"pre\", seed = 7#session = \"pre\", seed = $((100 + 2 * k))#" \
      -e "s#session = \"post\", seed = 8#session = \"post\", seed = $((101 + 2 * k))#" \
      -e "s#^name = \"tiny-wreck\"#name = \"tiny-wreck-seed-$k\"#" \
      -e "s#^dir = .*#dir = \"out\"#" "$root/data/tiny.toml" > "$dir/config.toml"
  grep -q "seed = $((101 + 2 * k)) }" "$dir/config.toml" \
    || { echo "data/tiny.toml no longer has the seeds 7/8 this script replaces" >&2; exit 1; }
  "$exe" run "$dir/config.toml" --jobs 2 > "$dir/run.log" 2>&1 || { echo "seed $k: run failed (see $dir/run.log)"; continue; }
  "$exe" evaluate "$dir/config.toml" > "$dir/evaluate.log" 2>&1 || echo "seed $k: evaluate failed"
  echo "seed $k done"
done
python3 "$root/bench/change_coverage/nees.py" "$out"/seed_*/out
