#!/usr/bin/env bash
# Writes the missing Unity .meta files of the package in unity/ (a package
# installed from git is read-only: Unity ignores an asset without its .meta).
# GUIDs are derived from the path, so re-running never changes an existing one.
# The plugin importer settings (unity/Plugins/**.meta) are written by hand.
# Run after adding a file to unity/; PackageTests fails on a missing .meta.
set -euo pipefail
cd "$(dirname "$0")/../unity"

guid() { printf 'vrparity-unity:%s' "$1" | md5sum | cut -c1-32; }

write_meta() { # path
  local path=$1 meta="$1.meta" g
  [ -e "$meta" ] && return 0
  g=$(guid "$path")
  if [ -d "$path" ]; then
    printf 'fileFormatVersion: 2\nguid: %s\nfolderAsset: yes\nDefaultImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta"
    return 0
  fi
  case "$path" in
    *.cs) printf 'fileFormatVersion: 2\nguid: %s\nMonoImporter:\n  externalObjects: {}\n  serializedVersion: 2\n  defaultReferences: []\n  executionOrder: 0\n  icon: {instanceID: 0}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *.asmdef) printf 'fileFormatVersion: 2\nguid: %s\nAssemblyDefinitionImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    ./package.json) printf 'fileFormatVersion: 2\nguid: %s\nPackageManifestImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *.md|*.json|*.txt) printf 'fileFormatVersion: 2\nguid: %s\nTextScriptImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
    *) printf 'fileFormatVersion: 2\nguid: %s\nDefaultImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$g" >"$meta" ;;
  esac
}

# Folders ending in ~ are hidden from Unity's importer and need no .meta; nor do
# the native libraries' folders' contents, whose .meta are hand-written.
find . -mindepth 1 \( -name '*~' -prune \) -o \( ! -name '*.meta' ! -name '*.so' ! -name '*.dll' -print \) | sort | while read -r p; do
  write_meta "$p"
done
