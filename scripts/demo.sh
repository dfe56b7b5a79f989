#!/usr/bin/env bash
# Sets up a fresh Debian machine (system packages), builds seachange in release mode and runs
# the demo end to end: simulate → ingest → navigation → SLAM → merge → grids (sessions and
# epochs) → change pairs and the monitoring series → report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked -p seachange-pipeline
"${CARGO_TARGET_DIR:-target}/release/seachange" run configs/demo.toml "$@"
# A four-epoch monitoring series (baseline, excavation, backfill, infill) on a small site.
"${CARGO_TARGET_DIR:-target}/release/seachange" run data/monitoring.toml "$@"
