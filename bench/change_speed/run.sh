#!/usr/bin/env bash
# Change-stage speed: all four methods of one pair of two ~5 M-sounding sessions at 5 cm cells.
# Runs the pipeline once (simulation included; minutes), then reruns only the change stage
# REPEAT times (default 3) and prints a table: soundings, compared cells, and the change
# stage's wall time and peak memory per run (the target is <= 5 s on 2 cores).
# usage: bench/change_speed/run.sh [REPEAT]   (from anywhere; outputs in bench/out/change_speed)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
repeat="${1:-3}"
(cd "$root" && cargo build --release --locked -p seachange-pipeline)
exe="${CARGO_TARGET_DIR:-$root/target}/release/seachange"
out="$root/bench/out/change_speed"
mkdir -p "$root/bench/out"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(date -u +%Y-%m-%d)"
"$exe" run "$here/config.toml" --jobs 2 > "$root/bench/out/change_speed.log" 2>&1
cp "$out/provenance.json" "$out/provenance_0.json"
for k in $(seq 1 "$repeat"); do
  "$exe" run "$here/config.toml" --jobs 2 --force change >> "$root/bench/out/change_speed.log" 2>&1
  cp "$out/provenance.json" "$out/provenance_$k.json"
done
python3 - "$out" "$repeat" <<'PY'
import json, sys
out, repeat = sys.argv[1], int(sys.argv[2])
summary = json.load(open(f"{out}/summary.json"))
snd = {s: summary["sessions"][s]["soundings"] for s in summary["sessions"]}
print("soundings per session:", ", ".join(f"{s} {n/1e6:.2f} M" for s, n in sorted(snd.items())))
pair = summary["changes"]["pre__post"]
cells = {m: pair[m]["compared_cells"] for m in ("dr", "aided", "slam", "merged") if m in pair}
print("compared cells:", ", ".join(f"{m} {c/1e6:.2f} M" for m, c in cells.items()))
print("| run | change wall (s) | peak RSS (MB) |")
print("|---|---|---|")
for k in range(1, repeat + 1):
    p = json.load(open(f"{out}/provenance_{k}.json"))
    st = [s for s in p["stages"] if s["node"].startswith("change[")][0]
    rss = (st.get("peak_rss_bytes") or float("nan")) / 1e6
    print(f"| {k} | {st['wall_s']:.2f} | {rss:.0f} |")
first = json.load(open(f"{out}/provenance_0.json"))
print(f"first full run: {first['wall_s']:.1f} s wall; per stage (s):")
print(", ".join(f"{s['node']} {s['wall_s']:.1f}" for s in first["stages"]))
PY
