"""Radar training and evaluation data from the simulator, through rcmot's own radar chain.

Shared by `radar_yolo.py` (and its evaluation). Every array comes from `rcmot export-dataset`,
which runs the offline pipeline's radar chain (the live file source, the FFT with the fused RA
power map, `detect_with_power`): the RA dB map `radar_detect` hands RadarYOLO and the CFAR
detections it publishes, frame for frame. Nothing here re-implements the DSP.

Seeds: 1000+ train (random scenes and the presets), 1-10 validation (checkpoint and threshold
choice), 101-120 evaluation (reported numbers only), 121 the Rust test's own.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Model classes, in model order (tools/train/README.md): the simulator's bus and truck are one
# class, `truck` (the names file says so).
CLASSES = ["person", "bicycle", "car", "truck"]
CLASS_OF_GT = {"person": 0, "bicycle": 1, "car": 2, "truck": 3, "bus": 3, "motorcycle": 1}

EVAL_PRESETS = ["campus-street", "controlled-1", "controlled-2", "urban-intersection"]
TRAIN_PRESETS = EVAL_PRESETS + ["controlled-3", "decalibration"]

# Half extents of the label boxes (range m, cross-range m) per class; the azimuth main lobe of the
# 8-element array (±A/16 bins to the −3 dB points, about) is added to the cross-range size.
HALF_EXTENT_M = [(0.5, 0.4), (1.0, 0.5), (2.3, 1.0), (4.5, 1.3)]
LOBE_HALF_BINS = 8.0


def run(cmd: list[str]) -> None:
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr[-2000:]}")


def random_scene_toml(seed: int, path: Path, seconds: float) -> Path:
    """A random scene (seed-determined): 3-9 objects of every class on random straight or bent
    paths in front of the sensors, random clutter; the presets' sensor set-up."""
    rng = np.random.default_rng(seed)
    lines = [
        f'name = "random-{seed}"',
        f'description = "random training scene, seed {seed}"',
        f"duration_s = {seconds}",
        f"seed = {seed}",
        "",
        "[clutter]",
        f"random_count = {int(rng.integers(4, 16))}",
        f"random_rcs_m2 = [0.05, {rng.uniform(0.3, 3.0):.2f}]",
        "random_region_m = [-18.0, 18.0, 3.0, 42.0]",
        "",
    ]
    n = int(rng.integers(3, 10))
    # Class mix: persons and cars most, bicycles and big vehicles less (as in the presets, but
    # with enough of each rare class to learn it).
    classes = rng.choice(["person", "bicycle", "car", "truck", "bus"], size=n, p=[0.34, 0.2, 0.28, 0.1, 0.08])
    speed = {"person": (0.6, 2.0), "bicycle": (2.5, 6.0), "car": (2.0, 11.0), "truck": (2.0, 8.0), "bus": (2.0, 8.0)}
    for i, c in enumerate(classes):
        lo, hi = speed[c]
        # A path through the field of view: start and end anywhere in the area, sometimes a corner.
        pts = []
        for _ in range(int(rng.integers(2, 4))):
            y = rng.uniform(3.0, 44.0)
            x = rng.uniform(-0.75, 0.75) * y + rng.uniform(-3, 3)
            pts.append([round(float(x), 2), round(float(y), 2)])
        path_m = ", ".join(f"[{x}, {y}]" for x, y in pts)
        lines += [
            "[[objects]]",
            f"id = {i + 1}",
            f'class = "{c}"',
            f"path_m = [{path_m}]",
            "closed = true",
            f"speed_mps = {rng.uniform(lo, hi):.2f}",
            f"start_s = {rng.uniform(0.0, 1.0):.2f}",
            "",
        ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path


@dataclass
class Recording:
    """One exported recording: RA maps, their frames, CFAR detections, truth."""

    name: str
    ra_db: np.ndarray  # [F, R, A] f32 (memory-mapped)
    frames: np.ndarray  # [F] recording frame index of each map
    radar: dict
    gt: dict  # frame -> list of (class index, x, y, id)
    cfar: dict  # frame -> list of (x, y)


def simulate_and_export(rcmot: str, scenario: str, seed: int, seconds: float, every: int, out: Path,
                        frames: str | None = None) -> Path:
    """`rcmot sim` + `rcmot export-dataset` into `out` (cached: skipped when done)."""
    done = out / "done"
    if done.exists():
        return out
    rec = out / "rec"
    run([rcmot, "sim", "--scenario", scenario, "--seed", str(seed), "--seconds", str(seconds), "--out", str(rec), "--quiet"])
    cmd = [rcmot, "export-dataset", "--recording", str(rec), "--out", str(out), "--every", str(every)]
    if frames:
        cmd += ["--frames", frames]
    run(cmd)
    # The ADC capture is large and no longer needed; gt.csv, meta.json and radar.cfg stay.
    (rec / "adc.bin").unlink(missing_ok=True)
    done.write_text("ok\n")
    return out


def read_gt(path: Path) -> dict:
    gt: dict = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            c = CLASS_OF_GT.get(row["class"])
            if c is None:
                continue
            gt.setdefault(int(row["frame"]), []).append((c, float(row["x"]), float(row["y"]), int(row["id"])))
    return gt


def read_dets_csv(path: Path) -> dict:
    """`rcmot detect` CSV -> frame -> [(x, y, class index or -1, score)]."""
    dets: dict = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            c = CLASS_OF_GT.get(row["class"], -1)
            dets.setdefault(int(row["frame"]), []).append((float(row["x"]), float(row["y"]), c, float(row["score"])))
    return dets


def load(out: Path) -> Recording:
    ra = np.load(out / "ra_db.npy", mmap_mode="r")
    frames = np.loadtxt(out / "frames.csv", delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)[:, 1]
    radar = json.loads((out / "radar.json").read_text())
    return Recording(out.name, ra, frames, radar, read_gt(out / "rec" / "gt.csv"),
                     read_dets_csv(out / "cfar.csv"))


def in_map(x: float, y: float, radar: dict) -> tuple[float, float] | None:
    """(row, col) of a ground point in the RA map (fractional bins), None outside it."""
    r = math.hypot(x, y)
    if r <= 0.0:
        return None
    a = radar["azimuth_bins"]
    row = r / radar["range_resolution_m"]
    col = a / 2 + (x / r) * a / 2
    if not (1.0 <= row < radar["range_bins"] - 1 and 0.0 <= col < a and y > 0):
        return None
    return row, col


def label_boxes(objs: list, radar: dict) -> np.ndarray:
    """[N, 5] boxes (class, row, col, half_rows, half_cols) in RA bins of the objects in the map."""
    out = []
    dr = radar["range_resolution_m"]
    a = radar["azimuth_bins"]
    for c, x, y, _ in objs:
        rc = in_map(x, y, radar)
        if rc is None:
            continue
        r = math.hypot(x, y)
        hr, hx = HALF_EXTENT_M[c]
        out.append((c, rc[0], rc[1], max(hr / dr, 1.5), LOBE_HALF_BINS + hx / r * a / 2))
    return np.array(out, np.float32).reshape(-1, 5)


def greedy_match(truth: list, dets: list, gate_m: float) -> list:
    """Greedy nearest matching within `gate_m` (shortest pairs first; as tests/detect_recall.rs,
    but globally ordered): [(truth index, detection index, distance)]."""
    pairs = []
    for i, (gx, gy) in enumerate(truth):
        for j, (x, y) in enumerate(dets):
            d = math.hypot(x - gx, y - gy)
            if d <= gate_m:
                pairs.append((d, i, j))
    pairs.sort()
    used_t, used_d, out = set(), set(), []
    for d, i, j in pairs:
        if i in used_t or j in used_d:
            continue
        used_t.add(i)
        used_d.add(j)
        out.append((i, j, d))
    return out
