#!/usr/bin/env bash
# Speed and scale (issue 16): one simulated session of about 1, 5, 20 and 50 M soundings (256
# beams at 5 Hz, 100 m lines 2 m apart, the demo's wreck and terrain; only the number of lines
# grows), each run through the whole single-session pipeline on 2 workers (`--jobs 2`; a stage's
# own rayon work shares them), then once more with every stage but the simulation forced:
# that second run is the one measured. Prints a table per size: each stage's wall and CPU seconds,
# soundings per wall second and peak RSS (CPU and peak only for stages that ran alone), and
# the run's wall time with the simulation excluded.
# `site` instead of a size runs the three-session site of about 5 M soundings (pre-a, pre-b,
# post; two lines each) with merge and change (both pre-vs-pre and pre-vs-post pairs, epochs).
# usage: bench/scale/run.sh [MILLIONS|site ...]   (default: 1 5 20 50; outputs under bench/out/scale/)
# SEACHANGE_EXE=path uses that binary instead of building one.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
sizes=("$@")
[ ${#sizes[@]} -eq 0 ] && sizes=(1 5 20 50)
source "$root/bench/lib.sh"
exe="$(seachange_exe "$root")"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(free -g | awk '/Mem:/ {print $2}') GiB, $(date -u '+%Y-%m-%d %H:%M UTC')"
for m in "${sizes[@]}"; do
  if [ "$m" = site ]; then
    out="$root/bench/out/scale/site"; lines=2
    rm -rf "$out" && mkdir -p "$out"
    python3 "$here/scenario.py" "$lines" site > "$out/scenario.toml"
    {
      printf '[site]\nname = "scale-site"\norigin_lat_deg = 27.52\norigin_lon_deg = -93.47\ncrs = "EPSG:32615"\n'
      seed=16
      for s in pre-a pre-b post; do
        epoch=pre; [ "$s" = post ] && epoch=post
        printf '\n[[sessions]]\nname = "%s"\nsimulate = { scenario = "scenario.toml", session = "%s", seed = %d }\nepoch = "%s"\n' "$s" "$s" "$seed" "$epoch"
        seed=$((seed + 1))
      done
      printf '\n[[changes]]\nfrom = "pre-a"\nto = "pre-b"\n\n[[changes]]\nfrom = "pre-a"\nto = "post"\n\n[[changes]]\nfrom_epoch = "pre"\nto_epoch = "post"\n\n[output]\ndir = "out"\n'
    } > "$out/config.toml"
  else
    out="$root/bench/out/scale/${m}M"
    rm -rf "$out" && mkdir -p "$out"
    # ~620 k soundings per 100 m line (500 s at 5 Hz, ~250 valid beams of 256), ~440 k for
    # the 2 cross lines.
    lines=$(python3 -c "print(max(1, round(($m * 1e6 - 440e3) / 620e3)))")
    python3 "$here/scenario.py" "$lines" > "$out/scenario.toml"
    cat > "$out/config.toml" <<TOML
[site]
name = "scale-${m}M"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "dive"
simulate = { scenario = "scenario.toml", session = "dive", seed = 16 }
epoch = "pre"

[output]
dir = "out"
TOML
  fi
  "$exe" run "$out/config.toml" --jobs 2 > "$out/run.log" 2>&1 || {
    echo "${m}: run failed (see $out/run.log)"; tail -5 "$out/run.log"; continue; }
  # The measured run: every stage but the simulation again (its bundles stay cached), so the
  # run's wall time is the pipeline's without the simulation.
  forces=$(python3 -c "import json,sys; p=json.load(open(sys.argv[1])); print(' '.join(sorted({'--force ' + st['stage'] for st in p['stages'] if st['stage'] != 'simulate'})))" "$out/out/provenance.json")
  # shellcheck disable=SC2086
  "$exe" run "$out/config.toml" --jobs 2 $forces > "$out/forced.log" 2>&1 || {
    echo "${m}: forced run failed (see $out/forced.log)"; tail -5 "$out/forced.log"; continue; }
  python3 "$here/table.py" "$out" "$m" "$lines"
done
