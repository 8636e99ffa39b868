#!/usr/bin/env bash
# Builds the release native library and copies it into the Unity package:
#   unity/Plugins/Linux/x86_64/libvrparity.so     (on Linux)
#   unity/Plugins/Windows/x86_64/vrparity.dll     (on Windows, or with
#     VRPARITY_WINDOWS_TARGET=x86_64-pc-windows-msvc|gnu for a cross build)
# The copies are stripped of debug info, the Linux one is checked to be
# self-contained (scripts/check-plugin-deps.sh), and their importer .meta files
# are written (scripts/unity-meta.sh). They are build outputs (gitignored):
# run this before installing the package from disk; scripts/package-unity.sh
# runs it to make the installable .tgz.
#
# Options (docs/cameras.md, "Build variants"):
#   --features realsense,uvc   cargo features of the plugin (default: none)
#   --bundle-realsense         Linux: also copy the librealsense2 the plugin
#                              links (its SONAME file, found with ldd) next to
#                              it, and build with an $ORIGIN rpath so the
#                              plugin finds it there. Needs --features realsense.
set -euo pipefail
cd "$(dirname "$0")/.."

features=""
bundle_realsense=0
while [ $# -gt 0 ]; do
  case "$1" in
    --features) [ $# -ge 2 ] || { echo "build-unity-plugin: --features needs a value" >&2; exit 2; }
                features=$2; shift 2 ;;
    --features=*) features=${1#--features=}; shift ;;
    --bundle-realsense) bundle_realsense=1; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "build-unity-plugin: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
cargo_features=()
[ -n "$features" ] && cargo_features=(--features "$features")
if [ "$bundle_realsense" = 1 ] && [[ ",$features," != *,realsense,* ]]; then
  echo "build-unity-plugin: --bundle-realsense needs --features realsense" >&2
  exit 2
fi

case "$(uname -s)" in
  Linux)
    dir=unity/Plugins/Linux/x86_64
    if [ "$bundle_realsense" = 1 ]; then
      RUSTFLAGS="${RUSTFLAGS:+$RUSTFLAGS }-C link-arg=-Wl,-rpath,\$ORIGIN" \
        cargo build --release --lib "${cargo_features[@]}"
    else
      cargo build --release --lib "${cargo_features[@]}"
    fi
    install -D -m 0755 target/release/libvrparity.so "$dir/libvrparity.so"
    strip --strip-debug "$dir/libvrparity.so"
    echo "$dir/libvrparity.so ($(du -h "$dir/libvrparity.so" | cut -f1))${features:+, features $features}"
    if [ "$bundle_realsense" = 1 ]; then
      soname=$(objdump -p target/release/libvrparity.so | awk '$1 == "NEEDED" && $2 ~ /^librealsense2/ { print $2 }')
      [ -n "$soname" ] || { echo "build-unity-plugin: the plugin does not link librealsense2" >&2; exit 1; }
      path=$(ldd target/release/libvrparity.so | awk -v n="$soname" '$1 == n { print $3 }')
      [ -n "$path" ] && [ -f "$path" ] || { echo "build-unity-plugin: $soname not found (ldd); install librealsense2 or set LD_LIBRARY_PATH" >&2; exit 1; }
      install -m 0755 "$(readlink -f "$path")" "$dir/$soname"
      echo "$dir/$soname (from $path)"
    fi
    # The one file must load on a lab machine without OpenCV or libstdc++.
    deps_allow=()
    [ "$bundle_realsense" = 1 ] && deps_allow=(--allow librealsense2)
    scripts/check-plugin-deps.sh "${deps_allow[@]}" "$dir/libvrparity.so"
    ;;
  MINGW*|MSYS*|CYGWIN*)
    cargo build --release --lib "${cargo_features[@]}"
    install -D target/release/vrparity.dll unity/Plugins/Windows/x86_64/vrparity.dll
    echo "unity/Plugins/Windows/x86_64/vrparity.dll${features:+ (features $features)}"
    if [ "$bundle_realsense" = 1 ]; then
      echo "build-unity-plugin: on Windows copy realsense2.dll from the SDK's bin\\x64 next to vrparity.dll (docs/cameras.md)" >&2
    fi
    ;;
  *)
    echo "build-unity-plugin: unsupported host $(uname -s) (Linux x86_64 and Windows x86_64 are)" >&2
    exit 1
    ;;
esac

if [ -n "${VRPARITY_WINDOWS_TARGET:-}" ]; then
  cargo build --release --lib --target "$VRPARITY_WINDOWS_TARGET" "${cargo_features[@]}"
  install -D "target/$VRPARITY_WINDOWS_TARGET/release/vrparity.dll" unity/Plugins/Windows/x86_64/vrparity.dll
  echo "unity/Plugins/Windows/x86_64/vrparity.dll"
fi

# Importer settings per platform for every library just copied.
scripts/unity-meta.sh unity
