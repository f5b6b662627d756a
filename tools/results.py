#!/usr/bin/env python3
"""Results like the paper's Tables IV/V, on held-out seeds: simulate every preset, replay, evaluate.

usage: tools/results.py [--seeds tune|eval|all] [--seconds 40] [--jobs 2] [--presets a,b,...]
                        [--work /tmp/rcmot-results] [--rcmot target/release/rcmot]
                        [--out docs/results.md] [--max-dist 2.0] [--keep-recordings]
                        [--tag NAME] [--first N] [--report-only]
                        [--camera-model models/camera_detector.onnx | --no-pixels]
                        [--cfd-models models | --no-learned]

Evaluation discipline (docs/tracking.md): seeds 1–10 are the *tuning* set (choose parameters on
these only), seeds 101–110 the *held-out* set (the headline numbers; never tune on them), 1000+
train models. `--seeds` picks the set(s) to run; the report shows every set cached for this
binary, the held-out one first.

For each preset and seed: `rcmot sim --seconds S --seed K`, `rcmot replay` (cold start: the online
calibration starts from nothing), and for the sensor-failure presets a second replay warm-started
with the calibration the first pass estimated (`--initial-calibration`, as the calibrate process
reloads its persisted calibration.json), a third replay with the camera on pixels (`--camera-model`: every
camera frame rendered as camera_ingest renders it live and detected by the shipped detector, as in
configs/demo.toml; cold start), a fourth with the camera on pixels and the demo's learned CFD
(`--cfd-models`, models/cfd.md), then `rcmot eval --json --per-class` (CLEAR MOT, HOTA,
IDF1) for the radar, camera and fusion trackers of every pass. Writes docs/results.md (mean ± 95 % CI over
seeds, Student t) and trajectory plots docs/results/<preset>.png (ground truth vs each tracker,
first seed of the headline set) with a small built-in PNG writer (no matplotlib needed).

Caching and resuming: results go to <work>/runs/<tag>/<preset>/<seed>/eval_<pass>_<tracker>.json,
where <tag> defaults to a hash of the rcmot binary and the run's seconds and max distance, so a
rebuilt tracker never reuses stale numbers and an interrupted run resumes where it stopped.
Recordings (<work>/rec/<preset>-<seed>-<S>s/) are about 24 MB per simulated second (adc.bin):
by default the ADC capture is deleted after the replays; `--keep-recordings` keeps it and reuses
it for later runs (another tracker build, `--tag`) — 9 presets × 20 seeds × 40 s is ~170 GB, so
keep them only for a subset. Only the standard library is used.
"""
import argparse
import concurrent.futures
import csv
import hashlib
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import threading
import time
import zlib

PRESETS = [
    "controlled-1", "controlled-2", "controlled-3", "campus-street", "urban-intersection",
    "camera-failure", "radar-failure", "radar-then-camera-failure", "decalibration",
]
FAILURE = {"camera-failure", "radar-failure", "radar-then-camera-failure"}
TRACKERS = ["radar", "camera", "fusion"]
SEED_SETS = {"eval": list(range(101, 111)), "tune": list(range(1, 11))}
SET_NAME = {"eval": "held-out", "tune": "tuning"}
# (json key, header, percent?)
COLUMNS = [
    ("mota", "MOTA %", True), ("hota", "HOTA %", True), ("idf1", "IDF1 %", True),
    ("deta", "DetA %", True), ("assa", "AssA %", True), ("fpr", "FPR %", True),
    ("fnr", "FNR %", True), ("idswr", "IDSWR %", True), ("motp_m", "MOTP m", False),
    ("class_accuracy", "class acc %", True),
]
CLASS_COLUMNS = [c for c in COLUMNS if c[0] != "class_accuracy"]
# Two-sided 95 % Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
       18: 2.101, 19: 2.093, 20: 2.086, 25: 2.060, 30: 2.042}


def t95(df):
    if df in T95:
        return T95[df]
    below = [k for k in T95 if k <= df]
    return T95[max(below)] if df <= 30 else 1.96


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
    return m, t95(len(xs) - 1) * sd / math.sqrt(len(xs))


def fmt(m, ci, pct):
    if m is None:
        return "–"
    k = 100.0 if pct else 1.0
    s = f"{m * k:.2f}" if pct else f"{m:.3f}"
    if ci is not None:
        s += f" ± {ci * k:.2f}" if pct else f" ± {ci:.3f}"
    return s


def default_tag(args):
    h = hashlib.sha256()
    with open(args.rcmot, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return f"{h.hexdigest()[:12]}-{args.seconds:g}s-d{args.max_dist:g}"


def run_dir(args, preset, seed):
    return os.path.join(args.work, "runs", args.tag, preset, str(seed))


def passes(preset, args=None):
    p = ["cold", "warm"] if preset in FAILURE else ["cold"]
    if args is not None and args.camera_model:
        p.append("pixels")
        if args.cfd_models:
            p.append("learned")
    return p


def cached(args, preset, seed):
    """{pass: {tracker: eval json}} of the passes fully cached for (preset, seed)."""
    d = run_dir(args, preset, seed)
    res = {}
    for p in ("cold", "warm", "pixels", "learned"):
        files = [os.path.join(d, f"eval_{p}_{t}.json") for t in TRACKERS]
        if all(os.path.exists(f) for f in files):
            res[p] = {}
            for t, f in zip(TRACKERS, files):
                with open(f) as fh:
                    res[p][t] = json.load(fh)
    return res


def one_run(args, preset, seed):
    """Simulates, replays and evaluates one (preset, seed) unless cached; returns its results."""
    have = cached(args, preset, seed)
    want = [p for p in passes(preset, args)
            if not (p == "warm" and os.path.exists(os.path.join(run_dir(args, preset, seed), "no_warm")))]
    if all(p in have for p in want):
        return have, True
    d = run_dir(args, preset, seed)
    rec = os.path.join(args.work, "rec", f"{preset}-{seed}-{args.seconds:g}s")
    os.makedirs(d, exist_ok=True)
    if not os.path.exists(os.path.join(rec, "adc.bin")):
        shutil.rmtree(rec, ignore_errors=True)
        run([args.rcmot, "sim", "--scenario", preset, "--out", rec, "--seconds", f"{args.seconds:g}",
             "--seed", str(seed), "--quiet"])
    results = {}
    for p in passes(preset, args):
        if p in have:
            results[p] = have[p]
            continue
        o = os.path.join(d, f"out_{p}")
        extra = []
        if p == "pixels":
            extra = ["--camera-model", args.camera_model, "--camera-conf", "0.45"]
        if p == "learned":
            extra = ["--camera-model", args.camera_model, "--camera-conf", "0.45", "--cfd-models", args.cfd_models]
        if p == "warm":
            calib = os.path.join(d, "out_cold", "calibration.json")
            if not os.path.exists(calib):
                print(f"  {preset} seed {seed}: no calibration from the cold pass, warm pass skipped",
                      file=sys.stderr)
                open(os.path.join(d, "no_warm"), "w").close()
                continue
            extra = ["--initial-calibration", calib]
        run([args.rcmot, "replay", rec, "--out", o, "--quiet"] + extra)
        results[p] = {}
        for t in TRACKERS:
            j = json.loads(run([args.rcmot, "eval", "--gt", os.path.join(rec, "gt.csv"), "--tracks",
                                os.path.join(o, f"tracks_{t}.csv"), "--max-dist", str(args.max_dist),
                                "--per-class", "--json"]))
            with open(os.path.join(o, "replay.json")) as fh:
                j["replay"] = json.load(fh)
            j["seed"] = seed
            with open(os.path.join(d, f"eval_{p}_{t}.json"), "w") as fh:
                json.dump(j, fh)
            results[p][t] = j
    shutil.copy(os.path.join(rec, "gt.csv"), os.path.join(d, "gt.csv"))
    if not args.keep_recordings:
        # The ADC capture is large; keep only what plots and reruns need.
        shutil.rmtree(rec, ignore_errors=True)
    return results, False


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
    with open(path, "wb") as f:
        f.write(png)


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


def hms(s):
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def run_all(args, presets, sets):
    """Runs (or loads) every (preset, seed) of `sets`, `args.jobs` at a time, with progress."""
    todo = [(s, p, k) for s in sets for p in presets for k in SEED_SETS[s][:args.first]]
    table = {}  # (set, preset, pass) -> tracker -> list of eval json
    lock = threading.Lock()
    done, fresh, fresh_s, start = 0, 0, 0.0, time.monotonic()

    def job(item):
        s, p, k = item
        t0 = time.monotonic()
        if args.report_only:
            return item, cached(args, p, k), True, 0.0
        try:
            res, was_cached = one_run(args, p, k)
        except RuntimeError as e:
            print(f"  {p} seed {k} failed: {e}", file=sys.stderr, flush=True)
            res, was_cached = {}, False
        return item, res, was_cached, time.monotonic() - t0

    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        futures = [ex.submit(job, item) for item in todo]
        for fut in concurrent.futures.as_completed(futures):
            (s, p, k), res, was_cached, dt = fut.result()
            with lock:
                done += 1
                if not was_cached:
                    fresh += 1
                    fresh_s += dt
                left = len(todo) - done
                eta = (time.monotonic() - start) / max(1, fresh) * left if fresh else 0.0
                state = "cached" if was_cached else f"{dt:.0f} s"
                print(f"[{done}/{len(todo)}] {p} seed {k}: {state}; elapsed "
                      f"{hms(time.monotonic() - start)}" + (f", ETA {hms(eta)}" if fresh and left else ""),
                      file=sys.stderr, flush=True)
            for ps, per in res.items():
                for t, j in per.items():
                    table.setdefault((s, p, ps), {}).setdefault(t, []).append(j)
    if fresh:
        print(f"{fresh} runs took {hms(fresh_s)} of run time ({fresh_s / fresh:.0f} s each, "
              f"{args.jobs} at a time), {hms(time.monotonic() - start)} wall", file=sys.stderr)
    return table


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", choices=["tune", "eval", "all"], default="all",
                    help="tune: 1–10, eval: 101–110 (held out), all: both (default)")
    ap.add_argument("--first", type=int, default=None,
                    help="only the first N seeds of each set (a quick check; not for reported numbers)")
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (each uses about one core)")
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--work", default="/tmp/rcmot-results")
    ap.add_argument("--rcmot", default="target/release/rcmot")
    ap.add_argument("--out", default="docs/results.md")
    ap.add_argument("--max-dist", type=float, default=2.0)
    ap.add_argument("--keep-recordings", action="store_true",
                    help="keep each recording's adc.bin (~24 MB per simulated second) and reuse it")
    ap.add_argument("--tag", help="cache name of this tracker build (default: hash of --rcmot)")
    ap.add_argument("--report-only", action="store_true",
                    help="only write the report from the runs already cached under --work")
    ap.add_argument("--camera-model", default="models/camera_detector.onnx",
                    help="camera detector of the pixel pass (rendered frames → YOLO, as configs/demo.toml)")
    ap.add_argument("--no-pixels", action="store_true", help="skip the pixel-camera pass")
    ap.add_argument("--cfd-models", default="models",
                    help="directory of the learned CFD for the fourth pass (pixels + learned CFD, the demo)")
    ap.add_argument("--no-learned", action="store_true", help="skip the learned-CFD pass")
    args = ap.parse_args()
    if args.no_pixels:
        args.camera_model = None
    elif not os.path.exists(args.camera_model):
        ap.error(f"--camera-model {args.camera_model} missing (or pass --no-pixels)")
    if args.no_learned or not args.camera_model:
        args.cfd_models = None
    elif not all(os.path.exists(os.path.join(args.cfd_models, f"cfd_{k}.onnx")) for k in ("radar", "image", "head")):
        ap.error(f"--cfd-models {args.cfd_models}: cfd_radar/image/head.onnx missing (or pass --no-learned)")
    presets = [p for p in args.presets.split(",") if p]
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        ap.error(f"unknown presets {unknown}; known: {PRESETS}")
    if not os.path.exists(args.rcmot):
        ap.error(f"{args.rcmot} missing: cargo build --release -p rcmot")
    args.tag = args.tag or default_tag(args)
    print(f"cache: {os.path.join(args.work, 'runs', args.tag)}", file=sys.stderr)
    run_sets = ["eval", "tune"] if args.seeds == "all" else [args.seeds]
    table = run_all(args, presets, run_sets)
    # The report also shows any other set already cached for this build.
    other = [s for s in ("eval", "tune") if s not in run_sets]
    if other:
        saved, args.report_only = args.report_only, True
        for k, v in run_all(args, presets, other).items():
            table[k] = v
        args.report_only = saved
    sets = [s for s in ("eval", "tune") if any(k[0] == s for k in table)]
    plots_dir = os.path.join(os.path.dirname(args.out) or ".", "results")
    os.makedirs(plots_dir, exist_ok=True)
    if sets:
        first = SEED_SETS[sets[0]][0]
        for preset in presets:
            d1 = run_dir(args, preset, first)
            outp = os.path.join(d1, "out_warm" if os.path.exists(os.path.join(d1, "out_warm")) else "out_cold")
            if os.path.exists(os.path.join(d1, "gt.csv")):
                plot(os.path.join(plots_dir, f"{preset}.png"), os.path.join(d1, "gt.csv"),
                     [os.path.join(outp, f"tracks_{t}.csv") for t in TRACKERS])
    write_md(args, presets, sets, table, plots_dir)


def main_table(L, presets, table, s):
    L.append("| preset | start | tracker | " + " | ".join(h for _, h, _ in COLUMNS) + " | seeds |")
    L.append("|---|---|---|" + "---|" * len(COLUMNS) + "---|")
    for preset in presets:
        for p in ("cold", "warm", "pixels", "learned"):
            per = table.get((s, preset, p))
            if not per:
                continue
            for t in TRACKERS:
                js = per.get(t, [])
                cells = [fmt(*mean_ci([j["total"].get(k) for j in js]), pct) for k, _, pct in COLUMNS]
                L.append(f"| {preset} | {p} | {t} | " + " | ".join(cells) + f" | {len(js)} |")


def class_table(L, presets, table, s):
    L.append("| preset | tracker | class | " + " | ".join(h for _, h, _ in CLASS_COLUMNS) + " |")
    L.append("|---|---|---|" + "---|" * len(CLASS_COLUMNS))
    for preset in presets:
        per = table.get((s, preset, "cold"))
        if not per:
            continue
        for t in TRACKERS:
            for cls in ("person", "car"):
                js = [j for j in per.get(t, []) if cls in j.get("per_class", {})]
                if not js:
                    continue
                cells = [fmt(*mean_ci([j["per_class"][cls].get(k) for j in js]), pct)
                         for k, _, pct in CLASS_COLUMNS]
                L.append(f"| {preset} | {t} | {cls} | " + " | ".join(cells) + " |")


PIXEL_COLUMNS = [("mota", "MOTA %"), ("hota", "HOTA %"), ("idf1", "IDF1 %"), ("fnr", "FNR %"),
                 ("class_accuracy", "class acc %")]


def pixel_table(L, presets, table, s, pass_a="cold", pass_b="pixels", names=("box", "pixels")):
    """Camera and fusion trackers of `pass_a` (default: the box-simulator camera, cold) and
    `pass_b` (default: the pixel camera): a → b per metric, and the paired difference (b − a)
    with its 95 % CI."""
    L.append("| preset | tracker | " + " | ".join(f"{h} {names[0]} → {names[1]} (Δ)" for _, h in PIXEL_COLUMNS)
             + " | seeds |")
    L.append("|---|---|" + "---|" * len(PIXEL_COLUMNS) + "---|")
    for preset in presets:
        box, pix = table.get((s, preset, pass_a)), table.get((s, preset, pass_b))
        if not box or not pix:
            continue
        for t in ("camera", "fusion"):
            seeds_box = {j.get("seed"): j for j in box.get(t, [])}
            pairs = [(seeds_box[j.get("seed")], j) for j in pix.get(t, []) if j.get("seed") in seeds_box]
            cells = []
            for k, _ in PIXEL_COLUMNS:
                b = [a["total"].get(k) for a, _ in pairs]
                p = [c["total"].get(k) for _, c in pairs]
                d = [y - x for x, y in zip(b, p) if x is not None and y is not None]
                mb, _ = mean_ci(b)
                mp, _ = mean_ci(p)
                md, cd = mean_ci(d)
                if mb is None or mp is None or md is None:
                    cells.append("–")
                    continue
                ci = f" ± {100 * cd:.1f}" if cd is not None else ""
                cells.append(f"{100 * mb:.1f} → {100 * mp:.1f} ({100 * md:+.1f}{ci})")
            L.append(f"| {preset} | {t} | " + " | ".join(cells) + f" | {len(pairs)} |")


def write_md(args, presets, sets, table, plots_dir):
    def title(s):
        seeds = SEED_SETS[s][:args.first]
        return f"{SET_NAME[s]} seeds {seeds[0]}–{seeds[-1]}"

    L = []
    cmd = f"tools/results.py --seeds {args.seeds} --seconds {args.seconds:g} --jobs {args.jobs}"
    if args.first is not None:
        cmd += f" --first {args.first}"
    if args.presets != ",".join(PRESETS):
        cmd += f" --presets {args.presets}"
    if args.max_dist != 2.0:
        cmd += f" --max-dist {args.max_dist:g}"
    L.append("# Results: CLEAR MOT, HOTA and IDF1 on the simulated presets\n")
    L.append(f"Generated by `{cmd}` (each preset simulated for {args.seconds:g} s per seed with "
             f"`rcmot sim`, replayed with `rcmot replay`, evaluated with `rcmot eval --max-dist "
             f"{args.max_dist:g}`; cache tag `{args.tag}`). Seed sets: "
             + ", ".join(f"**{title(s)}**" for s in sets) + ". Parameters are chosen on the "
             "tuning seeds only; the held-out seeds are the headline (docs/tracking.md, "
             "\"Evaluation discipline\"). Values are mean ± 95 % confidence interval over seeds "
             "(Student t); rates and scores in %, MOTP in m. Definitions: CLEAR MOT "
             "`crates/eval/src/clear_mot.rs` (agrees with py-motmetrics 1.4), HOTA / DetA / AssA "
             "(mean over α 0.05..0.95, similarity max(0, 1 − d / max_dist)) and IDF1 "
             "`crates/eval/src/hota.rs` (agrees with TrackEval 1.3). "
             "*cold*: the online calibration starts from nothing, so the camera and the fused camera "
             "positions are unavailable until its first estimate; *warm*: the tracker starts with the "
             "calibration a previous session persisted. The Stone Soup peer baseline on the same "
             "radar detections is in [results-peer.md](results-peer.md) (hand-written, not "
             "regenerated here).\n")
    for s in sets:
        L.append(f"## Per preset and tracker, {title(s)} (paper Table IV layout)\n")
        main_table(L, presets, table, s)
        L.append("")
    for s in sets:
        if not any(k[0] == s and k[2] == "pixels" for k in table):
            continue
        L.append(f"## Camera on pixels vs the box simulator, {title(s)} (cold start)\n")
        L.append("The same recordings replayed twice: *box* with the box simulator's camera.csv "
                 "(boxes from ground truth with the simulator's detection model: misses, jitter, "
                 "false alarms), *pixels* with every camera frame rendered as `camera_ingest` renders "
                 "it live and detected by the shipped `models/camera_detector.onnx` at score 0.45, as "
                 "in `configs/demo.toml` (`rcmot replay --camera-model`). Δ = pixels − box, mean ± "
                 "95 % CI of the per-seed differences. The radar tracker is the same in both.\n")
        pixel_table(L, presets, table, s)
        L.append("")
    for s in sets:
        if not any(k[0] == s and k[2] == "learned" for k in table):
            continue
        L.append(f"## The learned CFD vs the built-in CFD, camera on pixels, {title(s)} (cold start)\n")
        L.append("The pixel pass above (built-in CFD) against the same recordings replayed with the "
                 "demo's learned CFD (`rcmot replay --camera-model … --cfd-models models`: radar "
                 "branch in the radar detector, image branch in the pixel camera, head in calibrator "
                 "and tracker; models/cfd.md). Δ = learned − built-in, mean ± 95 % CI of the per-seed "
                 "differences.\n")
        pixel_table(L, presets, table, s, "pixels", "learned", ("built-in", "learned"))
        L.append("")
    for s in sets:
        L.append(f"## Person vs car, {title(s)} (paper Table V layout; cold start)\n")
        L.append("GT-side counts (FN, IDSW, matches, TPs) by the object's class, FP by the track's class.\n")
        class_table(L, presets, table, s)
        L.append("")
    if sets:
        L.append(f"## Trajectories (seed {SEED_SETS[sets[0]][0]}; ground truth grey, tracks coloured "
                 "by id; radar, camera, fusion)\n")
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
