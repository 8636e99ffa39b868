#!/usr/bin/env bash
# The marker textures of the Unity sample (unity/Samples~/BasicSetup/Markers):
# `vrparity markers` draws each print sheet (300 dpi PNG); the texture is the
# sheet cropped to the marker's outer black square, the part a Unity Quad of
# the marker's size shows. Re-run after changing the markers' ids or dictionary.
#   scripts/sample-markers.sh [path/to/vrparity]
set -euo pipefail
cd "$(dirname "$0")/.."
cli=${1:-target/release/vrparity}
dir="unity/Samples~/BasicSetup/Markers"
mkdir -p "$dir"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for id in 0 1; do
  "$cli" markers --ids "$id" --size-mm 150 --out "$tmp/sheet$id.png" >/dev/null
  python3 - "$tmp/sheet$id.png" "$dir/vrparity-marker-id$id.png" <<'PY'
import struct, sys, zlib
src, dst = sys.argv[1], sys.argv[2]
data = open(src, "rb").read()
assert data[:8] == b"\x89PNG\r\n\x1a\n"
pos, idat, ihdr = 8, b"", None
while pos < len(data):
    n, kind = struct.unpack(">I4s", data[pos:pos + 8])
    body = data[pos + 8:pos + 8 + n]
    if kind == b"IHDR": ihdr = struct.unpack(">IIBBBBB", body)
    if kind == b"IDAT": idat += body
    pos += 12 + n
w, h, depth, colour, _, _, interlace = ihdr
assert depth == 8 and colour == 0 and interlace == 0, "expects the sheet's 8-bit grey PNG"
raw = zlib.decompress(idat)
rows, prev = [], bytearray(w)
for y in range(h):
    f, line = raw[y * (w + 1)], bytearray(raw[y * (w + 1) + 1:(y + 1) * (w + 1)])
    for x in range(w):  # PNG filters, bpp 1
        a = line[x - 1] if x else 0
        b, c = prev[x], (prev[x - 1] if x else 0)
        if f == 1: line[x] = (line[x] + a) & 255
        elif f == 2: line[x] = (line[x] + b) & 255
        elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
        elif f == 4:
            p = a + b - c; pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
    rows.append(line); prev = line
# The outer black square: the longest run of black along the sheet's rows and columns.
def longest(seq):
    best, start, run_start = (0, 0), None, None
    for i, v in enumerate(list(seq) + [255]):
        if v < 64 and run_start is None: run_start = i
        elif v >= 64 and run_start is not None:
            if i - run_start > best[1] - best[0]: best = (run_start, i)
            run_start = None
    return best
x0, x1 = max((longest(r) for r in rows), key=lambda r: r[1] - r[0])
edge = x0 + 5  # inside the black border: black from top to bottom
y0, y1 = longest(r[edge] for r in rows)
crop = [bytes(r[x0:x1]) for r in rows[y0:y1]]
out = b"".join(b"\x00" + r for r in crop)
def chunk(k, b): return struct.pack(">I", len(b)) + k + b + struct.pack(">I", zlib.crc32(k + b) & 0xffffffff)
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", x1 - x0, y1 - y0, 8, 0, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(out, 9)) + chunk(b"IEND", b"")
open(dst, "wb").write(png)
print(f"{dst}: {x1 - x0}x{y1 - y0} px (the outer black square of the sheet)")
PY
done
scripts/unity-meta.sh
