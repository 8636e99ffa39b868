#!/usr/bin/env bash
# Runs every cargo-fuzz target (fuzz/fuzz_targets) for SECONDS each, one after
# the other, on a copy of its committed seed corpus (fuzz/corpus/<target>),
# and fails on the first crash, panic, leak, timeout or out-of-memory. Stable
# Rust through RUSTC_BOOTSTRAP (libFuzzer and ASan need nightly flags).
#
#   scripts/fuzz.sh SECONDS [TARGET...]
#
# A log per target and libFuzzer's final statistics (executions, coverage)
# go to target/fuzz-logs/; a crash leaves its input in fuzz/artifacts/<target>/.
#
# VRPARITY_FUZZ_PREBUILT=1 runs the binaries already built by
# `cargo fuzz build --debug-assertions` (fuzz/target) as they are, with the
# same options, instead of rebuilding: a long campaign while the sources
# change.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:?usage: scripts/fuzz.sh SECONDS [TARGET...]}
shift
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cd fuzz && cargo fuzz list)
fi
# One build for all targets (ASan, debug assertions on: overflow is a crash).
prebuilt=${VRPARITY_FUZZ_PREBUILT:-0}
bin_dir=fuzz/target/x86_64-unknown-linux-gnu/release
if [ "$prebuilt" != 1 ]; then
  cargo fuzz build --debug-assertions
fi
logs=target/fuzz-logs
mkdir -p "$logs"
for t in "${targets[@]}"; do
  # The committed corpus stays as committed: new inputs go to a scratch copy.
  work=target/fuzz-corpus/$t
  rm -rf "$work"
  mkdir -p "$work"
  cp -r "fuzz/corpus/$t/." "$work/" 2>/dev/null || true
  echo "== fuzz $t for ${seconds}s"
  # -rss_limit_mb: a blow-up is a failure; -timeout: so is a hang (per input).
  options=(-max_total_time="$seconds" -rss_limit_mb=2048 -timeout=20
    -max_len=65536 -print_final_stats=1)
  if [ "$prebuilt" = 1 ]; then
    mkdir -p "fuzz/artifacts/$t"
    run=("$bin_dir/$t" -artifact_prefix="fuzz/artifacts/$t/" "$work" "${options[@]}")
  else
    run=(cargo fuzz run --debug-assertions "$t" "$work" -- "${options[@]}")
  fi
  if ! "${run[@]}" >"$logs/$t.log" 2>&1; then
    tail -n 60 "$logs/$t.log"
    echo "fuzz: target $t failed (log: $logs/$t.log)" >&2
    exit 1
  fi
  grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb)|cov: " "$logs/$t.log" | tail -n 3
done
echo "== fuzz: ${#targets[@]} targets, ${seconds}s each, no crash"
