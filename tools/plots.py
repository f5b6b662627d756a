#!/usr/bin/env python3
"""Readable result figures: trajectories per preset and tracker, and a MOTA/HOTA bar chart.

Developer-only (matplotlib is not in the test venv and none of this runs in CI):

    python3 -m venv /tmp/peer/venv && /tmp/peer/venv/bin/pip install matplotlib==3.11.2
    /tmp/peer/venv/bin/python tools/plots.py --work /tmp/peer/work --seeds 101-110 \\
        [--presets controlled-1,...] [--plot-seed 101] [--out docs/results] [--rcmot target/release/rcmot]

--work holds one directory per preset and seed, <work>/<preset>/<seed>/, in either layout:
`tools/peer/stonesoup_radar.py` (rec/gt.csv, rec/scenario.toml, out/tracks_*.csv) or
`tools/results.py` (gt.csv, out_cold/tracks_*.csv). Trackers are the tracks CSVs found there:
tracks_peer.csv (the Stone Soup peer), tracks_radar.csv, tracks_camera.csv, tracks_fusion.csv.

Writes, under --out:
- `<preset>-tracks.png`: one panel per tracker for --plot-seed: x/y in metres (radar frame: x
  right, y forward, radar at the origin), the radar's and the camera's field of view as wedges
  (from the recording's scenario.toml; the paper's defaults when it is missing), ground truth as
  grey lines, tracks as coloured lines (one colour per id), MOTA of that recording in the title.
- `mota-hota.png`: mean MOTA and HOTA (± 95 % CI over --seeds, Student t) per preset and tracker,
  from `rcmot eval --json --max-dist 2`. HOTA is drawn where the eval JSON has a `hota` field
  (top level or under `total`); a build of rcmot without it gives a MOTA-only chart.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

try:
    import tomllib
except ImportError:  # Python < 3.11: no scenario parsing, the defaults are used
    tomllib = None

TRACKERS = [("peer", "Stone Soup peer"), ("radar", "rcmot radar"), ("camera", "rcmot camera"),
            ("fusion", "rcmot fusion")]
PRESETS = ["controlled-1", "controlled-2", "campus-street", "urban-intersection"]
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
       18: 2.101, 19: 2.093}


def seeds_arg(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def paths(work, preset, seed):
    """(gt.csv, scenario.toml or None, {tracker: tracks csv}) for one recording, or None."""
    d = os.path.join(work, preset, str(seed))
    for gt, out in ((os.path.join(d, "rec", "gt.csv"), os.path.join(d, "out")),
                    (os.path.join(d, "gt.csv"), os.path.join(d, "out_cold"))):
        if os.path.exists(gt):
            scen = os.path.join(os.path.dirname(gt), "scenario.toml")
            tracks = {k: os.path.join(out, f"tracks_{k}.csv") for k, _ in TRACKERS
                      if os.path.exists(os.path.join(out, f"tracks_{k}.csv"))}
            return gt, (scen if os.path.exists(scen) else None), tracks
    return None


def read_paths(path):
    """Tracks/GT CSV -> {id: ([frame], [x], [y])}."""
    by_id = {}
    with open(path, newline="") as f:
        for line, r in enumerate(csv.DictReader(f), start=2):
            try:
                fr, tid, x, y = int(r["frame"]), int(r["id"]), float(r["x"]), float(r["y"])
            except (KeyError, TypeError, ValueError) as e:
                raise SystemExit(f"{path} line {line}: {e}")
            p = by_id.setdefault(tid, ([], [], []))
            p[0].append(fr)
            p[1].append(x)
            p[2].append(y)
    return by_id


def broken(frames, xs, ys):
    """Line coordinates with a gap (NaN) wherever the id skips frames."""
    X, Y = [], []
    for i, (fr, x, y) in enumerate(zip(frames, xs, ys)):
        if i and fr - frames[i - 1] > 1:
            X.append(float("nan"))
            Y.append(float("nan"))
        X.append(x)
        Y.append(y)
    return X, Y


def sensors(scenario):
    """Radar half-FOV (deg), camera position (x, y), camera left/right edges (deg from +y)."""
    radar_fov, cam = 60.0, {}
    if scenario and tomllib:
        with open(scenario, "rb") as f:
            s = tomllib.load(f)
        radar_fov = float(s.get("radar", {}).get("fov_deg", 60.0))
        cam = s.get("camera", {})
    w, fx, cx = float(cam.get("width_px", 640)), float(cam.get("fx_px", 545)), float(cam.get("cx_px", 315))
    yaw = float(cam.get("yaw_deg", 0.0))
    left = yaw - math.degrees(math.atan(cx / fx))
    right = yaw + math.degrees(math.atan((w - cx) / fx))
    return radar_fov, (float(cam.get("offset_x_m", 0.0)), float(cam.get("offset_y_m", 0.0))), (left, right)


def wedge_xy(origin, a_deg, b_deg, r):
    xs, ys = [origin[0]], [origin[1]]
    n = 40
    for i in range(n + 1):
        a = math.radians(a_deg + (b_deg - a_deg) * i / n)
        xs.append(origin[0] + r * math.sin(a))
        ys.append(origin[1] + r * math.cos(a))
    xs.append(origin[0])
    ys.append(origin[1])
    return xs, ys


def evaluate(rcmot, gt, tracks, max_dist):
    r = subprocess.run([rcmot, "eval", "--gt", gt, "--tracks", tracks, "--max-dist", str(max_dist),
                        "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise SystemExit(f"rcmot eval --tracks {tracks} failed:\n{r.stderr[-1500:]}")
    return json.loads(r.stdout)


def metric(j, name):
    v = j.get(name, j.get("total", {}).get(name))
    if isinstance(v, dict):  # e.g. {"hota": ..., "deta": ...}
        v = v.get(name)
    return float(v) if isinstance(v, (int, float)) else None


def trajectories(plt, args, preset, seed, evals):
    p = paths(args.work, preset, seed)
    if p is None:
        print(f"  {preset} seed {seed}: no recording under {args.work}", file=sys.stderr)
        return None
    gt_path, scen, tracks = p
    gt = read_paths(gt_path)
    radar_fov, cam_pos, (cam_l, cam_r) = sensors(scen)
    allx = [x for _, xs, _ in gt.values() for x in xs] + [0.0]
    ally = [y for _, _, ys in gt.values() for y in ys] + [0.0]
    x0, x1 = min(allx) - 3, max(allx) + 3
    y0, y1 = -2.0, max(ally) + 4
    reach = math.hypot(max(abs(x0), abs(x1)), y1) * 1.2
    kinds = [(k, name) for k, name in TRACKERS if k in tracks]
    panel_w = 3.6 if len(kinds) <= 3 else 3.0
    panel_h = min(panel_w * 1.4, max(1.6, panel_w * (y1 - y0) / (x1 - x0)))
    fig, axes = plt.subplots(1, len(kinds), figsize=(panel_w * len(kinds), panel_h + 1.3), sharex=True,
                             sharey=True, squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax, (k, name) in zip(axes[0], kinds):
        wx, wy = wedge_xy((0.0, 0.0), -radar_fov, radar_fov, reach)
        ax.fill(wx, wy, color="#4c72b0", alpha=0.13, lw=0, label=f"radar FOV ±{radar_fov:g}°")
        cx_, cy_ = wedge_xy(cam_pos, cam_l, cam_r, reach)
        ax.plot(cx_, cy_, color="#dd8452", lw=0.8, ls="--", label="camera FOV")
        for i, (fr, xs, ys) in enumerate(gt.values()):
            X, Y = broken(fr, xs, ys)
            ax.plot(X, Y, color="0.55", lw=3.2, alpha=0.45, solid_capstyle="round",
                    label="ground truth" if i == 0 else None)
        tr = read_paths(tracks[k])
        for i, (tid, (fr, xs, ys)) in enumerate(sorted(tr.items())):
            X, Y = broken(fr, xs, ys)
            ax.plot(X, Y, color=cmap(tid % 10), lw=0.9, label="tracks (colour = id)" if i == 0 else None)
        ax.plot([0], [0], marker="^", color="k", ms=7, ls="none", label="radar")
        ax.plot([cam_pos[0]], [cam_pos[1]], marker="s", mfc="none", color="k", ms=6, ls="none",
                label="camera")
        mota = evals.get((preset, seed, k), {}).get("mota")
        ax.set_title(f"{name}\n{len(tr)} ids" + (f", MOTA {100 * mota:.1f} %" if mota is not None else ""),
                     fontsize=9)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, right)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(plt.MaxNLocator(5, integer=True))
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0][0].set_ylabel("y (m, forward)", fontsize=8)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=7, frameon=False)
    fig.suptitle(f"{preset}, seed {seed}: ground truth vs tracks (radar frame, max-dist 2 m)", fontsize=10)
    fig.tight_layout(rect=(0, 0.4 / (panel_h + 1.3), 1, 1))
    out = os.path.join(args.out, f"{preset}-tracks.png")
    fig.savefig(out, dpi=args.dpi)
    plt.close(fig)
    return out


def bars(plt, args, presets, evals, seeds):
    kinds = [k for k, _ in TRACKERS if any(key[2] == k for key in evals)]
    names = dict(TRACKERS)
    mets = [m for m in ("mota", "hota") if any(e.get(m) is not None for e in evals.values())]
    fig, axes = plt.subplots(1, len(mets), figsize=(5.2 * len(mets), 3.9), squeeze=False)
    cmap = plt.get_cmap("tab10")
    width = 0.8 / max(1, len(kinds))
    for ax, m in zip(axes[0], mets):
        low = 0.0
        for i, k in enumerate(kinds):
            means, cis = [], []
            for pr in presets:
                xs = [evals[(pr, s, k)][m] for s in seeds
                      if (pr, s, k) in evals and evals[(pr, s, k)].get(m) is not None]
                mu = sum(xs) / len(xs) if xs else float("nan")
                sd = math.sqrt(sum((x - mu) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
                means.append(100 * mu)
                cis.append(100 * T95.get(len(xs) - 1, 1.96) * sd / math.sqrt(len(xs)) if len(xs) > 1 else 0.0)
            pos = [j + (i - (len(kinds) - 1) / 2) * width for j in range(len(presets))]
            ax.bar(pos, means, width, yerr=cis, capsize=2, color=cmap(i), label=names[k],
                   error_kw={"lw": 0.8})
            low = min([low] + [mu for mu in means if math.isfinite(mu)])
        ax.set_xticks(range(len(presets)))
        ax.set_xticklabels(presets, fontsize=7)
        ax.set_ylabel(f"{m.upper()} %", fontsize=8)
        ax.set_ylim(min(0.0, low - 10.0), 100)
        ax.tick_params(labelsize=7)
        ax.grid(True, axis="y", lw=0.3, alpha=0.5)
        ax.set_title(f"{m.upper()} (mean ± 95 % CI, seeds {args.seeds})", fontsize=9)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    out = os.path.join(args.out, "mota-hota.png")
    fig.savefig(out, dpi=args.dpi)
    plt.close(fig)
    return out, mets


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/peer/work")
    ap.add_argument("--seeds", default="101-110", help="seeds averaged in the bar chart")
    ap.add_argument("--plot-seed", type=int, help="recording of the trajectory figures (default: first seed)")
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--out", default="docs/results")
    ap.add_argument("--rcmot", default="target/release/rcmot")
    ap.add_argument("--max-dist", type=float, default=2.0)
    ap.add_argument("--dpi", type=int, default=80)
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = [p for p in args.presets.split(",") if p]
    seeds = seeds_arg(args.seeds)
    plot_seed = args.plot_seed if args.plot_seed is not None else seeds[0]
    os.makedirs(args.out, exist_ok=True)
    evals = {}
    for pr in presets:
        for s in sorted(set(seeds) | {plot_seed}):
            p = paths(args.work, pr, s)
            if p is None:
                continue
            print(f"{pr} seed {s}: eval", file=sys.stderr, flush=True)
            for k, tr in p[2].items():
                j = evaluate(args.rcmot, p[0], tr, args.max_dist)
                evals[(pr, s, k)] = {"mota": metric(j, "mota"), "hota": metric(j, "hota")}
    if not evals:
        raise SystemExit(f"no recordings for {presets} seeds {args.seeds} under {args.work}")
    for pr in presets:
        out = trajectories(plt, args, pr, plot_seed, evals)
        if out:
            print(f"wrote {out} ({os.path.getsize(out) // 1024} KB)", file=sys.stderr)
    seeds_in = [s for s in seeds if any((pr, s, k) in evals for pr in presets for k, _ in TRACKERS)]
    out, mets = bars(plt, args, presets, evals, seeds_in)
    print(f"wrote {out} ({os.path.getsize(out) // 1024} KB; {', '.join(mets)})", file=sys.stderr)


if __name__ == "__main__":
    main()
