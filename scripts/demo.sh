#!/usr/bin/env bash
# Sets up a fresh Debian machine (system packages), builds seachange in release mode and runs
# the demo end to end: simulate → ingest → navigation → SLAM → merge → grids (sessions and
# epochs) → change pairs and the monitoring series → exports (BAG, hillshade, contours, QGIS
# project) → report; then the errors against the simulated truth (`seachange evaluate`) and a
# second run that adds them to the report; then checks the finished output tree
# (`seachange verify`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked -p seachange-pipeline
seachange="${CARGO_TARGET_DIR:-target}/release/seachange"
# `evaluate` writes evaluation_report.json, a keyed input file of the report stage: the second
# `run` rebuilds only the report, which then shows the accuracy against truth.
"$seachange" run configs/demo.toml "$@"
"$seachange" evaluate configs/demo.toml
"$seachange" run configs/demo.toml "$@"
# A four-epoch monitoring series (baseline, excavation, backfill, infill) on a small site.
"$seachange" run data/monitoring.toml "$@"
"$seachange" evaluate data/monitoring.toml
"$seachange" run data/monitoring.toml "$@"
"$seachange" -q verify configs/demo.toml > /dev/null
echo "verified: reports/demo matches its artifacts; QGIS project: reports/demo/site.qgs"
