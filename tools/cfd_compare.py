#!/usr/bin/env python3
"""The learned CFD against the built-in one on held-out seeds (docs/calibration.md).

    python3 tools/cfd_compare.py [--seeds 101-105] [--jobs 2] [--work /tmp/rcmot-cfd-compare]

For every preset and seed it records a simulated run (`rcmot sim`) and judges both CFDs on it
with `rcmot cfd-eval --json` (the whole offline pipeline with the pixel camera; for the learned
CFD the radar branch, image branch and head run where the live processes run them). Presets:
campus-street, controlled-1 and urban-intersection for 130 s (calibration error after 30 s and
120 s), decalibration for its 40 s (the camera is knocked at 15 s and 28 s: recovery times).

Prints one Markdown table (mean ± standard deviation over the seeds of each preset, and the
difference learned − built-in with its spread over the paired seeds) and writes every result to
docs/results/cfd_compare.json. Seeds 101-120 are evaluation seeds: never tune on them.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PRESETS = {"campus-street": 130, "controlled-1": 130, "urban-intersection": 130, "decalibration": 40}


def seeds(spec):
    out = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stderr[-3000:]}")
    return r.stdout


def simulate(rcmot, work, preset, seed):
    """The recording of (preset, seed), unless it is there (or both CFDs already ran on it)."""
    rec = work / f"{preset}-{seed}"
    done = all((work / f"{preset}-{seed}.{c}.json").exists() for c in ("builtin", "onnx"))
    if not done and not ((rec / "adc.bin").exists() and (rec / "meta.json").exists()):
        run([rcmot, "sim", "--scenario", preset, "--seed", str(seed), "--seconds", str(PRESETS[preset]),
             "--out", str(rec), "--quiet"])


def one(rcmot, work, preset, seed, cfd):
    rec = work / f"{preset}-{seed}"
    out = work / f"{preset}-{seed}.{cfd}.json"
    if out.exists():
        r = json.loads(out.read_text())
        r.update(preset=preset, seed=seed)
        return r
    simulate(rcmot, work, preset, seed)
    if not out.exists():
        out.write_text(run([rcmot, "cfd-eval", "--recording", str(rec), "--cfd", cfd, "--json", "--quiet",
                            "--models", str(REPO / "models"),
                            "--camera-model", str(REPO / "models" / "camera_detector.onnx")]))
    r = json.loads(out.read_text())
    r.update(preset=preset, seed=seed)
    # The ADC capture (~3 GB per 130 s) is not needed once both CFDs have run on it.
    if all((work / f"{preset}-{seed}.{c}.json").exists() for c in ("builtin", "onnx")):
        (rec / "adc.bin").unlink(missing_ok=True)
    return r


def fmt(vals, digits=2):
    vals = [v for v in vals if v is not None]
    if not vals:
        return "–"
    m = statistics.mean(vals)
    s = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{m:.{digits}f} ± {s:.{digits}f}"


METRICS = [
    ("pair precision", lambda r: r["pair_precision"], 3),
    ("pair recall", lambda r: r["pair_recall"], 3),
    ("pairs", lambda r: r["pairs"], 0),
    ("first estimate (s)", lambda r: r["first_estimate_s"], 1),
    ("CamToRad 30 s (m)", lambda r: r["cam_to_rad_30s_m"], 2),
    ("CamToRad 120 s (m)", lambda r: r["cam_to_rad_120s_m"], 2),
    ("fusion MOTA (%)", lambda r: r["fusion_mota"], 1),
    ("fusion FPR (%)", lambda r: r["fusion_fpr"], 1),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="101-105")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/rcmot-cfd-compare"))
    ap.add_argument("--rcmot", default=str(REPO / "target" / "release" / "rcmot"))
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "cfd_compare.json")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    env_ort = os.environ.get("ORT_DYLIB_PATH")
    if not env_ort:
        libs = sorted((REPO / ".venv").glob("lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.*"))
        if libs:
            os.environ["ORT_DYLIB_PATH"] = str(libs[0])
    jobs = [(p, s, c) for p in PRESETS for s in seeds(args.seeds) for c in ["builtin", "onnx"]]
    done = []

    def go(j):
        r = one(args.rcmot, args.work, *j)
        done.append(j)
        print(f"[{len(done)}/{len(jobs)}] {j[0]} seed {j[1]} {j[2]}: precision {r['pair_precision']:.3f} "
              f"recall {r['pair_recall']:.3f} MOTA {r['fusion_mota']:.1f}", file=sys.stderr, flush=True)
        return r

    with ThreadPoolExecutor(args.jobs) as ex:
        # Every recording first, once each (both CFDs read the same one), then the evaluations.
        list(ex.map(lambda ps: simulate(args.rcmot, args.work, *ps), sorted({(p, s) for p, s, _ in jobs})))
        results = list(ex.map(go, jobs))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"seeds": args.seeds, "results": results}, indent=1) + "\n")
    by = {(r["preset"], r["seed"], r["cfd"]): r for r in results}
    lines = ["| preset | metric | built-in | learned | learned − built-in |", "| --- | --- | --- | --- | --- |"]
    for p in PRESETS:
        for name, f, d in METRICS:
            b = [f(by[(p, s, "builtin")]) for s in seeds(args.seeds)]
            o = [f(by[(p, s, "onnx")]) for s in seeds(args.seeds)]
            diff = [y - x for x, y in zip(b, o) if x is not None and y is not None]
            if all(v is None for v in b + o):
                continue
            lines.append(f"| {p} | {name} | {fmt(b, d)} | {fmt(o, d)} | {fmt(diff, d)} |")
    # Decalibration: per event (the camera is knocked at 15 s and at 28 s), how often and how fast
    # the online error came back (calibration report's rule) before the recording ended.
    lines += ["", "| decalibration recovery | built-in | learned |", "| --- | --- | --- |"]
    for k, t in enumerate([15, 28]):
        cells = []
        for c in ["builtin", "onnx"]:
            v = [by[(p, s, c)]["decalibration"][k]["reconverged_after_s"]
                 for p in PRESETS for s in seeds(args.seeds)
                 if (p, s, c) in by and len(by[(p, s, c)]["decalibration"]) > k]
            got = sorted(x for x in v if x is not None)
            cells.append(f"{len(got)} of {len(v)} recovered" + (f", after {', '.join(f'{x:.0f}' for x in got)} s" if got else ""))
        lines.append(f"| knock at {t} s | {cells[0]} | {cells[1]} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
