#!/usr/bin/env python3
"""Splice two CMU robotlogs into one kidnapping: FIRST's records, then SECOND's with their
odometry (robot and laser poses) rebased so that SECOND's first pose is FIRST's last pose and its
times follow FIRST's last time (+ GAP_S). The odometry stays continuous (no step at the seam)
while the true place jumps: the robot was carried from one log's place to the other's.

usage: splice_robotlogs.py FIRST.log SECOND.log OUT.log [GAP_S]
Prints the seam time (seconds, in OUT's clock) on stdout.
"""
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
    first, second, out = sys.argv[1:4]
    gap_s = float(sys.argv[4]) if len(sys.argv) > 4 else 0.1
    a = list(records(first))
    b = list(records(second))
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
    print(f"{float(a[-1][-1]) + gap_s:.6f}")


if __name__ == "__main__":
    main()
