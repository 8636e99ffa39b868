#!/usr/bin/env bash
# Runs every check of the project: formatting, lints, Rust unit and integration
# tests (including the C harness and the header drift check), the camera
# features and the Unity package.
#
# The fuzz targets run briefly, inside `cargo test --all-targets`:
# tests/fuzz_corpus.rs replays every committed seed (fuzz/corpus/<target>/)
# and every known crash (fuzz/known-crashes/) through exactly the body each
# libFuzzer binary runs (fuzz/bodies.rs). That finds no new inputs and runs
# without AddressSanitizer: the fuzzing itself is scripts/fuzz.sh SECONDS
# (its ASan build alone takes 25-55 minutes on 2 cores, more than CI's
# budget allows), the ASan replay is in scripts/sanitize.sh
# (docs/reliability.md).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy -D warnings"
cargo clippy --all-targets -- -D warnings
# Broken or private intra-doc links (cheap: no code generation).
echo "== cargo doc -D warnings"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --lib
echo "== cargo test"
cargo test --all-targets
cargo test --doc

# The plugin's own cameras: video files through OpenCV videoio, and RealSense
# recordings through the real librealsense runtime (from the pyrealsense2 wheel;
# it needs libpython loaded first). Only the feature-gated test crates.
echo "== camera features (uvc, realsense)"
(
  eval "$(scripts/realsense-runtime.sh)"
  export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="env LD_PRELOAD=$VRPARITY_REALSENSE_PRELOAD"
  cargo clippy --features uvc,realsense --lib --bins --test uvc --test realsense -- -D warnings
  cargo test --features uvc,realsense --test uvc
  # Sequential: recordings play in real time.
  cargo test --features uvc,realsense --test realsense -- --test-threads=1
)
echo "== C# (Unity package)"
scripts/test-csharp.sh
echo "== all checks passed"
