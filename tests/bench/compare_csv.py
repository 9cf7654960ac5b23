#!/usr/bin/env python3
"""Compares two bgsim CSV results number by number (docs/performance.md, "Checks").

    tests/bench/compare_csv.py OLD.csv NEW.csv [RELATIVE_TOLERANCE]

The headers and row counts must be equal; each pair of numbers must agree to the relative
tolerance (default 5e-10, the rounding of the %.10g that bgsim wrote before shortest round-trip
formatting). Prints the largest relative difference; exit 1 on a mismatch.
"""
import math
import sys


def load(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
        rows = [[float(x) for x in line.split(",")] for line in f if not line.startswith("#")]
    return header, rows


def main():
    old, new = sys.argv[1], sys.argv[2]
    tolerance = float(sys.argv[3]) if len(sys.argv) > 3 else 5.0000001e-10
    ha, ra = load(old)
    hb, rb = load(new)
    if ha != hb or len(ra) != len(rb):
        print(f"{new}: header or row count differs from {old}")
        return 1
    worst = 0.0
    for x, y in zip(ra, rb):
        for u, v in zip(x, y):
            if math.isnan(u) and math.isnan(v):
                continue
            scale = max(abs(u), abs(v))
            if abs(u - v) > tolerance * scale:
                print(f"{new}: {v} against {u}")
                return 1
            if scale > 0:
                worst = max(worst, abs(u - v) / scale)
    print(f"{new}: {len(ra)} rows, largest relative difference {worst:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
