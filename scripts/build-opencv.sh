#!/usr/bin/env bash
# Builds the one OpenCV that vrparity links (tests, benches, CLI and plugin):
# OpenCV 5.1 from the source that PyPI's opencv-contrib-python-headless sdist
# carries, static and position-independent, only the modules vrparity uses,
# nothing downloaded during the build (no IPP, OpenCL, TBB, ADE, FFmpeg).
#
# The result is cached outside the checkout, keyed by version and build flags:
#   ${VRPARITY_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/vrparity}/opencv-<version>-<key>/
# A second run finds it and returns at once. The first run takes about
# 10 minutes on 2 cores (download 20 s, build the rest).
#
#   scripts/build-opencv.sh          build if needed, link it into the checkout as
#                                    .opencv/ (read through .cargo/config.toml),
#                                    print the install prefix
set -euo pipefail
cd "$(dirname "$0")/.."

version=5.1.0.95
sdist=opencv_contrib_python_headless-$version.tar.gz
sdist_sha256=5044818ec42c92175611f04c789927e6d99eab2d3fccbd413aae3f7747b5eb42

# imgcodecs (JPEG only) and videoio are built for the `uvc` feature; the default
# plugin links neither (the linker keeps only the archives' members it uses).
modules=core,imgproc,flann,geometry,features,objdetect,imgcodecs,videoio
cmake_args=(
  -G Ninja
  -DCMAKE_BUILD_TYPE=Release
  -DBUILD_SHARED_LIBS=OFF
  -DCMAKE_POSITION_INDEPENDENT_CODE=ON
  "-DCMAKE_C_FLAGS=-ffunction-sections -fdata-sections"
  "-DCMAKE_CXX_FLAGS=-ffunction-sections -fdata-sections"
  -DBUILD_LIST=$modules
  -DBUILD_ZLIB=ON -DWITH_JPEG=ON -DBUILD_JPEG=ON
  -DWITH_IPP=OFF -DWITH_OPENCL=OFF -DWITH_TBB=OFF -DWITH_ADE=OFF -DWITH_ITT=OFF
  -DWITH_OPENMP=OFF -DWITH_LAPACK=OFF -DWITH_EIGEN=OFF -DWITH_PROTOBUF=OFF
  -DWITH_FLATBUFFERS=OFF -DWITH_KLEIDICV=OFF -DWITH_CAROTENE=OFF -DWITH_FASTCV=OFF
  -DWITH_CUDA=OFF -DWITH_VULKAN=OFF -DWITH_VA=OFF -DWITH_VA_INTEL=OFF
  -DWITH_FFMPEG=OFF -DWITH_GSTREAMER=OFF -DWITH_V4L=ON -DWITH_1394=OFF
  -DWITH_OBSENSOR=OFF -DWITH_GTK=OFF -DWITH_QT=OFF -DWITH_WAYLAND=OFF
  -DWITH_PNG=OFF -DWITH_SPNG=OFF -DWITH_TIFF=OFF -DWITH_WEBP=OFF -DWITH_OPENJPEG=OFF
  -DWITH_JASPER=OFF -DWITH_OPENEXR=OFF -DWITH_AVIF=OFF -DWITH_JPEGXL=OFF -DWITH_IMGCODEC_GIF=OFF
  -DBUILD_TESTS=OFF -DBUILD_PERF_TESTS=OFF -DBUILD_EXAMPLES=OFF -DBUILD_DOCS=OFF
  -DBUILD_opencv_apps=OFF -DBUILD_JAVA=OFF -DBUILD_opencv_python3=OFF -DBUILD_opencv_js=OFF
  -DOPENCV_GENERATE_PKGCONFIG=OFF -DOPENCV_FORCE_3RDPARTY_BUILD=OFF
)
key=$(printf '%s\n' "$version" "${cmake_args[@]}" | sha256sum | cut -c1-12)
cache=${VRPARITY_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/vrparity}
prefix=$cache/opencv-$version-$key

# Links the build into the checkout as .opencv/{include,lib} (symlinks, one
# directory each), where .cargo/config.toml points the opencv crate.
link_checkout() {
  rm -rf .opencv
  mkdir -p .opencv/lib
  ln -s "$prefix/include/opencv5" .opencv/include
  for a in "$prefix"/lib/*.a; do
    ln -s "$a" .opencv/lib/
  done
  # OpenCV names its own copies liblibjpeg-turbo.a, liblibharfbuzz.a; the
  # opencv crate strips one "lib": link them as libjpeg-turbo.a, ….
  for a in "$prefix"/lib/opencv5/3rdparty/*.a; do
    n=$(basename "$a"); m=${n#lib}
    case $m in lib*) ;; *) m=$n ;; esac
    ln -s "$a" ".opencv/lib/$m"
  done
  echo "$prefix" >.opencv/prefix
}

print_result() {
  link_checkout
  if [ "${1:-}" = "--env" ]; then
    echo "export OPENCV_PREFIX='$prefix'"
  else
    echo "$prefix"
  fi
}

if [ -f "$prefix/.complete" ]; then
  print_result "${1:-}"
  exit 0
fi

mkdir -p "$cache"
exec 9>"$cache/.opencv-build.lock"
flock 9 # another build of the same cache (a parallel CI job) finishes first
if [ -f "$prefix/.complete" ]; then print_result "${1:-}"; exit 0; fi

for tool in cmake ninja g++ python3; do
  command -v $tool >/dev/null || { echo "build-opencv: $tool not found (scripts/setup.sh installs it)" >&2; exit 1; }
done

work=$cache/build-$version-$key
rm -rf "$work" "$prefix"
mkdir -p "$work"
src_archive=$cache/$sdist
if ! echo "$sdist_sha256  $src_archive" | sha256sum -c --status 2>/dev/null; then
  echo "build-opencv: downloading the OpenCV $version source (PyPI sdist, 156 MB)" >&2
  printf 'scikit-build==0.18.1\n' >"$work/constraints.txt"
  PIP_CONSTRAINT="$work/constraints.txt" python3 -m pip download -q --no-deps \
    --no-binary=opencv-contrib-python-headless "opencv-contrib-python-headless==$version" -d "$work/dl" >&2
  mv "$work/dl/$sdist" "$src_archive"
  echo "$sdist_sha256  $src_archive" | sha256sum -c --status ||
    { echo "build-opencv: $sdist does not match its pinned sha256" >&2; rm -f "$src_archive"; exit 1; }
fi
echo "build-opencv: building OpenCV $version ($modules) into $prefix; about 10 minutes on 2 cores" >&2
top=${sdist%.tar.gz}
tar xzf "$src_archive" -C "$work" --wildcards "$top/opencv/*"
start=$(date +%s)
cmake -S "$work/$top/opencv" -B "$work/build" "${cmake_args[@]}" -DCMAKE_INSTALL_PREFIX="$prefix" \
  >"$work/configure.log" 2>&1 || { tail -40 "$work/configure.log" >&2; exit 1; }
cmake --build "$work/build" --parallel "$(nproc)" >"$work/build.log" 2>&1 || { tail -40 "$work/build.log" >&2; exit 1; }
cmake --install "$work/build" >"$work/install.log" 2>&1 || { tail -20 "$work/install.log" >&2; exit 1; }
echo "build-opencv: built in $(($(date +%s) - start)) s" >&2
rm -rf "$work"
touch "$prefix/.complete"
print_result "${1:-}"
