#!/usr/bin/env python3
"""What the MCAP recorder costs: issue 18's benchmark.

Runs the supervised pipeline (`rcmot run`) on the built-in simulated scenario several times,
changed only in its `[record]` section, in interleaved order (rep 1: off, A, B, ...; rep 2 starts
one variant later, ...), so slow drifts of the machine hit every variant alike. Per run it
reads the radar end-to-end latency (`track/e2e.radar` of `latency.txt`) and the recorder's own
shutdown line (`recording written`: bytes, MB/s, CPU of all its threads by getrusage, queue
drops). Two pipelines:

  demo    configs/sim-boxes.toml (no camera frames): off | detections+tracks | all but rad (ADC, RA)
  pixels  configs/demo.toml (camera_ingest renders 640x480 RGB frames at 30 fps):
          off | + raw camera frames | + JPEG camera frames (worker thread)

Prints a Markdown table (medians over the reps, min-max in brackets) and the p99 ratio of each
recording variant to "off" of the same rep. Usage:

  cargo build --release --workspace --bins
  python3 tools/bench_recorder.py [--pipelines demo,pixels] [--seconds 12] [--reps 3]
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

NO_ADC = '["radar_detections", "camera_detections", "calibration", "tracks/fusion", "tracks/radar", "telemetry"]'
VARIANTS = {
    "demo": [
        ("off", None),
        ("detections + tracks", f"channels = {NO_ADC}"),
        ("all but rad (ADC, RA power)", "channels = []"),
    ],
    "pixels": [
        ("off", None),
        ("+ raw camera frames", f"channels = {NO_ADC[:-1]}, \"camera_frames\"]"),
        ("+ JPEG camera frames", f"channels = {NO_ADC[:-1]}, \"camera_frames\"]\ncompress_images = true"),
    ],
}


def pipeline_text(name, out_dir, ns, seconds, record):
    file = {"demo": "sim-boxes", "pixels": "demo"}[name]
    text = (ROOT / "configs" / f"{file}.toml").read_text().replace("{config_dir}", str(ROOT / "configs"))
    lines, section = [], ""
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            section = s
        key = s.split("=")[0].strip() if "=" in s else ""
        if section == "[run]" and key == "namespace":
            line = f'namespace = "{ns}"'
        elif section == "[run]" and key == "output_dir":
            line = f'output_dir = "{out_dir}"'
        elif section == "[run]" and key == "duration_s":
            line = f"duration_s = {seconds}"
        elif section == "[run]" and key == "radar_cfg":
            line = f'radar_cfg = "{ROOT / "configs/radar/awr1843_rad256.cfg"}"'
        lines.append(line)
    text = "\n".join(lines) + "\n"
    if record is not None:
        text += f"\n[record]\nenabled = true\n{record}\n"
    return text


def e2e(latency_txt):
    for line in latency_txt.splitlines():
        f = line.split()
        if f and f[0] == "track/e2e.radar":
            return {"count": int(f[1]), "p50": float(f[2]), "p99": float(f[4])}
    raise RuntimeError("no track/e2e.radar row in latency.txt")


ANSI = re.compile(r"\x1b\[[0-9;]*m")


def recorder_line(log):
    log = ANSI.sub("", log)
    line = next((l for l in log.splitlines() if "recording written" in l), None)
    if line is None:
        return None
    def num(k):
        m = re.search(rf"\b{k}=([0-9.e+-]+)", line)
        return float(m.group(1)) if m else float("nan")
    return {k: num(k) for k in ["bytes", "mb_per_s", "cpu_percent", "dropped", "wall_s"]}


def one_run(binary, name, label, record, seconds, work, tag):
    out = work / tag
    ns = f"benchrec{os.getpid()}{tag}"
    p = work / f"{tag}.toml"
    p.write_text(pipeline_text(name, out, ns, seconds, record))
    r = subprocess.run([binary, "run", str(p), "--status", "off"], capture_output=True, text=True,
                       timeout=seconds + 120)
    if r.returncode != 0:
        raise RuntimeError(f"{name}/{label}: rcmot run failed:\n{r.stdout}\n{r.stderr}")
    res = e2e((out / "latency.txt").read_text())
    if record is not None:
        rec = recorder_line((out / "logs" / "recorder.log").read_text())
        if rec is None:
            raise RuntimeError(f"{name}/{label}: no 'recording written' line in the recorder log")
        res.update(rec)
    return res


def med(xs):
    xs = [x for x in xs if x == x]
    if not xs:
        return "–"
    m = statistics.median(xs)
    return f"{m:.3g} [{min(xs):.3g}–{max(xs):.3g}]" if len(xs) > 1 else f"{m:.3g}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pipelines", default="demo,pixels")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--bin", default=str(ROOT / "target/release/rcmot"))
    a = ap.parse_args()
    if not Path(a.bin).exists():
        sys.exit(f"{a.bin} is not built: cargo build --release --workspace --bins")
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"load average at start: {load:.2f}; {a.reps} reps of {a.seconds:g} s per variant", flush=True)
    with tempfile.TemporaryDirectory(prefix="rcmot-bench-recorder-") as tmp:
        work = Path(tmp)
        for name in a.pipelines.split(","):
            variants = VARIANTS[name]
            results = {label: [] for label, _ in variants}
            for rep in range(a.reps):
                order = variants[rep % len(variants):] + variants[:rep % len(variants)]
                for label, record in order:
                    tag = f"{name}{rep}{variants.index((label, record))}"
                    res = one_run(a.bin, name, label, record, a.seconds, work, tag)
                    results[label].append(res)
                    print(f"  {name} rep {rep + 1} {label}: e2e p50 {res['p50']:.2f} p99 {res['p99']:.2f} ms "
                          f"({res['count']} frames)" + (f", {res['mb_per_s']:.1f} MB/s, CPU {res['cpu_percent']:.1f} %, "
                                                         f"drops {res['dropped']:.0f}" if record else ""), flush=True)
            print(f"\n### {name}\n")
            print("| recording | MB/s | recorder CPU (% of a core) | queue drops | radar e2e p50 (ms) | p99 (ms) | p99 / off (same rep) | frames |")
            print("| --- | --- | --- | --- | --- | --- | --- | --- |")
            off = results["off"]
            for label, record in variants:
                rs = results[label]
                ratio = [r["p99"] / o["p99"] for r, o in zip(rs, off)] if record else []
                g = lambda k: [r.get(k, float("nan")) for r in rs]
                print(f"| {label} | {med(g('mb_per_s'))} | {med(g('cpu_percent'))} | {med(g('dropped'))} | "
                      f"{med(g('p50'))} | {med(g('p99'))} | {med(ratio) if ratio else '–'} | {med(g('count'))} |")
            print(flush=True)
    try:
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
    except OSError:
        pass


if __name__ == "__main__":
    main()
