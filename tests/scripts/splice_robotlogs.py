#!/usr/bin/env python3
"""Splice two CMU robotlogs into one kidnapping: FIRST's records, then SECOND's with their
odometry (robot and laser poses) rebased so that SECOND's first pose is FIRST's last pose and its
times follow FIRST's last time (+ GAP_S). The odometry stays continuous (no step at the seam)
while the true place jumps: the robot was carried from one log's place to the other's.

usage: splice_robotlogs.py FIRST.log SECOND.log OUT.log [GAP_S] [--first-until S] [--second-from S]
--first-until keeps FIRST's records up to S seconds after its first one, --second-from SECOND's from
S seconds after its first one (default: all of both). The Wean logs all start and end near the
same place, (41.4, 40.0) m, so whole-log splices carry the robot only a few metres; cut ones can
carry it tens of metres along the corridor, e.g. robotdata2 until 59 s (at (42.3, 61.1) m) then
robotdata4 from 24 s (at (38.7, 26.9) m).
Prints the seam time (seconds, in OUT's clock) and, after a space, the time of SECOND's first kept
record (seconds, in SECOND's clock) on stdout.
"""
import argparse
import math
import sys


def records(path):
    with open(path) as f:
        for line in f:
            t = line.split()
            if t and t[0] in ("O", "L"):
                yield t


def pose_of(t):
    return float(t[1]), float(t[2]), float(t[3])


def compose(a, b):
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, at + bt


def inverse(a):
    x, y, t = a
    c, s = math.cos(t), math.sin(t)
    return -c * x - s * y, s * x - c * y, -t


def main():
    cli = argparse.ArgumentParser(description="Splice two CMU robotlogs into one kidnapping.")
    cli.add_argument("first")
    cli.add_argument("second")
    cli.add_argument("out")
    cli.add_argument("gap_s", nargs="?", type=float, default=0.1)
    cli.add_argument("--first-until", type=float, default=math.inf)
    cli.add_argument("--second-from", type=float, default=0.0)
    args = cli.parse_args()
    first, second, out, gap_s = args.first, args.second, args.out, args.gap_s
    a = list(records(first))
    a = [t for t in a if float(t[-1]) - float(a[0][-1]) <= args.first_until]
    b = list(records(second))
    b = [t for t in b if float(t[-1]) - float(b[0][-1]) >= args.second_from]
    if not a or not b:
        sys.exit(f"splice_robotlogs.py: nothing left of {first if not a else second} after the cut")
    end, start = pose_of(a[-1]), pose_of(b[0])
    rebase = compose(end, inverse(start))
    dt = float(a[-1][-1]) + gap_s - float(b[0][-1])
    with open(out, "w") as f:
        for t in a:
            f.write(" ".join(t) + "\n")
        for t in b:
            t = list(t)
            x, y, th = compose(rebase, pose_of(t))
            t[1:4] = [f"{x:.6f}", f"{y:.6f}", f"{th:.6f}"]
            if t[0] == "L":
                lx, ly, lth = compose(rebase, (float(t[4]), float(t[5]), float(t[6])))
                t[4:7] = [f"{lx:.6f}", f"{ly:.6f}", f"{lth:.6f}"]
            t[-1] = f"{float(t[-1]) + dt:.6f}"
            f.write(" ".join(t) + "\n")
    print(f"{float(a[-1][-1]) + gap_s:.6f} {float(b[0][-1]):.6f}")


if __name__ == "__main__":
    main()
