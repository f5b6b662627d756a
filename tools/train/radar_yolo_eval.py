#!/usr/bin/env python3
"""RadarYOLO-lite vs CFAR on held-out seeds 101-120: the table in docs/detection.md.

Both detectors run through rcmot's own radar chain (`rcmot detect`: the live file source, the FFT
with the fused RA power map, `detect_with_power`), CFAR with the default detector config and
RadarYOLO with configs/radar_yolo.toml, on the same simulated frames (four presets x seeds
101-120, `--seconds` of each: the first, in urban-intersection from 7 s on, when its truck drives
through). Scored against gt.csv:

- a ground-truth object counts when it lies inside the RA map (in front, within the range bins);
  the simulator's bus is the model's truck;
- a detection matches an object within 1.5 m (greedy, shortest pairs first, one to one);
- precision counts every detection, also those on the scenes' static reflectors (poles, parked
  cars, ground clutter), which have no ground truth: it is a floor for both detectors;
- per class: recall = objects of the class matched (CFAR: by any detection; RadarYOLO: by a
  detection of the same class), precision = RadarYOLO detections of the class that matched an
  object of that class (CFAR gives no class: no per-class precision);
- localisation error = distance of matched pairs (m); class accuracy = matched RadarYOLO pairs
  with the right class.

    cargo build --release -p rcmot
    /work/torchvenv/bin/python tools/train/radar_yolo_eval.py   # writes models/radar_yolo.metrics.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import radar_dataset as rd  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


# The evaluated window of each preset (seconds): the first `--seconds`, except in
# urban-intersection, whose one truck drives through from 7 s to 16.3 s: 7 s on.
START_S = {"urban-intersection": 7.0}


def window(preset, seconds):
    a = round(START_S.get(preset, 0.0) * 30)
    return a, a + round(seconds * 30)


def one(args, rcmot, preset, seed):
    d = Path(args.work) / f"{preset}-s{seed}"
    done = d / "done"
    a, b = window(preset, args.seconds)
    if not done.exists():
        rec = d / "rec"
        rd.run([rcmot, "sim", "--scenario", preset, "--seed", str(seed), "--seconds", str(b / 30 + 0.1),
                "--out", str(rec), "--quiet"])
        for name, extra in (("cfar", []), ("yolo", ["--config", args.config])):
            rd.run([rcmot, "detect", "--recording", str(rec), "--out", str(d / f"{name}.csv"),
                    "--frames", f"{a}..{b}", *extra])
        (rec / "adc.bin").unlink(missing_ok=True)
        (d / "window").write_text(f"{a} {b}\n")
        done.write_text("ok\n")
    return d


def score(dirs, radar, gate):
    n_cls = len(rd.CLASSES)
    res = {}
    for name in ("cfar", "yolo"):
        s = dict(truth=np.zeros(n_cls, int), found_any=np.zeros(n_cls, int), found_cls=np.zeros(n_cls, int),
                 det_cls=np.zeros(n_cls, int), det_cls_ok=np.zeros(n_cls, int), dets=0, matched=0, errs=[],
                 class_ok=0, frames=0)
        for d in dirs:
            gt = rd.read_gt(d / "rec" / "gt.csv")
            dets = rd.read_dets_csv(d / f"{name}.csv")
            a, b = (int(x) for x in (d / "window").read_text().split())
            for f in range(a, b):
                truth = [g for g in gt.get(f, []) if rd.in_map(g[1], g[2], radar) is not None]
                dd = dets.get(f, [])
                s["frames"] += 1
                m = rd.greedy_match([(x, y) for _, x, y, _ in truth], [(x, y) for x, y, _, _ in dd], gate)
                s["dets"] += len(dd)
                s["matched"] += len(m)
                for c, *_ in truth:
                    s["truth"][c] += 1
                for i, j, e in m:
                    s["found_any"][truth[i][0]] += 1
                    s["errs"].append(e)
                    if dd[j][2] == truth[i][0]:
                        s["class_ok"] += 1
                # Class-aware matching (RadarYOLO per-class numbers): per class separately.
                for c in range(n_cls):
                    tc = [(x, y) for k, x, y, _ in truth if k == c]
                    dc = [(x, y) for x, y, k, _ in dd if k == c]
                    mc = rd.greedy_match(tc, dc, gate)
                    s["found_cls"][c] += len(mc)
                    s["det_cls"][c] += len(dc)
                    s["det_cls_ok"][c] += len(mc)
        res[name] = s
    return res


def f1(p, r):
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


def table(res):
    c, y = res["cfar"], res["yolo"]
    rows = []
    for k, name in enumerate(rd.CLASSES):
        n = int(c["truth"][k])
        rc = c["found_any"][k] / max(1, n)
        ry = y["found_cls"][k] / max(1, n)
        py = y["det_cls_ok"][k] / max(1, y["det_cls"][k])
        rows.append(dict(cls=name, objects=n, cfar_recall=rc, yolo_precision=py, yolo_recall=ry, yolo_f1=f1(py, ry),
                         yolo_recall_any=y["found_any"][k] / max(1, n)))
    tot = int(c["truth"].sum())
    allrow = {}
    for name, s in (("cfar", c), ("yolo", y)):
        p = s["matched"] / max(1, s["dets"])
        r = s["matched"] / max(1, tot)
        e = np.array(s["errs"])
        allrow[name] = dict(precision=p, recall=r, f1=f1(p, r), detections=s["dets"], matched=s["matched"],
                            loc_err_mean_m=float(e.mean()) if len(e) else None,
                            loc_err_median_m=float(np.median(e)) if len(e) else None,
                            loc_err_p90_m=float(np.percentile(e, 90)) if len(e) else None,
                            class_accuracy=s["class_ok"] / max(1, s["matched"]) if name == "yolo" else None)
    return rows, allrow, tot, c["frames"]


def markdown(rows, allrow, tot, frames):
    out = [f"{frames} frames, {tot} objects in the map (seeds 101-120; 1.5 m gate)", "",
           "| class | objects | CFAR recall | YOLO precision | YOLO recall | YOLO F1 | YOLO recall (any class) |",
           "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        if r["objects"] == 0:
            out.append(f"| {r['cls']} | 0 | — | — | — | — | — |")
            continue
        out.append(f"| {r['cls']} | {r['objects']} | {r['cfar_recall']:.3f} | {r['yolo_precision']:.3f} | "
                   f"{r['yolo_recall']:.3f} | {r['yolo_f1']:.3f} | {r['yolo_recall_any']:.3f} |")
    out += ["", "| all classes | precision | recall | F1 | loc. error mean / median / p90 (m) | class accuracy |",
            "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, label in (("cfar", "CFAR (CA, default)"), ("yolo", "RadarYOLO-lite")):
        a = allrow[name]
        ca = "—" if a["class_accuracy"] is None else f"{a['class_accuracy']:.3f}"
        out.append(f"| {label} | {a['precision']:.3f} | {a['recall']:.3f} | {a['f1']:.3f} | "
                   f"{a['loc_err_mean_m']:.2f} / {a['loc_err_median_m']:.2f} / {a['loc_err_p90_m']:.2f} | {ca} |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/rcmot-radar-yolo-eval")
    ap.add_argument("--config", default=str(ROOT / "configs" / "radar_yolo.toml"))
    ap.add_argument("--seeds", default="101-120")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--gate-m", type=float, default=1.5)
    ap.add_argument("--out", default=str(ROOT / "models" / "radar_yolo.metrics.json"))
    args = ap.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    rcmot = str(ROOT / "target" / "release" / "rcmot")
    t0 = time.time()
    with ThreadPoolExecutor(args.jobs) as ex:
        dirs = list(ex.map(lambda j: one(args, rcmot, *j), [(p, s) for p in rd.EVAL_PRESETS for s in range(a, b + 1)]))
    # The map geometry: from the recording's radar.cfg through rcmot (one export of one frame).
    probe = Path(args.work) / "probe"
    if not (probe / "radar.json").exists():
        rd.run([rcmot, "sim", "--scenario", rd.EVAL_PRESETS[0], "--seed", "101", "--seconds", "0.1", "--out",
                str(probe / "rec"), "--quiet"])
        rd.run([rcmot, "export-dataset", "--recording", str(probe / "rec"), "--out", str(probe)])
    radar = json.loads((probe / "radar.json").read_text())
    rows, allrow, tot, frames = table(score(dirs, radar, args.gate_m))
    md = markdown(rows, allrow, tot, frames)
    print(md)
    Path(args.out).write_text(json.dumps(dict(seeds=args.seeds, presets=rd.EVAL_PRESETS, seconds=args.seconds,
                                              gate_m=args.gate_m, per_class=rows, all=allrow, objects=tot,
                                              frames=frames, table=md), indent=2) + "\n")
    print(f"({(time.time() - t0) / 60:.1f} min) -> {args.out}")


if __name__ == "__main__":
    main()
