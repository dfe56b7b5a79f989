# Shared by the benchmark scripts (source it): `seachange_exe ROOT` prints the binary to run —
# $SEACHANGE_EXE when set (e.g. a copy, so the workspace can be rebuilt while a benchmark
# runs), else a release build of the workspace at ROOT.
seachange_exe() {
  if [ -n "${SEACHANGE_EXE:-}" ]; then
    echo "$SEACHANGE_EXE"
  else
    (cd "$1" && cargo build --release --locked -p seachange-pipeline) >&2
    echo "${CARGO_TARGET_DIR:-$1/target}/release/seachange"
  fi
}
