#!/usr/bin/env bash
# Installs the real librealsense runtime for tests, without a camera and without
# Intel's SDK: the pyrealsense2 wheel from PyPI holds librealsense statically
# and exports its whole C API (rs2_*) from its extension module. This script
# lays that module out as a librealsense2 that pkg-config and the dynamic
# linker find, and prints the environment the build and the tests need:
#
#   eval "$(scripts/realsense-runtime.sh)"
#
# Idempotent: it downloads and unpacks only what is missing. The runtime goes
# to target/realsense-runtime/ (or $VRPARITY_REALSENSE_RUNTIME).
set -euo pipefail
cd "$(dirname "$0")/.."

version=2.59.1.11053
soname_version=2.59
root=${VRPARITY_REALSENSE_RUNTIME:-$PWD/target/realsense-runtime}
python=${PYTHON:-python3}

"$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' 2>/dev/null || {
  echo "realsense-runtime: needs Python 3.11 (the wheel is cp311); set PYTHON=" >&2; exit 1; }
libpython=/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0
[ -e "$libpython" ] || { echo "realsense-runtime: $libpython missing (apt-get install libpython3.11)" >&2; exit 1; }

mkdir -p "$root/wheel" "$root/lib/pkgconfig"
wheel=$(ls "$root"/wheel/pyrealsense2-"$version"-*.whl 2>/dev/null | head -n1 || true)
if [ -z "$wheel" ]; then
  echo "realsense-runtime: downloading pyrealsense2 $version from PyPI" >&2
  "$python" -m pip download --quiet --no-deps --only-binary=:all: \
    "pyrealsense2==$version" -d "$root/wheel" >&2
  wheel=$(ls "$root"/wheel/pyrealsense2-"$version"-*.whl | head -n1)
fi

module=$root/site/pyrealsense2/pyrealsense2.cpython-311-x86_64-linux-gnu.so
if [ ! -e "$module" ]; then
  echo "realsense-runtime: unpacking $(basename "$wheel")" >&2
  rm -rf "$root/site"
  "$python" -c 'import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])' \
    "$wheel" "$root/site"
fi

# The module is the library: link it as -lrealsense2, load it by its SONAME.
soname=$(readelf -d "$module" | sed -n 's/.*(SONAME).*\[\(.*\)\]/\1/p')
[ -n "$soname" ] || { echo "realsense-runtime: no SONAME in $module" >&2; exit 1; }
ln -sf "$module" "$root/lib/librealsense2.so"
ln -sf "$module" "$root/lib/$soname"

cat >"$root/lib/pkgconfig/realsense2.pc" <<PC
libdir=$root/lib
Name: realsense2
Description: librealsense $soname_version from the pyrealsense2 $version wheel (tests only)
Version: $soname_version.1
Libs: -L\${libdir} -lrealsense2
Cflags:
PC

cat <<ENV
export PKG_CONFIG_PATH="$root/lib/pkgconfig\${PKG_CONFIG_PATH:+:\$PKG_CONFIG_PATH}"
export LD_LIBRARY_PATH="$root/lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
export VRPARITY_REALSENSE_PYTHONPATH="$root/site"
export VRPARITY_REALSENSE_PRELOAD="$libpython"
ENV
