#!/usr/bin/env bash
# Runs the test suite (installs missing system packages first).
#
# The report is checked in a real headless Chromium: SEACHANGE_BROWSER_TESTS=1 by default, so
# setup installs `chromium` and a browser that is missing or cannot run fails the tests. Opt out
# explicitly with SEACHANGE_BROWSER_TESTS=0 (the browser check is then skipped with a message).
set -euo pipefail
cd "$(dirname "$0")/.."
export SEACHANGE_BROWSER_TESTS="${SEACHANGE_BROWSER_TESTS:-1}"
if [ "$SEACHANGE_BROWSER_TESTS" != 1 ]; then
  echo "test: SEACHANGE_BROWSER_TESTS=$SEACHANGE_BROWSER_TESTS set by the caller — the report's browser check will be skipped" >&2
fi
bash scripts/setup.sh
cargo test --workspace --locked "$@"
