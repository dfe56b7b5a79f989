#!/usr/bin/env bash
# Sets up a fresh Debian machine (system packages), builds seachange in release mode and runs
# the demo end to end: simulate → ingest → navigation → SLAM → merge → grids (sessions and
# epochs) → change pairs and the monitoring series → exports (BAG, hillshade, contours, QGIS
# project) → report; then checks the finished output tree (`seachange verify`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked -p seachange-pipeline
"${CARGO_TARGET_DIR:-target}/release/seachange" run configs/demo.toml "$@"
# A four-epoch monitoring series (baseline, excavation, backfill, infill) on a small site.
"${CARGO_TARGET_DIR:-target}/release/seachange" run data/monitoring.toml "$@"
"${CARGO_TARGET_DIR:-target}/release/seachange" -q verify configs/demo.toml > /dev/null
echo "verified: reports/demo matches its artifacts; QGIS project: reports/demo/site.qgs"
