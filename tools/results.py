#!/usr/bin/env python3
"""Results like the paper's Tables IV/V: simulate every preset with N seeds, replay, evaluate.

usage: tools/results.py [--seconds 20] [--seeds 5] [--presets a,b,...] [--work /tmp/rcmot-results]
                        [--rcmot target/release/rcmot] [--out docs/results.md] [--max-dist 2.0]

For each preset and seed: `rcmot sim --seconds S --seed K`, `rcmot replay` (cold start: the online
calibration starts from nothing), and for the sensor-failure presets a second replay warm-started
with the calibration the first pass estimated (`--initial-calibration`, as the calibrate process
reloads its persisted calibration.json), then `rcmot eval --json --per-class` for the radar, camera
and fusion trackers. Writes docs/results.md (mean ± 95 % CI over seeds, Student t) and trajectory
plots docs/results/<preset>.png (ground truth vs each tracker, seed 1) with a small built-in PNG
writer (no matplotlib needed). Results per run are cached in <work>/<preset>/<seed>/eval_*.json,
so an interrupted run resumes. Only the standard library is used. Expensive: about 1 s of CPU per
simulated second per run on this machine — pick --seconds / --seeds to fit.
"""
import argparse
import csv
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import zlib

PRESETS = [
    "controlled-1", "controlled-2", "controlled-3", "campus-street", "urban-intersection",
    "camera-failure", "radar-failure", "radar-then-camera-failure", "decalibration",
]
FAILURE = {"camera-failure", "radar-failure", "radar-then-camera-failure"}
TRACKERS = ["radar", "camera", "fusion"]
METRICS = ["fpr", "fnr", "idswr", "mota", "motp_m"]
# Two-sided 95 % Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return r.stdout


def mean_ci(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return None, None
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, None
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))
    return m, T95.get(len(xs) - 1, 1.96) * sd / math.sqrt(len(xs))


def fmt(m, ci, pct):
    if m is None:
        return "–"
    k = 100.0 if pct else 1.0
    unit = "" if pct else ""
    s = f"{m * k:.2f}" if pct else f"{m:.3f}"
    if ci is not None:
        s += f" ± {ci * k:.2f}" if pct else f" ± {ci:.3f}"
    return s + unit


def one_run(args, preset, seed):
    d = os.path.join(args.work, preset, str(seed))
    rec, out = os.path.join(d, "rec"), os.path.join(d, "out")
    passes = [("cold", [])]
    if preset in FAILURE:
        passes.append(("warm", ["--initial-calibration", os.path.join(out + "_cold", "calibration.json")]))
    results = {}
    need = [p for p, _ in passes if not all(
        os.path.exists(os.path.join(d, f"eval_{p}_{t}.json")) for t in TRACKERS)]
    if not need:
        for p, _ in passes:
            results[p] = {t: json.load(open(os.path.join(d, f"eval_{p}_{t}.json"))) for t in TRACKERS}
        return results
    os.makedirs(d, exist_ok=True)
    run([args.rcmot, "sim", "--scenario", preset, "--out", rec, "--seconds", str(args.seconds),
         "--seed", str(seed), "--quiet"])
    for p, extra in passes:
        o = out + "_" + p
        if extra and not os.path.exists(extra[1]):
            print(f"  {preset} seed {seed}: no calibration from the cold pass, warm pass skipped",
                  file=sys.stderr)
            continue
        run([args.rcmot, "replay", rec, "--out", o, "--quiet"] + extra)
        results[p] = {}
        for t in TRACKERS:
            j = json.loads(run([args.rcmot, "eval", "--gt", os.path.join(rec, "gt.csv"), "--tracks",
                                os.path.join(o, f"tracks_{t}.csv"), "--max-dist", str(args.max_dist),
                                "--per-class", "--json"]))
            j["replay"] = json.load(open(os.path.join(o, "replay.json")))
            json.dump(j, open(os.path.join(d, f"eval_{p}_{t}.json"), "w"))
            results[p][t] = j
    shutil.copy(os.path.join(rec, "gt.csv"), os.path.join(d, "gt.csv"))
    # The ADC capture is large; keep only what plots and reruns need.
    os.remove(os.path.join(rec, "adc.bin"))
    return results


def cached(args, preset, seed):
    d = os.path.join(args.work, preset, str(seed))
    res = {}
    for p in ("cold", "warm"):
        files = [os.path.join(d, f"eval_{p}_{t}.json") for t in TRACKERS]
        if all(os.path.exists(f) for f in files):
            res[p] = {t: json.load(open(f)) for t, f in zip(TRACKERS, files)}
    return res


# ---- plotting (tiny PNG rasteriser) ----
PALETTE = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
           (70, 240, 240), (240, 50, 230), (210, 245, 60), (0, 128, 128), (170, 110, 40),
           (128, 0, 0), (0, 0, 128), (128, 128, 0), (255, 215, 180)]


def write_png(path, w, h, px):
    raw = b"".join(b"\x00" + bytes(px[y * w * 3:(y + 1) * w * 3]) for y in range(h))

    def chunk(t, data):
        c = struct.pack(">I", len(data)) + t + data
        return c + struct.pack(">I", zlib.crc32(t + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    open(path, "wb").write(png)


def read_xy(path):
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.append((int(r["id"]), float(r["x"]), float(r["y"])))
    return rows


def plot(path, gt_path, track_paths):
    """One panel per tracker: ground truth in grey, tracks coloured by id (x right, y up)."""
    pw, ph, pad = 320, 360, 10
    w, h = pad + len(track_paths) * (pw + pad), ph + 2 * pad
    px = bytearray([255] * (w * h * 3))
    xmin, xmax, ymin, ymax = -15.0, 15.0, 0.0, 34.0

    def put(panel, x, y, col, r=1):
        u = pad + panel * (pw + pad) + int((x - xmin) / (xmax - xmin) * (pw - 1))
        v = pad + int((ymax - y) / (ymax - ymin) * (ph - 1))
        for dv in range(-r, r + 1):
            for du in range(-r, r + 1):
                uu, vv = u + du, v + dv
                x0 = pad + panel * (pw + pad)
                if x0 <= uu < x0 + pw and pad <= vv < pad + ph:
                    i = (vv * w + uu) * 3
                    px[i:i + 3] = bytes(col)

    gt = read_xy(gt_path)
    for k, tp in enumerate(track_paths):
        for yy in range(ph):  # frame
            for xx in (0, pw - 1):
                i = ((pad + yy) * w + pad + k * (pw + pad) + xx) * 3
                px[i:i + 3] = b"\x00\x00\x00"
        for xx in range(pw):
            for yy in (0, ph - 1):
                i = ((pad + yy) * w + pad + k * (pw + pad) + xx) * 3
                px[i:i + 3] = b"\x00\x00\x00"
        put(k, 0.0, 0.0, (0, 0, 0), 3)  # the sensors
        for _, x, y in gt:
            put(k, x, y, (190, 190, 190), 2)
        if os.path.exists(tp):
            for tid, x, y in read_xy(tp):
                put(k, x, y, PALETTE[tid % len(PALETTE)], 0)
    write_png(path, w, h, px)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--work", default="/tmp/rcmot-results")
    ap.add_argument("--rcmot", default="target/release/rcmot")
    ap.add_argument("--out", default="docs/results.md")
    ap.add_argument("--max-dist", type=float, default=2.0)
    ap.add_argument("--report-only", action="store_true",
                    help="only write the report from the runs already cached under --work")
    args = ap.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    plots_dir = os.path.join(os.path.dirname(args.out) or ".", "results")
    os.makedirs(plots_dir, exist_ok=True)

    table = {}  # (preset, pass) -> tracker -> list of eval json
    for preset in presets:
        for seed in range(1, args.seeds + 1):
            print(f"{preset} seed {seed}", file=sys.stderr, flush=True)
            try:
                res = cached(args, preset, seed) if args.report_only else one_run(args, preset, seed)
            except RuntimeError as e:
                print(f"  failed: {e}", file=sys.stderr)
                continue
            for p, per in res.items():
                for t, j in per.items():
                    table.setdefault((preset, p), {}).setdefault(t, []).append(j)
        d1 = os.path.join(args.work, preset, "1")
        outp = os.path.join(d1, "out_warm" if preset in FAILURE else "out_cold")
        if os.path.exists(os.path.join(d1, "gt.csv")):
            plot(os.path.join(plots_dir, f"{preset}.png"), os.path.join(d1, "gt.csv"),
                 [os.path.join(outp, f"tracks_{t}.csv") for t in TRACKERS])
    presets = [p for p in presets if (p, "cold") in table or (p, "warm") in table]
    write_md(args, presets, table, plots_dir)


def write_md(args, presets, table, plots_dir):
    L = []
    L.append("# Results: CLEAR MOT on the simulated presets\n")
    L.append(f"Generated by `tools/results.py --seconds {args.seconds:g} --seeds {args.seeds}` "
             f"(each preset simulated for {args.seconds:g} s per seed with `rcmot sim`, replayed with "
             f"`rcmot replay`, evaluated with `rcmot eval --max-dist {args.max_dist:g}`). "
             "Values are mean ± 95 % confidence interval over seeds (Student t); rates in %, MOTP in m. "
             "Definitions: `crates/eval/src/clear_mot.rs` (agrees with py-motmetrics 1.4). "
             "*cold*: the online calibration starts from nothing, so the camera and the fused camera "
             "positions are unavailable until its first estimate; *warm*: the tracker starts with the "
             "calibration a previous session persisted.\n")
    L.append("## Per preset and tracker (paper Table IV layout)\n")
    L.append("| preset | start | tracker | FPR % | FNR % | IDSWR % | MOTA % | MOTP m | class acc % | seeds |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for preset in presets:
        for p in ("cold", "warm"):
            per = table.get((preset, p))
            if not per:
                continue
            for t in TRACKERS:
                js = per.get(t, [])
                cells = []
                for m in METRICS:
                    mu, ci = mean_ci([j["total"][m] for j in js])
                    cells.append(fmt(mu, ci, m != "motp_m"))
                mu, ci = mean_ci([j["total"]["class_accuracy"] for j in js])
                cells.append(fmt(mu, ci, True))
                L.append(f"| {preset} | {p} | {t} | " + " | ".join(cells) + f" | {len(js)} |")
    L.append("\n## Person vs car (paper Table V layout; cold start)\n")
    L.append("GT-side counts (FN, IDSW, matches) by the object's class, FP by the track's class.\n")
    L.append("| preset | tracker | class | FPR % | FNR % | IDSWR % | MOTA % | MOTP m |")
    L.append("|---|---|---|---|---|---|---|---|")
    for preset in presets:
        per = table.get((preset, "cold"))
        if not per:
            continue
        for t in TRACKERS:
            for cls in ("person", "car"):
                js = [j for j in per.get(t, []) if cls in j.get("per_class", {})]
                if not js:
                    continue
                cells = []
                for m in METRICS:
                    mu, ci = mean_ci([j["per_class"][cls][m] for j in js])
                    cells.append(fmt(mu, ci, m != "motp_m"))
                L.append(f"| {preset} | {t} | {cls} | " + " | ".join(cells) + " |")
    L.append("\n## Trajectories (seed 1; ground truth grey, tracks coloured by id; radar, camera, fusion)\n")
    for preset in presets:
        png = os.path.join(plots_dir, f"{preset}.png")
        if os.path.exists(png):
            rel = os.path.relpath(png, os.path.dirname(args.out) or ".")
            L.append(f"- {preset}: [{rel}]({rel})")
    L.append("")
    with open(args.out, "w") as f:
        f.write("\n".join(L))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
