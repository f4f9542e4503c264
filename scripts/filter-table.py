#!/usr/bin/env python3
"""Issue 12's table: `meso filter-check` on every scene of scenes/ from (7, 5, 8) and twice as far.

For each scene and distance, the matched filter's PSNR and low-frequency PSNR against the supersampled
truth, level 0's and the paper's, and whether the bound holds: the matched filter's PSNR at least level
0's (2 dB above on the starred scenes: Figure 1's fur and clouds, Figure 5's crease, the weave), its
low-frequency PSNR at most 1 dB below level 0's. Prints a Markdown table and the count that meet it.

    python3 scripts/filter-table.py [--meso build/meso] [--scenes 'scenes/*.json'] [--json DIR]

Some 50 s for the 21 scenes on two cores. Only the Python standard library.
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile

STARRED = {"fig1-fur", "fig1-clouds", "fig5-crease", "table1-teapot-weave"}
DISTANCES = [(1, "(7, 5, 8)"), (2, "(14, 10, 16)")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meso", default="build/meso")
    ap.add_argument("--scenes", default="scenes/*.json")
    ap.add_argument("--json", help="keep each check's JSON in this folder")
    args = ap.parse_args()
    files = sorted(glob.glob(args.scenes))
    if not files:
        raise SystemExit(f"filter-table: no scene matches {args.scenes}")
    folder = args.json or tempfile.mkdtemp(prefix="filter-table-")
    os.makedirs(folder, exist_ok=True)
    print("| scene | eye | paper | matched | level 0 | bound (matched over level 0) |")
    print("|---|---|---|---|---|---|")
    met = total = 0
    for k, path in enumerate(files):
        name = os.path.splitext(os.path.basename(path))[0]
        for distance, eye in DISTANCES:
            out = os.path.join(folder, f"{name}-{distance}.json")
            print(f"filter-table: {k + 1}/{len(files)} {name} at {distance}x", file=sys.stderr)
            run = subprocess.run([args.meso, "filter-check", path, "--distance", str(distance), "--json", out],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if run.returncode != 0:
                raise SystemExit(f"filter-table: {path}: {run.stderr.strip()}")
            rows = {r["filter"]: r for r in json.load(open(out))["rows"]}
            p, m, l0 = rows["paper"], rows["matched"], rows["level 0"]
            dp = m["psnr_db"] - l0["psnr_db"]
            dl = m["low_frequency_db"] - l0["low_frequency_db"]
            ok = dp >= (2.0 if name in STARRED else 0.0) and dl >= -1.0
            met += ok
            total += 1
            cell = lambda r: f"{r['psnr_db']:.2f} / {r['low_frequency_db']:.2f}"
            star = " *" if name in STARRED else ""
            print(f"| {name}{star} | {eye} | {cell(p)} | {cell(m)} | {cell(l0)} | "
                  f"{'yes' if ok else 'no'} ({dp:+.2f} / {dl:+.2f} dB) |", flush=True)
    print(f"\n{met} of {total} meet the bound")


if __name__ == "__main__":
    main()
