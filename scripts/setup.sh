#!/usr/bin/env bash
# Installs the system packages vrparity builds and tests against (Debian 12),
# then OpenCV 5.1 from source (scripts/build-opencv.sh: about 12 minutes on
# 2 cores the first time, cached outside the checkout after that).
# Safe to run repeatedly: it only calls apt-get when something is missing.
set -euo pipefail

packages=(
  build-essential pkg-config clang libclang-dev   # C harness; clang for the opencv crate's binding generator
  cmake ninja-build                               # OpenCV 5.1 from source (scripts/build-opencv.sh)
  binutils                                        # readelf/objdump: the plugin's dependency check
  curl ca-certificates                            # AprilTag 3's source (scripts/fetch-apriltag.sh)
  valgrind                                        # scripts/sanitize.sh: the C harness under memcheck
  libapriltag-dev                                 # AprilTag 3 as shipped: the benchmarks' reference detector
  libusb-1.0-0 libpython3.11                      # librealsense runtime of the RealSense tests (scripts/realsense-runtime.sh)
  mono-mcs mono-runtime                           # C# compiler and runtime: the Unity package's tests (scripts/test-csharp.sh)
  nunit-console libnunit-framework2.6.3-cil       # NUnit 2.6 runner and nunit.framework.dll
)
# scripts/realsense-runtime.sh downloads the pyrealsense2 wheel with pip.
python3 -m pip --version >/dev/null 2>&1 || packages+=(python3-pip)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}" >&2
  if [ "$(id -u)" -eq 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust stable (rustup)" >&2; exit 1; }

# cargo-about writes the Unity package's "Third Party Notices.md" (scripts/package-unity.sh).
cargo_about_version=0.9.3
if [ "$(cargo about --version 2>/dev/null | awk '{print $2}')" != "$cargo_about_version" ]; then
  echo "setup: installing cargo-about $cargo_about_version (a few minutes, once)" >&2
  cargo install --locked --quiet cargo-about --version "$cargo_about_version" --features cli
fi

# The one OpenCV of the project, static, linked into the checkout as .opencv/.
"$(dirname "$0")/build-opencv.sh" >/dev/null

# AprilTag 3's C sources, compiled into the plugin by build.rs (.apriltag).
"$(dirname "$0")/fetch-apriltag.sh" >/dev/null
