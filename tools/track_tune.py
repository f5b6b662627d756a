#!/usr/bin/env python3
"""Tracker tuning loop on cached recordings (developer tool, standard library only).

usage: tools/track_tune.py [--bin target/release/examples/track_tune] [--cache /tmp/fusion/cache]
                           [--seeds 1-10] [--presets a,b] [--config t.toml] [--warm] [--ci]
                           [--calib-config c.toml]
                           [--cache-missing --rcmot target/release/rcmot --seconds 40]

Expects <cache>/<preset>/<seed>/ made by `track_tune cache` (see examples/track_tune.rs; with
--cache-missing this script simulates and caches what is missing, then drops the ADC capture).
Runs the tracker of the given binary on every cache (cold start; --warm: with the final
calibration, as results.py's warm pass; --calib-config: the calibrator runs again on the
cached detections with that config, so a calibration change needs no new caches) and prints, per preset, the mean fusion / radar / camera
MOTA, fusion FPR, fusion and radar MOTP, and on how many recordings fusion ≥ both sensors alone.
--ci adds the 95 % Student-t half width. Seeds: 1–10 tune, 101–120 evaluate (never tune on them).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys

PRESETS = ["controlled-1", "controlled-2", "controlled-3", "campus-street",
           "urban-intersection", "camera-failure", "radar-failure"]
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
       18: 2.101, 19: 2.093}


def seeds(spec):
    out = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def mean_ci(xs):
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, 0.0
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))
    return m, T95.get(len(xs) - 1, 1.96) * sd / math.sqrt(len(xs))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/examples/track_tune")
    ap.add_argument("--cache", default="/tmp/fusion/cache")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--config")
    ap.add_argument("--warm", action="store_true")
    ap.add_argument("--calib-config", help="run the calibrator again on the cached detections "
                    "with this calibration config instead of replaying the cached estimates")
    ap.add_argument("--ci", action="store_true")
    ap.add_argument("--json", help="write every run's numbers here")
    ap.add_argument("--cache-missing", action="store_true")
    ap.add_argument("--rcmot", default="target/release/rcmot")
    ap.add_argument("--seconds", default="40")
    a = ap.parse_args()
    rows = []
    for p in a.presets.split(","):
        dirs = []
        for s in seeds(a.seeds):
            d = os.path.join(a.cache, p, str(s))
            if not os.path.exists(os.path.join(d, "events.bin")):
                if not a.cache_missing:
                    continue
                rec = d + ".rec"
                subprocess.run([a.rcmot, "sim", "--scenario", p, "--seconds", a.seconds, "--seed",
                                str(s), "--out", rec, "--quiet"], check=True)
                subprocess.run([a.bin, "cache", rec, d], check=True)
                shutil.rmtree(rec)
            dirs.append(d)
        if not dirs:
            continue
        cmd = [a.bin, "run"] + (["--config", a.config] if a.config else []) + \
              (["--warm"] if a.warm else []) + \
              (["--calib-config", a.calib_config] if a.calib_config else []) + dirs
        out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
        for line in out.splitlines():
            j = json.loads(line)
            j["preset"] = p
            j["seed"] = int(os.path.basename(j["rec"]))
            rows.append(j)
    if a.json:
        json.dump(rows, open(a.json, "w"))
    hdr = ("| preset | n | fusion MOTA | radar MOTA | camera MOTA | fusion FPR | fusion MOTP | "
           "radar MOTP | fusion id switches | fusion ≥ both |")
    print(hdr)
    print("|" + "---|" * (hdr.count("|") - 1))
    allw, alln = 0, 0
    for p in a.presets.split(","):
        by = {}
        for r in rows:
            if r["preset"] == p:
                by.setdefault(r["seed"], {})[r["tracker"]] = r
        if not by:
            continue
        ss = sorted(by)

        def col(t, k, pct=True):
            m, ci = mean_ci([by[s][t][k] for s in ss])
            f = 100.0 if pct else 1.0
            txt = f"{m * f:.1f}" if pct else f"{m:.3f}"
            if a.ci:
                txt += f" ± {ci * f:.1f}" if pct else f" ± {ci:.3f}"
            return txt
        wins = sum(1 for s in ss if by[s]["fusion"]["mota"] >= max(by[s]["radar"]["mota"],
                                                                      by[s]["camera"]["mota"]))
        allw, alln = allw + wins, alln + len(ss)
        print(f"| {p} | {len(ss)} | {col('fusion', 'mota')} | {col('radar', 'mota')} | "
              f"{col('camera', 'mota')} | {col('fusion', 'fpr')} | {col('fusion', 'motp_m', False)} | "
              f"{col('radar', 'motp_m', False)} | {sum(by[s]['fusion']['idsw'] for s in ss)} | "
              f"{wins}/{len(ss)} |")
    print(f"fusion ≥ both on {allw}/{alln} recordings", file=sys.stderr)


if __name__ == "__main__":
    main()
