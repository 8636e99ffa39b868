#!/usr/bin/env bash
# Writes the missing Unity .meta files of a package folder (default: unity/).
# A package installed from git or a tarball is read-only: Unity ignores an
# asset without its .meta. GUIDs are derived from the path inside the package,
# so re-running never changes an existing one and a packaged copy gets the
# same GUIDs as the source tree.
#
# Native libraries get a PluginImporter .meta with the settings of their
# platform folder: Plugins/Linux/x86_64/*.so load in the Linux Editor and in
# Linux 64-bit players only, Plugins/Windows/x86_64/*.dll in the Windows Editor
# and Windows 64-bit players only. They are build outputs (gitignored, like
# their .meta): scripts/build-unity-plugin.sh and scripts/package-unity.sh
# call this script after copying them.
#   scripts/unity-meta.sh [PACKAGE_DIR]
set -euo pipefail
root=${1:-"$(dirname "$0")/../unity"}
cd "$root"

guid() { printf 'vrparity-unity:%s' "$1" | md5sum | cut -c1-32; }

# Arguments: guid, editor OS (Linux|Windows), the Standalone target enabled
# (Linux64|Win64) and its CPU value.
plugin_meta() {
  local g=$1 os=$2 target=$3 cpu=$4 t exclude
  printf 'fileFormatVersion: 2\nguid: %s\nPluginImporter:\n  externalObjects: {}\n  serializedVersion: 2\n  iconMap: {}\n  executionOrder: {}\n  defineConstraints: []\n  isPreloaded: 0\n  isOverridable: 0\n  isExplicitlyReferenced: 0\n  validateReferences: 1\n  platformData:\n' "$g"
  printf '  - first:\n      : Any\n    second:\n      enabled: 0\n      settings:\n        Exclude Editor: 0\n'
  for t in Linux64 OSXUniversal Win Win64; do
    exclude=1; [ "$t" = "$target" ] && exclude=0
    printf '        Exclude %s: %s\n' "$t" "$exclude"
  done
  printf '  - first:\n      Any: \n    second:\n      enabled: 0\n      settings: {}\n'
  printf '  - first:\n      Editor: Editor\n    second:\n      enabled: 1\n      settings:\n        CPU: x86_64\n        DefaultValueInitialized: true\n        OS: %s\n' "$os"
  for t in Linux64 OSXUniversal Win Win64; do
    if [ "$t" = "$target" ]; then
      printf '  - first:\n      Standalone: %s\n    second:\n      enabled: 1\n      settings:\n        CPU: %s\n' "$t" "$cpu"
    else
      printf '  - first:\n      Standalone: %s\n    second:\n      enabled: 0\n      settings:\n        CPU: None\n' "$t"
    fi
  done
  printf '  userData: \n  assetBundleName: \n  assetBundleVariant: \n'
}

write_meta() { # path
  local path=$1 meta="$1.meta" g
  [ -e "$meta" ] && return 0
  g=$(guid "$path")
  if [ -d "$path" ]; then
    printf 'fileFormatVersion: 2\nguid: %s\nfolderAsset: yes\nDefaultImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta"
    return 0
  fi
  case "$path" in
    ./Plugins/Linux/x86_64/*.so|./Plugins/Linux/x86_64/*.so.*) plugin_meta "$g" Linux Linux64 x86_64 >"$meta" ;;
    ./Plugins/Windows/x86_64/*.dll) plugin_meta "$g" Windows Win64 AMD64 >"$meta" ;;
    ./Plugins/*) echo "unity-meta: $path: no importer settings for this platform folder" >&2; return 1 ;;
    *.cs) printf 'fileFormatVersion: 2\nguid: %s\nMonoImporter:\n  externalObjects: {}\n  serializedVersion: 2\n  defaultReferences: []\n  executionOrder: 0\n  icon: {instanceID: 0}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *.asmdef) printf 'fileFormatVersion: 2\nguid: %s\nAssemblyDefinitionImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    ./package.json) printf 'fileFormatVersion: 2\nguid: %s\nPackageManifestImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *.png) printf 'fileFormatVersion: 2\nguid: %s\nTextureImporter:\n  serializedVersion: 11\n  mipmaps:\n    enableMipMap: 1\n  textureType: 0\n  textureShape: 1\n  alphaUsage: 0\n  sRGBTexture: 1\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *.md|*.json|*.txt|*.xml) printf 'fileFormatVersion: 2\nguid: %s\nTextScriptImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *) printf 'fileFormatVersion: 2\nguid: %s\nDefaultImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
  esac
}

# Folders ending in ~ are hidden from Unity's importer and need no .meta; the
# contents of Samples~ do: Package Manager copies them into Assets/ with them.
find . -mindepth 1 \( -name '*~' ! -name 'Samples~' -prune \) -o \( ! -name '*.meta' ! -name 'Samples~' -print \) | sort | while read -r p; do
  write_meta "$p"
done
