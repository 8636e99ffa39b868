#!/usr/bin/env bash
# Runs the tests under the sanitizers (docs/reliability.md):
#  1. AddressSanitizer: the Rust tests of the library, the ABI, the readers,
#     the CLI (its binary instrumented too), the stress tests, every fuzz
#     target's committed corpus and known crashes (tests/fuzz_corpus.rs), and
#     the C harness and the C replay (compiled with
#     -fsanitize=address against the ASan-instrumented plugin). Stable Rust
#     through RUSTC_BOOTSTRAP; its own target directory (target/asan).
#  2. valgrind (memcheck, leaks) on the C harness against the ordinary build.
# Any report fails the script.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh >/dev/null
triple=x86_64-unknown-linux-gnu

echo "== AddressSanitizer: Rust tests and the C programs"
(
  export RUSTC_BOOTSTRAP=1
  export RUSTFLAGS="-Zsanitizer=address"
  export RUSTDOCFLAGS="-Zsanitizer=address"
  export CARGO_TARGET_DIR=target/asan
  # The C programs link the ASan runtime of the C compiler; the plugin's
  # instrumentation uses the same interface.
  export VRPARITY_C_FLAGS="-fsanitize=address -fno-omit-frame-pointer"
  # Leaks too; OpenCV's static initialisers keep a few allocations for the
  # process's lifetime, reported as reachable, not as leaks.
  export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=1"
  cargo test --target "$triple" --lib \
    --test persist --test hardening --test stress --test ffi_session \
    --test feed_frame --test session --test cli_hardening \
    --test fuzz_corpus --test c_harness
)

echo "== valgrind: the C harness"
VRPARITY_C_RUNNER="valgrind --error-exitcode=99 --leak-check=full --errors-for-leak-kinds=definite,indirect --track-origins=yes --quiet" \
  cargo test --test c_harness c_harness_passes -- --exact --nocapture

echo "== sanitizers: no report"
