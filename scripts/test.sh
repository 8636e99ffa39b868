#!/usr/bin/env bash
# Runs every check of the project: formatting, lints, Rust unit and integration
# tests (including the C harness and the header drift check).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy -D warnings"
cargo clippy --all-targets -- -D warnings
echo "== cargo test"
cargo test --all-targets
cargo test --doc
echo "== C# (Unity package)"
scripts/test-csharp.sh
echo "== all checks passed"
