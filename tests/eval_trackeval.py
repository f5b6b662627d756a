"""Reference HOTA / IDF1 with TrackEval 1.3 for `tests/eval_trackeval.rs`.

usage: eval_trackeval.py EXPORT_DIR SEQ TRACKER GT.csv TRACKS.csv MAX_DIST_M

Reads the `rcmot eval --export-mot` layout with TrackEval's own MOTChallenge loader
(`MotChallenge2DBox`, default MOT17 preprocessing), checks that it round-trips the CSVs (frames,
ids and positions = box centres, exactly), then replaces the box IoU by the ground-plane
similarity `max(0, 1 - d / MAX_DIST_M)` (d from the box centres) and runs TrackEval's `HOTA` and
`Identity` metrics on that. `Identity` gets `1 - d / MAX_DIST_M` unclamped with THRESHOLD 0, so a
pair counts within MAX_DIST_M (the rcmot rule; TrackEval's default 0.5 would halve the distance).
Prints one JSON object: hota, deta, assa, loca (means over the 19 alphas, as TrackEval's summary),
idf1, idp, idr, idtp, idfp, idfn, rows_gt, rows_tracks.
Positions go through float32 as in rcmot (its CSV reader parses f32).
"""
import contextlib
import copy
import csv
import json
import os
import sys
from collections import defaultdict

import numpy as np

with contextlib.redirect_stdout(sys.stderr):  # trackeval prints import notes
    import trackeval


def f32(v):
    return float(np.float32(v))


def read_csv(path):
    rows = defaultdict(dict)
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows[int(r["frame"]) + 1][int(r["id"])] = (f32(r["x"]), f32(r["y"]))
    return rows


def loaded(ids, dets):
    """{id: (x, y)} of one TrackEval timestep (box centres)."""
    return {int(i): (f32(d[0] + d[2] / 2), f32(d[1] + d[3] / 2)) for i, d in zip(ids, dets)}


def main():
    out_dir, seq, tracker, gt_csv, tracks_csv, max_d = sys.argv[1:7]
    max_d = float(max_d)
    cfg = {
        "GT_FOLDER": os.path.join(out_dir, "gt"),
        "TRACKERS_FOLDER": os.path.join(out_dir, "trackers"),
        "SKIP_SPLIT_FOL": True,
        "SEQMAP_FILE": os.path.join(out_dir, "gt", "seqmaps", "rcmot.txt"),
        "TRACKERS_TO_EVAL": [tracker],
        "PRINT_CONFIG": False,
    }
    with contextlib.redirect_stdout(sys.stderr):
        ds = trackeval.datasets.MotChallenge2DBox(cfg)
        raw = ds.get_raw_seq_data(tracker, seq)
        data = ds.get_preprocessed_seq_data(raw, "pedestrian")

    # Round trip: what TrackEval loaded is what the CSVs hold.
    gt_rows, tr_rows = read_csv(gt_csv), read_csv(tracks_csv)
    n_gt = n_tr = 0
    for t in range(raw["num_timesteps"]):
        g = loaded(raw["gt_ids"][t], raw["gt_dets"][t])
        h = loaded(raw["tracker_ids"][t], raw["tracker_dets"][t])
        if g != gt_rows.get(t + 1, {}) or h != tr_rows.get(t + 1, {}):
            sys.exit(f"round trip differs in MOT frame {t + 1}: gt {g} vs {gt_rows.get(t + 1)}, "
                     f"tracks {h} vs {tr_rows.get(t + 1)}")
        n_gt += len(g)
        n_tr += len(h)
    if n_gt != sum(map(len, gt_rows.values())) or n_tr != sum(map(len, tr_rows.values())):
        sys.exit("rows beyond seqLength were not loaded")

    # Ground-plane similarity from the (preprocessed, relabelled) boxes' centres.
    def centres(dets):
        return np.array([[f32(d[0] + d[2] / 2), f32(d[1] + d[3] / 2)] for d in dets]).reshape(-1, 2)

    raw_sim = []
    for t in range(data["num_timesteps"]):
        g, h = centres(data["gt_dets"][t]), centres(data["tracker_dets"][t])
        s = np.zeros((len(g), len(h)))
        for i in range(len(g)):
            for j in range(len(h)):
                dx, dy = g[i, 0] - h[j, 0], g[i, 1] - h[j, 1]
                s[i, j] = 1.0 - np.sqrt(dx * dx + dy * dy) / max_d
        raw_sim.append(s)
    hota_data = copy.copy(data)
    hota_data["similarity_scores"] = [np.maximum(0.0, s) for s in raw_sim]
    id_data = copy.copy(data)
    id_data["similarity_scores"] = raw_sim

    with contextlib.redirect_stdout(sys.stderr):
        h = trackeval.metrics.HOTA().eval_sequence(hota_data)
        i = trackeval.metrics.Identity({"THRESHOLD": 0.0, "PRINT_CONFIG": False}).eval_sequence(id_data)
    print(json.dumps({
        "hota": float(np.mean(h["HOTA"])),
        "deta": float(np.mean(h["DetA"])),
        "assa": float(np.mean(h["AssA"])),
        "loca": float(np.mean(h["LocA"])),
        "idf1": float(i["IDF1"]),
        "idp": float(i["IDP"]),
        "idr": float(i["IDR"]),
        "idtp": int(i["IDTP"]),
        "idfp": int(i["IDFP"]),
        "idfn": int(i["IDFN"]),
        "rows_gt": n_gt,
        "rows_tracks": n_tr,
    }))


if __name__ == "__main__":
    main()
