#!/usr/bin/env bash
# Makes the installable Unity package: a UPM tarball (what Package Manager's
# "Add package from tarball..." takes) with the self-contained native plugin.
#   target/unity-package/com.vrparity.calibration-<version>.tgz
#
# Steps: the release plugin into unity/Plugins/ (scripts/build-unity-plugin.sh,
# which checks it is self-contained and writes its importer .meta); the package
# copied to a staging folder with LICENSE.md (both licences), CHANGELOG.md and
# "Third Party Notices.md" (crates by cargo-about from Cargo.lock; OpenCV's and
# its bundled libraries' licence files from the OpenCV build; librealsense);
# .meta files for everything added; then `package/...` tarred with fixed owner,
# order and times, so the same inputs give the same archive.
#
# Options are passed to scripts/build-unity-plugin.sh (--features, --bundle-realsense).
#   --skip-build   package what is already in unity/Plugins/ (tests, CI)
#   --out DIR      output folder (default target/unity-package)
# Environment: VRPARITY_REPO_URL replaces the placeholder base of the URLs in
# package.json (documentationUrl, changelogUrl, licensesUrl).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

out="$root/target/unity-package"
build=1
build_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --skip-build) build=0; shift ;;
    --out) out=$(realpath -m "$2"); shift 2 ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) build_args+=("$1"); shift ;;
  esac
done

command -v cargo-about >/dev/null || { echo "package-unity: cargo-about not found (scripts/setup.sh installs it)" >&2; exit 1; }
[ "$build" = 1 ] && scripts/build-unity-plugin.sh "${build_args[@]}"
[ -f unity/Plugins/Linux/x86_64/libvrparity.so ] || { echo "package-unity: unity/Plugins/Linux/x86_64/libvrparity.so missing (run without --skip-build)" >&2; exit 1; }

version=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["version"])' unity/package.json)
name=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["name"])' unity/package.json)
stage="$out/stage"
pkg="$stage/package"
rm -rf "$stage"
mkdir -p "$pkg" "$out"

# The package as Unity sees it: no editor backups, no stray build files.
tar -C unity --exclude='*.swp' --exclude='*~.meta' -cf - . | tar -C "$pkg" -xf -

if [ -n "${VRPARITY_REPO_URL:-}" ]; then
  sed -i "s#https://example.invalid/vrparity#${VRPARITY_REPO_URL%/}#g" "$pkg/package.json"
else
  echo "package-unity: VRPARITY_REPO_URL not set: package.json keeps the placeholder URLs" >&2
fi

{
  echo "# Licence"
  echo
  echo '```'
  cat LICENSE
  echo '```'
  echo
  echo "## MIT"
  echo
  echo '```'
  cat LICENSE-MIT
  echo '```'
  echo
  echo "## Apache-2.0"
  echo
  echo '```'
  cat LICENSE-APACHE
  echo '```'
} >"$pkg/LICENSE.md"

notices="$pkg/Third Party Notices.md"
# cargo-about reads every locked crate (all targets); fetch them from crates.io
# first, then run it offline (--frozen: no other network access).
cargo fetch --locked --quiet
cargo about generate --frozen --config scripts/notices/about.toml --output-file "$notices" scripts/notices/about.hbs
opencv_prefix=$(cat .opencv/prefix)
{
  echo
  echo "## OpenCV 5.1 (Apache-2.0)"
  echo
  echo "Linked statically into the plugin (modules core, imgproc, objdetect, geometry, features, flann, imgcodecs, videoio)."
  echo "Copyright the OpenCV authors; licensed under the Apache License 2.0, whose text is in LICENSE.md."
  echo "The libraries OpenCV bundles, with their own licences:"
  for f in "$opencv_prefix"/share/licenses/opencv5/*; do
    echo
    echo "### $(basename "$f")"
    echo
    echo '```'
    cat "$f"
    echo '```'
  done
  echo
  echo "## AprilTag 3.3.0 (BSD-2-Clause)"
  echo
  echo "Compiled into the plugin (its quad detector is the marker detector's fallback)."
  echo
  echo '```'
  cat .apriltag/LICENSE.md
  echo '```'
  echo
  echo "## Intel RealSense SDK 2.0, librealsense (Apache-2.0)"
  echo
  echo "Only in the RealSense build, where librealsense2.so (Linux) or realsense2.dll (Windows) is shipped beside the plugin."
  echo "Copyright Intel Corporation; licensed under the Apache License 2.0, whose text is in LICENSE.md."
} >>"$notices"

scripts/unity-meta.sh "$pkg"

tarball="$out/$name-$version.tgz"
tar -C "$stage" --sort=name --owner=0 --group=0 --numeric-owner --mtime='2000-01-01 00:00Z' \
  -cf - package | gzip -n -9 >"$tarball"
rm -rf "$stage"
echo "$tarball ($(du -h "$tarball" | cut -f1))"
