#!/usr/bin/env bash
# Fetches the AprilTag 3 C sources that vrparity compiles into the plugin (its
# quad detector is the fallback for tags OpenCV's contour search misses:
# src/vision/apriltag.rs). The source is Debian's own upstream tarball of the
# library Debian ships as libapriltag-dev 3.3.0, checked against the sha256 of
# Debian's .dsc; build.rs compiles it with the `cc` crate (no cmake, no shared
# library: the plugin stays one file).
#
# Cached outside the checkout:
#   ${VRPARITY_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/vrparity}/apriltag-<version>/
# and linked into the checkout as .apriltag (read through .cargo/config.toml).
# Prints the source directory. Safe to run repeatedly.
set -euo pipefail
cd "$(dirname "$0")/.."

version=3.3.0
sha256=68ef6640f55aac6566ba8d030a4e7d960446d5b9340dfb61e79b9f92a08b1032
url=http://deb.debian.org/debian/pool/main/a/apriltag/apriltag_${version}.orig.tar.gz

cache=${VRPARITY_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/vrparity}
src=$cache/apriltag-$version

if [ ! -f "$src/apriltag_quad_thresh.c" ]; then
  mkdir -p "$cache"
  archive=$cache/apriltag_${version}.orig.tar.gz
  if ! echo "$sha256  $archive" | sha256sum -c --status 2>/dev/null; then
    echo "fetch-apriltag: downloading $url" >&2
    curl -fsSL --retry 3 -o "$archive.part" "$url"
    echo "$sha256  $archive.part" | sha256sum -c --status || {
      echo "fetch-apriltag: $url does not have sha256 $sha256" >&2
      rm -f "$archive.part"
      exit 1
    }
    mv "$archive.part" "$archive"
  fi
  # Unpacked beside, then renamed: a half-unpacked tree never looks complete.
  rm -rf "$src.part"
  mkdir -p "$src.part"
  tar -xzf "$archive" -C "$src.part" --strip-components=1
  rm -rf "$src"
  mv "$src.part" "$src"
fi

ln -sfn "$src" .apriltag
echo "$src"
