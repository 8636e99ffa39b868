#!/usr/bin/env bash
# Builds the release native library and copies it into the Unity package:
#   unity/Plugins/Linux/x86_64/libvrparity.so     (on Linux)
#   unity/Plugins/Windows/x86_64/vrparity.dll     (on Windows, or with
#     VRPARITY_WINDOWS_TARGET=x86_64-pc-windows-msvc|gnu for a cross build)
# The copies are stripped of debug info. They are build outputs (gitignored):
# run this before installing the package from disk or tagging a release.
set -euo pipefail
cd "$(dirname "$0")/.."

case "$(uname -s)" in
  Linux)
    cargo build --release --lib
    install -D -m 0755 target/release/libvrparity.so unity/Plugins/Linux/x86_64/libvrparity.so
    strip --strip-debug unity/Plugins/Linux/x86_64/libvrparity.so
    echo "unity/Plugins/Linux/x86_64/libvrparity.so ($(du -h unity/Plugins/Linux/x86_64/libvrparity.so | cut -f1))"
    ;;
  MINGW*|MSYS*|CYGWIN*)
    cargo build --release --lib
    install -D target/release/vrparity.dll unity/Plugins/Windows/x86_64/vrparity.dll
    echo "unity/Plugins/Windows/x86_64/vrparity.dll"
    ;;
  *)
    echo "build-unity-plugin: unsupported host $(uname -s) (Linux x86_64 and Windows x86_64 are)" >&2
    exit 1
    ;;
esac

if [ -n "${VRPARITY_WINDOWS_TARGET:-}" ]; then
  cargo build --release --lib --target "$VRPARITY_WINDOWS_TARGET"
  install -D "target/$VRPARITY_WINDOWS_TARGET/release/vrparity.dll" unity/Plugins/Windows/x86_64/vrparity.dll
  echo "unity/Plugins/Windows/x86_64/vrparity.dll"
fi
