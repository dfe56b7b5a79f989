#!/usr/bin/env bash
# Merge at scale (issue 11's speed target): a synthetic 10-session site of ≈ 10 M soundings
# built from the demo scenario's survey plans with new noise seeds (7 × pre-large, 1 ×
# pre-small, 2 × post: the same wreck surveyed ten times), run to the merge, then the merge
# alone again (`--force merge`), printing the merge node's wall, CPU and peak memory.
# usage: bench/merge_scale/run.sh   (from anywhere; outputs under bench/out/merge_scale/)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="$root/bench/out/merge_scale"
mkdir -p "$out"
source "$root/bench/lib.sh"
exe="$(seachange_exe "$root")"
{
  cat <<TOML
[site]
name = "merge-scale"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"
TOML
  k=0
  for plan in pre-large pre-large pre-large pre-large pre-large pre-large pre-large pre-small post post; do
    epoch=pre; [ "$plan" = post ] && epoch=post
    cat <<TOML

[[sessions]]
name = "s$k-$plan"
simulate = { scenario = "demo", session = "$plan", seed = $((5000 + k)) }
epoch = "$epoch"
TOML
    k=$((k + 1))
  done
  cat <<TOML

[grid]
methods = ["merged"]
soundings = "none"

[output]
dir = "out"
TOML
} > "$out/config.toml"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
"$exe" run "$out/config.toml" > "$out/first.log" 2>&1
grep -E "^merge" "$out/first.log"
"$exe" run "$out/config.toml" --force merge > "$out/forced.log" 2>&1
grep -E "^merge" "$out/forced.log"
python3 - "$out/out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
n = sum(v.get("soundings", 0) for v in s.get("sessions", {}).values())
print(f"sessions: {len(s.get('sessions', {}))}, soundings ingested: {n:,}")
PY
