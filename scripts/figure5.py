#!/usr/bin/env python3
"""The README's Figure 5 comparison (docs/images/filtering.png), made again from `meso filter-check`.

Runs `meso filter-check --images` on Figure 5's crease and Figure 1's fur sphere (from (7, 5, 8),
256x256), crops each image to an 84x84 window round the object, scales it 3x and lays the four out in
a row: the paper's filter, the matched filter (meso's default), level 0 only, the supersampled truth.

    python3 scripts/figure5.py [--meso build/meso] [--out docs/images/filtering.png]

Only the Python standard library (zlib): meso's PNGs are 8-bit RGB or RGBA, non-interlaced.
"""
import argparse
import os
import struct
import subprocess
import sys
import tempfile
import zlib

SCENES = ["scenes/fig5-crease.json", "scenes/fig1-fur.json"]
COLUMNS = ["paper", "matched", "level-0", "reference"]
CROP, SCALE, GAP = 84, 3, 4


def read_png(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise SystemExit(f"{path}: not a PNG")
    pos, idat, width = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", chunk)
            if depth != 8 or colour not in (2, 6) or interlace:
                raise SystemExit(f"{path}: expected 8-bit RGB or RGBA, non-interlaced")
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += chunk
    raw, stride = zlib.decompress(idat), width * channels
    rows, prev, at = [], bytearray(stride), 0
    for _ in range(height):
        kind, line = raw[at], bytearray(raw[at + 1:at + 1 + stride])
        at += 1 + stride
        for x in range(stride):
            a = line[x - channels] if x >= channels else 0
            b, c = prev[x], prev[x - channels] if x >= channels else 0
            if kind == 1:
                line[x] = (line[x] + a) & 255
            elif kind == 2:
                line[x] = (line[x] + b) & 255
            elif kind == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append([tuple(line[x * channels:x * channels + 3]) for x in range(width)])
        prev = line
    return rows


def write_png(path, rows):
    height, width = len(rows), len(rows[0])
    raw = b"".join(b"\x00" + bytes(v for px in row for v in px) for row in rows)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)) +
                chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    os.replace(tmp, path)  # (never a half-written figure)


def window(reference):
    """The CROP x CROP window centred on what differs from the background (the top-left pixel)."""
    bg, h, w = reference[0][0], len(reference), len(reference[0])
    xs = [x for y in range(h) for x in range(w) if reference[y][x] != bg]
    ys = [y for y in range(h) for x in range(w) if reference[y][x] != bg]
    cx, cy = (min(xs) + max(xs) + 1) // 2, (min(ys) + max(ys) + 1) // 2
    x0 = min(max(cx - CROP // 2, 0), w - CROP)
    y0 = min(max(cy - CROP // 2, 0), h - CROP)
    return x0, y0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meso", default="build/meso")
    ap.add_argument("--out", default="docs/images/filtering.png")
    args = ap.parse_args()
    out_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, scene in enumerate(SCENES):
            folder = os.path.join(tmp, str(i))
            print(f"figure5: {scene}", file=sys.stderr)
            subprocess.run([args.meso, "filter-check", scene, "--images", folder], check=True,
                           stdout=subprocess.DEVNULL)
            images = [read_png(os.path.join(folder, c + ".png")) for c in COLUMNS]
            x0, y0 = window(images[-1])
            bg = images[-1][0][0]
            if out_rows:
                out_rows += [[bg] * len(out_rows[0]) for _ in range(GAP * SCALE)]
            for y in range(y0, y0 + CROP):
                row = []
                for k, im in enumerate(images):
                    if k:
                        row += [bg] * (GAP * SCALE)
                    for x in range(x0, x0 + CROP):
                        row += [im[y][x]] * SCALE
                out_rows += [row] * SCALE
    write_png(args.out, out_rows)
    print(f"figure5: wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
