#!/usr/bin/env bash
# Checks that a built Linux plugin is one self-contained file (issue 12):
#   - readelf -d: it needs nothing beyond libc, libm, libgcc_s, libpthread,
#     libdl, librt and ld-linux (no OpenCV, no libstdc++);
#   - objdump -T: no glibc symbol version newer than GLIBC_2.35 (Ubuntu 22.04).
# Extra allowed libraries (librealsense2 bundled beside it) may be named with
# --allow NAME (a prefix of the SONAME). Exit 0 when it passes; otherwise
# every offending entry is printed.
#   scripts/check-plugin-deps.sh [--allow librealsense2] path/to/libvrparity.so
set -euo pipefail
allowed=(libc.so libm.so libgcc_s.so libpthread.so libdl.so librt.so ld-linux)
max_glibc=2.35
file=""
while [ $# -gt 0 ]; do
  case "$1" in
    --allow) allowed+=("$2"); shift 2 ;;
    *) file=$1; shift ;;
  esac
done
[ -n "$file" ] && [ -f "$file" ] || { echo "check-plugin-deps: no such file '$file'" >&2; exit 2; }
for tool in readelf objdump; do
  command -v $tool >/dev/null || { echo "check-plugin-deps: $tool not found (binutils)" >&2; exit 2; }
done

bad=0
while read -r lib; do
  ok=0
  for a in "${allowed[@]}"; do
    [[ "$lib" == "$a"* ]] && ok=1
  done
  if [ $ok = 0 ]; then
    echo "check-plugin-deps: $file needs $lib" >&2
    bad=1
  fi
done < <(readelf -d "$file" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')

newest=$(objdump -T "$file" | grep -o 'GLIBC_[0-9.]*' | sed 's/GLIBC_//' | sort -uV | tail -1)
offending=$(objdump -T "$file" | awk -v m="$max_glibc" '
  match($0, /GLIBC_[0-9.]+/) {
    v = substr($0, RSTART + 6, RLENGTH - 6); split(v, V, "."); split(m, M, ".")
    if (V[1] + 0 > M[1] + 0 || (V[1] + 0 == M[1] + 0 && V[2] + 0 > M[2] + 0)) print "  " $NF " (GLIBC_" v ")"
  }')
if [ -n "$offending" ]; then
  echo "check-plugin-deps: $file uses glibc symbols newer than $max_glibc:" >&2
  echo "$offending" >&2
  bad=1
fi
[ $bad = 0 ] && echo "check-plugin-deps: $file is self-contained (needs $(readelf -d "$file" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | tr '\n' ' '); newest glibc symbol $newest)"
exit $bad
