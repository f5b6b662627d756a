"""Reference CLEAR MOT counts with py-motmetrics 1.4 for `tests/eval_motmetrics.rs`.

usage: eval_motmetrics.py GT.csv TRACKS.csv MAX_DIST_M
Prints one JSON object: gt, matches, fp, fn, idsw, mota, motp_m, idf1, idp, idr.
Distances are Euclidean in metres; pairs beyond MAX_DIST_M are NaN (not matchable).
"""
import csv
import json
import sys
from collections import defaultdict

import motmetrics as mm
import numpy as np


def read(path):
    frames = defaultdict(list)
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            frames[int(r["frame"])].append((int(r["id"]), float(r["x"]), float(r["y"])))
    return frames


def main():
    gt, hyp, max_d = read(sys.argv[1]), read(sys.argv[2]), float(sys.argv[3])
    acc = mm.MOTAccumulator(auto_id=False)
    for frame in sorted(set(gt) | set(hyp)):
        g = sorted(gt.get(frame, []))
        h = sorted(hyp.get(frame, []))
        d = np.full((len(g), len(h)), np.nan)
        for i, (_, gx, gy) in enumerate(g):
            for j, (_, hx, hy) in enumerate(h):
                e = float(np.hypot(gx - hx, gy - hy))
                if e <= max_d:
                    d[i, j] = e
        acc.update([o[0] for o in g], [o[0] for o in h], d, frameid=frame)
    mh = mm.metrics.create()
    s = mh.compute(
        acc,
        metrics=["num_objects", "num_matches", "num_false_positives", "num_misses",
                 "num_switches", "mota", "motp", "idf1", "idp", "idr"],
        name="all",
    )
    row = s.loc["all"]
    print(json.dumps({
        "gt": int(row["num_objects"]),
        "matches": int(row["num_matches"]),
        "fp": int(row["num_false_positives"]),
        "fn": int(row["num_misses"]),
        "idsw": int(row["num_switches"]),
        "mota": float(row["mota"]),
        "motp_m": float(row["motp"]),
        "idf1": float(row["idf1"]),
        "idp": float(row["idp"]),
        "idr": float(row["idr"]),
    }))


if __name__ == "__main__":
    main()
