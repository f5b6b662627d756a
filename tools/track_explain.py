#!/usr/bin/env python3
"""Where a tracker's errors come from (developer tool, standard library only).

usage: tools/track_explain.py GT_CSV TRACKS_DIR [--tracker fusion] [--vs radar] [--max-dist 2]
                              [--objects] [--top 8]

TRACKS_DIR holds tracks_{radar,camera,fusion}.csv as `rcmot replay --out DIR` or
`track_tune run --tracks DIR <cache>` write them; GT_CSV is the recording's gt.csv. Per frame,
objects and tracks are paired one-to-one, nearest first, within --max-dist (greedy: close to,
not the same as, the CLEAR MOT assignment of `rcmot eval`, which also prefers last frame's pairs).

Prints, for --tracker:
- false-positive track-frames by the track's class and kind: *dup* (within 5 m of an object that
  another track matched: a second track on one object), *offset* (within 5 m of an unmatched
  object: a track placed too far off), *ghost* (nothing within 5 m);
- missed object-frames by class, split by whether the --vs tracker matched the object in that
  frame (*vs_had*: the other tracker had it, this one lost it);
- the tracks with the most false-positive frames;
- with --objects, per ground-truth object: frames present and frames missed by each tracker.

Used in docs/tracking.md ("Fusion tracker changes of session 12") to find what to change.
"""
import argparse
import collections
import csv
import math
import os
import sys


def load(path):
    """{frame: [(id, class, x, y, vx, vy)]} of a gt.csv or tracks CSV."""
    out = collections.defaultdict(list)
    try:
        with open(path, newline="") as f:
            for n, r in enumerate(csv.DictReader(f), start=2):
                try:
                    out[int(r["frame"])].append((int(r["id"]), r["class"], float(r["x"]),
                                                 float(r["y"]), float(r["vx"]), float(r["vy"])))
                except (KeyError, TypeError, ValueError) as e:
                    sys.exit(f"{path}:{n}: not a gt/tracks row ({e})")
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    return out


def match(objects, tracks, max_dist):
    """{object index: track index}, one-to-one, nearest pairs first, within max_dist."""
    pairs = sorted((math.hypot(a[2] - b[2], a[3] - b[3]), i, j)
                   for i, a in enumerate(objects) for j, b in enumerate(tracks))
    m, used = {}, set()
    for d, i, j in pairs:
        if d > max_dist:
            break
        if i not in m and j not in used:
            m[i] = j
            used.add(j)
    return m


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("gt")
    ap.add_argument("tracks_dir")
    ap.add_argument("--tracker", default="fusion", choices=["fusion", "radar", "camera"])
    ap.add_argument("--vs", default="radar", choices=["fusion", "radar", "camera"])
    ap.add_argument("--max-dist", type=float, default=2.0)
    ap.add_argument("--objects", action="store_true", help="also the per-object miss table")
    ap.add_argument("--top", type=int, default=8, help="tracks with the most FP frames to list")
    a = ap.parse_args()
    gt = load(a.gt)
    trk = {k: load(os.path.join(a.tracks_dir, f"tracks_{k}.csv")) for k in ("fusion", "radar", "camera")}
    fp, fn, fp_track = collections.Counter(), collections.Counter(), collections.Counter()
    per_obj = collections.defaultdict(collections.Counter)
    first = {}
    n_gt = 0
    for f in sorted(gt):
        objs = gt[f]
        n_gt += len(objs)
        ms = {k: match(objs, t.get(f, []), a.max_dist) for k, t in trk.items()}
        m, mv = ms[a.tracker], ms[a.vs]
        for i, o in enumerate(objs):
            per_obj[o[0]]["n"] += 1
            first.setdefault(o[0], (f, o))
            for k in trk:
                if i not in ms[k]:
                    per_obj[o[0]][k] += 1
            if i not in m:
                fn[o[1] + ("  vs_had" if i in mv else "")] += 1
        taken = set(m.values())
        for j, t in enumerate(trk[a.tracker].get(f, [])):
            if j in taken:
                continue
            d, i = min(((math.hypot(o[2] - t[2], o[3] - t[3]), i) for i, o in enumerate(objs)),
                       default=(math.inf, -1))
            kind = "ghost" if d >= 5.0 else ("dup" if i in m else "offset")
            fp[f"{t[1]} {kind}"] += 1
            fp_track[t[0]] += 1
    print(f"{a.tracker}: {n_gt} object-frames, {sum(fp.values())} false-positive track-frames, "
          f"{sum(fn.values())} missed object-frames (greedy pairing within {a.max_dist:g} m)")
    print("false positives by class and kind:")
    for k, v in fp.most_common():
        print(f"  {k:24s} {v:6d}")
    print(f"misses by class ('vs_had': the {a.vs} tracker matched the object in that frame):")
    for k, v in fn.most_common():
        print(f"  {k:24s} {v:6d}")
    print("tracks with the most false-positive frames (id: frames):",
          ", ".join(f"{t}: {n}" for t, n in fp_track.most_common(a.top)))
    if a.objects:
        print(" object class      frames  missed: fusion radar camera  first seen: (x, y) m, frame")
        for oid in sorted(per_obj):
            c = per_obj[oid]
            f0, o = first[oid]
            print(f" {oid:6d} {o[1]:10s} {c['n']:6d}          {c['fusion']:6d} {c['radar']:5d} "
                  f"{c['camera']:6d}  ({o[2]:.1f}, {o[3]:.1f}) at frame {f0}")


if __name__ == "__main__":
    main()
