#!/usr/bin/env python3
"""A textbook peer for rcmot's radar tracker: Stone Soup (GNN or JPDA, constant velocity) on the
same radar detections, writing rcmot's tracks CSV so `rcmot eval` scores both the same way.

Developer-only (not in CI, not in tools/setup-python.sh). Its own venv:

    python3 -m venv /tmp/peer/venv && /tmp/peer/venv/bin/pip install stonesoup==1.9.1 matplotlib==3.11.2

Commands (run from the repository root; `PY=/tmp/peer/venv/bin/python`):

    $PY tools/peer/stonesoup_radar.py track DETECTIONS_CSV --out tracks_peer.csv [--q 0.5 ...]
    $PY tools/peer/stonesoup_radar.py tune    --seeds 1-5    [--presets ...] [--work /tmp/peer/work]
    $PY tools/peer/stonesoup_radar.py compare --seeds 101-110 [--presets ...] [--md table.md]
    $PY tools/peer/stonesoup_radar.py --selftest

`track` reads a radar detections CSV (`rcmot detect` output or the `detections_radar.csv` that
`rcmot replay` writes; format in docs/detection.md) and writes `frame,t_ns,id,class,x,y,vx,vy`.
Per radar frame: keep detections with |azimuth| <= --max-azimuth-deg and |Doppler| >
--min-doppler-mps (the moving ones), merge detections closer than --cluster-m (single linkage) into
their mean position, then one Stone Soup step: Kalman predict (nearly constant velocity, --q
m^2/s^3 per axis), GNN (`GNNWith2DAssignment`, Mahalanobis gate --missed-distance) or JPDA
(`JPDA` + `PDAHypothesiser`, mixture reduced to one Gaussian), Kalman update (x, y measured with
sigma --sigma-m), `MultiMeasurementInitiator` (--min-points updates to confirm) on the
unassociated clusters, `UpdateTimeStepsDeleter` (--delete-steps without an update). A track is
written in a frame while its last update is at most --output-coast frames old.

`tune` and `compare` simulate and replay each preset/seed with `rcmot sim` / `rcmot replay`
(cached under --work: <work>/<preset>/<seed>/{rec,out}, the large adc.bin is deleted), run the peer
on out/detections_radar.csv and score the peer, rcmot's radar tracker and rcmot's fusion tracker
with `rcmot eval --max-dist 2 --json`. `tune` evaluates the small GRID below and prints the mean
MOTA of each setting (tuning seeds 1-10 only); `compare` prints the markdown table of
docs/results.md (mean +- 95 % CI, Student t). Results are cached as JSON next to the recordings.
"""
import argparse
import csv
import datetime
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile

# Issue 16's starting point, with min_doppler_mps and output_coast as chosen by `tune --seeds 1-2`
# (docs/results.md; the start was 0.08 and the grid's 3).
DEFAULTS = {
    "max_azimuth_deg": 60.0,
    "min_doppler_mps": 0.03,
    "cluster_m": 3.5,
    "q": 0.5,
    "sigma_m": 0.5,
    "missed_distance": 4.0,
    "min_points": 8,
    "init_delete_steps": 3,
    "delete_steps": 15,
    "output_coast": 8,
    "prior_speed_mps": 3.0,
    "associator": "gnn",
}
# The tuning grid (chosen on seeds 1-10 only): every combination of these values, the rest DEFAULTS.
# With --jpda the best GNN setting is then rerun with JPDA (`associator = "jpda"`).
GRID = {
    "min_doppler_mps": [0.03, 0.08],
    "output_coast": [3, 8],
}
PRESETS = ["controlled-1", "controlled-2", "campus-street", "urban-intersection"]
EPOCH = datetime.datetime(2000, 1, 1)
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
       18: 2.101, 19: 2.093}


# ---------------------------------------------------------------- detections and clustering
def read_detections(path):
    """Radar detections CSV -> list of (frame, t_ns, [(x, y, azimuth_rad, velocity_mps), ...])."""
    frames = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        need = {"frame", "t_ns", "x", "y", "azimuth_rad", "velocity_mps"}
        missing = need - set(reader.fieldnames or [])
        if missing:
            raise SystemExit(f"{path}: missing columns {sorted(missing)} (a radar detections CSV, "
                             "docs/detection.md)")
        for line, r in enumerate(reader, start=2):
            try:
                frame, t_ns = int(r["frame"]), int(r["t_ns"])
                det = (float(r["x"]), float(r["y"]), float(r["azimuth_rad"]), float(r["velocity_mps"]))
            except (TypeError, ValueError) as e:
                raise SystemExit(f"{path} line {line}: {e}")
            if not frames or frames[-1][0] != frame:
                frames.append((frame, t_ns, []))
            frames[-1][2].append(det)
    return frames


def prefilter(dets, p):
    lim = math.radians(p["max_azimuth_deg"])
    return [d for d in dets if abs(d[2]) <= lim and abs(d[3]) > p["min_doppler_mps"]]


def cluster(dets, radius_m):
    """Single-linkage clusters of (x, y) closer than radius_m -> their mean positions."""
    n = len(dets)
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    r2 = radius_m * radius_m
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = dets[i][0] - dets[j][0], dets[i][1] - dets[j][1]
            if dx * dx + dy * dy < r2:
                parent[find(i)] = find(j)
    groups = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(dets[i])
    out = []
    for g in groups.values():
        out.append((sum(d[0] for d in g) / len(g), sum(d[1] for d in g) / len(g)))
    out.sort()
    return out


# ---------------------------------------------------------------- the Stone Soup tracker
class PeerTracker:
    """One Stone Soup multi-target tracker; `step(t_ns, positions)` -> [(id, x, y, vx, vy)]."""

    def __init__(self, p):
        import numpy as np
        from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
        from stonesoup.dataassociator.probability import JPDA
        from stonesoup.deleter.time import UpdateTimeStepsDeleter
        from stonesoup.hypothesiser.distance import DistanceHypothesiser
        from stonesoup.hypothesiser.probability import PDAHypothesiser
        from stonesoup.initiator.simple import MultiMeasurementInitiator
        from stonesoup.measures import Mahalanobis
        from stonesoup.models.measurement.linear import LinearGaussian
        from stonesoup.models.transition.linear import (CombinedLinearGaussianTransitionModel,
                                                        ConstantVelocity)
        from stonesoup.predictor.kalman import KalmanPredictor
        from stonesoup.types.state import GaussianState
        from stonesoup.updater.kalman import KalmanUpdater

        self.np = np
        self.p = p
        class CachedTransition(CombinedLinearGaussianTransitionModel):
            """The same model; F and Q memoised by the time step (radar frames are periodic),
            which halves the run time (block_diag dominated the profile)."""

            def matrix(self, time_interval=None, **kwargs):
                key = ("F", time_interval)
                if key not in _MEMO:
                    _MEMO[key] = super().matrix(time_interval=time_interval, **kwargs)
                return _MEMO[key]

            def covar(self, time_interval=None, **kwargs):
                key = ("Q", time_interval)
                if key not in _MEMO:
                    _MEMO[key] = super().covar(time_interval=time_interval, **kwargs)
                return _MEMO[key]

        _MEMO = {}
        transition = CachedTransition([ConstantVelocity(p["q"]), ConstantVelocity(p["q"])])
        self.measurement_model = LinearGaussian(
            ndim_state=4, mapping=(0, 2), noise_covar=np.diag([p["sigma_m"] ** 2] * 2))
        self.predictor = KalmanPredictor(transition)
        self.updater = KalmanUpdater(self.measurement_model)
        gnn = GNNWith2DAssignment(DistanceHypothesiser(
            self.predictor, self.updater, measure=Mahalanobis(),
            missed_distance=p["missed_distance"]))
        if p["associator"] == "jpda":
            # Clutter density: about one false moving cluster per frame over the ±60° x 40 m wedge.
            self.associator = JPDA(PDAHypothesiser(
                self.predictor, self.updater, clutter_spatial_density=1.0 / 1600.0,
                prob_detect=0.9, prob_gate=0.9999))
        elif p["associator"] == "gnn":
            self.associator = gnn
        else:
            raise SystemExit(f"--associator: expected gnn or jpda, got {p['associator']!r}")
        v2 = p["prior_speed_mps"] ** 2
        prior = GaussianState(np.zeros((4, 1)), np.diag([1.0, v2, 1.0, v2]))
        self.initiator = MultiMeasurementInitiator(
            prior_state=prior, measurement_model=self.measurement_model,
            deleter=UpdateTimeStepsDeleter(p["init_delete_steps"]), data_associator=gnn,
            updater=self.updater, min_points=p["min_points"])
        self.deleter = UpdateTimeStepsDeleter(p["delete_steps"])
        self.tracks = set()
        self.ids = {}
        self.last_update = {}
        self.step_index = 0

    def _detections(self, t, positions):
        from stonesoup.types.detection import Detection
        return {Detection(self.np.array([[x], [y]]), timestamp=t,
                          measurement_model=self.measurement_model) for x, y in positions}

    def _update_gnn(self, t, dets):
        hyps = self.associator.associate(self.tracks, dets, t)
        used = set()
        for track, h in hyps.items():
            if h:
                track.append(self.updater.update(h))
                used.add(h.measurement)
                self.last_update[track] = self.step_index
            else:
                track.append(h.prediction)
        return used

    def _update_jpda(self, t, dets):
        from stonesoup.functions import gm_reduce_single
        from stonesoup.types.array import StateVectors
        from stonesoup.types.update import GaussianStateUpdate
        np = self.np
        hyps = self.associator.associate(self.tracks, dets, t)
        used = set()
        for track, mh in hyps.items():
            real = [h for h in mh if h]
            if not real:
                track.append(mh[0].prediction)
                continue
            states, weights = [], []
            for h in mh:
                states.append(self.updater.update(h) if h else h.prediction)
                weights.append(float(h.probability))
                if h:
                    used.add(h.measurement)
            mean, covar = gm_reduce_single(
                StateVectors([s.state_vector for s in states]),
                np.stack([s.covar for s in states], axis=2), np.asarray(weights))
            track.append(GaussianStateUpdate(mean, covar, mh, t))
            self.last_update[track] = self.step_index
        return used

    def step(self, t_ns, positions):
        t = EPOCH + datetime.timedelta(microseconds=t_ns / 1000.0)
        dets = self._detections(t, positions)
        if self.tracks:
            if self.p["associator"] == "jpda":
                used = self._update_jpda(t, dets)
            else:
                used = self._update_gnn(t, dets)
        else:
            used = set()
        for track in self.deleter.delete_tracks(self.tracks):
            self.tracks.discard(track)
            self.last_update.pop(track, None)
        # Stone Soup returns sets (address order): ids go by position so runs are repeatable.
        born = sorted(self.initiator.initiate(dets - used, t),
                      key=lambda tr: (float(tr.state_vector[0, 0]), float(tr.state_vector[2, 0])))
        for track in born:
            self.tracks.add(track)
            self.ids[track.id] = len(self.ids) + 1
            self.last_update[track] = self.step_index
        out = []
        for track in self.tracks:
            if self.step_index - self.last_update[track] > self.p["output_coast"]:
                continue
            sv = track.state_vector
            out.append((self.ids[track.id], float(sv[0, 0]), float(sv[2, 0]),
                        float(sv[1, 0]), float(sv[3, 0])))
        out.sort()
        self.step_index += 1
        return out


def track_file(det_path, out_path, p):
    frames = read_detections(det_path)
    tracker = PeerTracker(p)
    rows = 0
    with open(out_path, "w") as f:
        f.write("frame,t_ns,id,class,x,y,vx,vy\n")
        for frame, t_ns, dets in frames:
            for tid, x, y, vx, vy in tracker.step(t_ns, cluster(prefilter(dets, p), p["cluster_m"])):
                f.write(f"{frame},{t_ns},{tid},unknown,{x:.4f},{y:.4f},{vx:.4f},{vy:.4f}\n")
                rows += 1
    return len(frames), rows


# ---------------------------------------------------------------- recordings and evaluation
def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return r.stdout


def recording(args, preset, seed):
    """<work>/<preset>/<seed> with rec/gt.csv and out/{detections_radar,tracks_*}.csv (cached)."""
    d = os.path.join(args.work, preset, str(seed))
    rec, out = os.path.join(d, "rec"), os.path.join(d, "out")
    if not os.path.exists(os.path.join(out, "tracks_fusion.csv")):
        print(f"  {preset} seed {seed}: rcmot sim + replay ({args.seconds:g} s)", file=sys.stderr,
              flush=True)
        run([args.rcmot, "sim", "--scenario", preset, "--out", rec, "--seconds",
             str(args.seconds), "--seed", str(seed), "--quiet"])
        run([args.rcmot, "replay", rec, "--out", out, "--quiet"])
        os.remove(os.path.join(rec, "adc.bin"))
    return d


def evaluate(args, gt, tracks):
    return json.loads(run([args.rcmot, "eval", "--gt", gt, "--tracks", tracks, "--max-dist",
                           str(args.max_dist), "--json"]))


def setting_key(p):
    return ",".join(f"{k}={p[k]}" for k in sorted(p))


def peer_eval(args, d, p, keep_tracks=False):
    """Run the peer with settings p on recording d and score it (cached by the settings).

    out/tracks_peer.csv holds the tracks of the last settings run (named in
    out/tracks_peer.settings); keep_tracks reruns the peer when they are not p's."""
    cache_path = os.path.join(d, "peer_eval.json")
    cache = json.load(open(cache_path)) if os.path.exists(cache_path) else {}
    key = setting_key(p)
    tracks = os.path.join(d, "out", "tracks_peer.csv")
    sidecar = os.path.join(d, "out", "tracks_peer.settings")
    have = open(sidecar).read() if os.path.exists(sidecar) else None
    if key not in cache or (keep_tracks and have != key):
        tmp = f"{tracks}.{os.getpid()}.tmp"  # written whole, then renamed: no torn file
        track_file(os.path.join(d, "out", "detections_radar.csv"), tmp, p)
        os.replace(tmp, tracks)
        with open(sidecar, "w") as f:
            f.write(key)
        cache[key] = evaluate(args, os.path.join(d, "rec", "gt.csv"), tracks)
        json.dump(cache, open(cache_path, "w"))
    return cache[key]


def rcmot_eval(args, d, kind):
    path = os.path.join(d, f"eval_{kind}.json")
    if not os.path.exists(path):
        j = evaluate(args, os.path.join(d, "rec", "gt.csv"), os.path.join(d, "out", f"tracks_{kind}.csv"))
        json.dump(j, open(path, "w"))
    return json.load(open(path))


def mean_ci(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return None, None
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, None
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))
    return m, T95.get(len(xs) - 1, 1.96) * sd / math.sqrt(len(xs))


def fmt(xs, pct):
    m, ci = mean_ci(xs)
    if m is None:
        return "–"
    k = 100.0 if pct else 1.0
    s = f"{m * k:.1f}" if pct else f"{m:.3f}"
    if ci is not None:
        s += f" ± {ci * k:.1f}" if pct else f" ± {ci:.3f}"
    return s


def seeds_arg(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def settings_from(args):
    p = dict(DEFAULTS)
    for k in DEFAULTS:
        v = getattr(args, k, None)
        if v is not None:
            p[k] = v
    return p


def cmd_track(args):
    n, rows = track_file(args.detections, args.out, settings_from(args))
    print(f"{n} radar frames -> {rows} track rows -> {args.out}", file=sys.stderr)


def cmd_tune(args):
    recs = [(pr, s, recording(args, pr, s)) for pr in args.presets.split(",") for s in seeds_arg(args.seeds)]
    keys = sorted(GRID)
    results = []
    for values in itertools.product(*(GRID[k] for k in keys)):
        p = dict(settings_from(args))
        p.update(dict(zip(keys, values)))
        per = {}
        for pr, s, d in recs:
            per.setdefault(pr, []).append(peer_eval(args, d, p)["total"]["mota"])
        score = sum(sum(v) / len(v) for v in per.values()) / len(per)
        results.append((score, values, per))
        print(f"{dict(zip(keys, values))}: mean MOTA {score:.4f} "
              + " ".join(f"{k} {sum(v) / len(v):.3f}" for k, v in per.items()), file=sys.stderr,
              flush=True)
    results.sort(key=lambda r: -r[0])
    best = dict(settings_from(args))
    best.update(dict(zip(keys, results[0][1])))
    if args.jpda and best["associator"] == "gnn":
        best["associator"] = "jpda"
        per = {}
        for pr, s, d in recs:
            per.setdefault(pr, []).append(peer_eval(args, d, best)["total"]["mota"])
        score = sum(sum(v) / len(v) for v in per.values()) / len(per)
        print(f"best with jpda: mean MOTA {score:.4f}", file=sys.stderr)
        keys = keys + ["associator"]
        results = [(sc, vals + ("gnn",), pe) for sc, vals, pe in results]
        results.append((score, tuple(best[k] for k in keys), per))
        results.sort(key=lambda r: -r[0])
    print(f"| {' | '.join(keys)} | " + " | ".join(args.presets.split(",")) + " | mean |")
    print("|" + "---|" * (len(keys) + len(per) + 1))
    for score, values, per in results:
        print("| " + " | ".join(str(v) for v in values) + " | "
              + " | ".join(f"{100 * sum(v) / len(v):.1f}" for v in per.values()) + f" | {100 * score:.1f} |")


def cmd_compare(args):
    p = settings_from(args)
    presets = args.presets.split(",")
    seeds = seeds_arg(args.seeds)
    rows = {}
    for pr in presets:
        for s in seeds:
            d = os.path.join(args.work, pr, str(s))
            if args.cached_only and not os.path.exists(os.path.join(d, "out", "tracks_fusion.csv")):
                continue
            print(f"{pr} seed {s}", file=sys.stderr, flush=True)
            d = recording(args, pr, s)
            rows.setdefault((pr, "Stone Soup peer"), []).append(peer_eval(args, d, p, True)["total"])
            rows.setdefault((pr, "rcmot radar"), []).append(rcmot_eval(args, d, "radar")["total"])
            rows.setdefault((pr, "rcmot fusion"), []).append(rcmot_eval(args, d, "fusion")["total"])
    lines = ["| preset | tracker | MOTA % | FPR % | FNR % | MOTP m | HOTA % | IDF1 % | MOTA > peer | seeds |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for pr in presets:
        if (pr, "Stone Soup peer") not in rows:
            continue
        peer = rows[(pr, "Stone Soup peer")]
        for name in ("Stone Soup peer", "rcmot radar", "rcmot fusion"):
            js = rows[(pr, name)]
            wins = "–" if name == "Stone Soup peer" else \
                f"{sum(a['mota'] > b['mota'] for a, b in zip(js, peer))}/{len(js)}"
            lines.append(f"| {pr} | {name} | {fmt([j['mota'] for j in js], True)} | "
                         f"{fmt([j['fpr'] for j in js], True)} | {fmt([j['fnr'] for j in js], True)} | "
                         f"{fmt([j['motp_m'] for j in js], False)} | "
                         f"{fmt([j.get('hota') for j in js], True)} | {fmt([j.get('idf1') for j in js], True)} | "
                         f"{wins} | {len(js)} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.md:
        with open(args.md, "w") as f:
            f.write(text)


# ---------------------------------------------------------------- self-check (no rcmot needed)
def selftest():
    """Two movers and static/moving clutter through `track_file`: two stable ids, clutter dropped."""
    import random
    rng = random.Random(7)
    with tempfile.TemporaryDirectory() as tmp:
        det = os.path.join(tmp, "dets.csv")
        with open(det, "w") as f:
            f.write("frame,t_ns,x,y,azimuth_rad,velocity_mps\n")
            for k in range(150):
                t = k / 30.0
                objs = [(-4.0 + 1.2 * t, 8.0), (3.0, 20.0 - 1.5 * t)]
                rows = [(x + rng.gauss(0, 0.2), y + rng.gauss(0, 0.2), 1.0) for x, y in objs]
                rows.append((-7.5, 14.0, 0.0))  # a static pole: removed by the Doppler filter
                rows.append((20.0, 5.0, 0.5))  # outside ±60°: removed by the azimuth filter
                if rng.random() < 0.2:  # sporadic moving clutter: never confirmed
                    rows.append((rng.uniform(-10, 10), rng.uniform(3, 30), 0.7))
                for x, y, v in rows:
                    f.write(f"{k},{round(t * 1e9)},{x},{y},{math.atan2(x, y)},{v}\n")
        out = os.path.join(tmp, "tracks.csv")
        p = dict(DEFAULTS)
        track_file(det, out, p)
        with open(out, newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows, "no tracks"
        assert list(rows[0].keys()) == ["frame", "t_ns", "id", "class", "x", "y", "vx", "vy"]
        ids = {r["id"] for r in rows}
        assert len(ids) == 2, f"expected 2 track ids, got {sorted(ids)}"
        last = [r for r in rows if r["frame"] == "149"]
        assert len(last) == 2, last
        for r in last:
            near = min(math.hypot(float(r["x"]) - x, float(r["y"]) - y)
                       for x, y in [(-4.0 + 1.2 * 149 / 30, 8.0), (3.0, 20.0 - 1.5 * 149 / 30)])
            assert near < 1.0, f"track {r} is {near:.2f} m from the nearest mover"
        p["associator"] = "jpda"
        track_file(det, out, p)
        with open(out, newline="") as f:
            assert len({r["id"] for r in csv.DictReader(f)}) == 2, "jpda: expected 2 ids"
        c = cluster([(0, 0, 0, 1), (1, 0, 0, 1), (10, 0, 0, 1)], 3.5)
        assert c == [(0.5, 0.0), (10.0, 0.0)], c
    print("selftest ok")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--selftest", action="store_true", help="run the self-check and exit")
    sub = ap.add_subparsers(dest="cmd")

    def settings(sp):
        for k, v in DEFAULTS.items():
            flag = "--" + k.replace("_", "-")
            if isinstance(v, str):
                sp.add_argument(flag, dest=k, default=None, help=f"default {v}")
            else:
                sp.add_argument(flag, dest=k, type=type(v), default=None, help=f"default {v}")

    def common(sp):
        sp.add_argument("--presets", default=",".join(PRESETS))
        sp.add_argument("--seconds", type=float, default=40.0)
        sp.add_argument("--work", default="/tmp/peer/work", help="recordings cache")
        sp.add_argument("--rcmot", default="target/release/rcmot")
        sp.add_argument("--max-dist", type=float, default=2.0)
        settings(sp)

    t = sub.add_parser("track", help="detections CSV -> tracks CSV")
    t.add_argument("detections")
    t.add_argument("--out", required=True)
    settings(t)
    tu = sub.add_parser("tune", help="grid search on tuning seeds (1-10 only)")
    tu.add_argument("--seeds", default="1-5")
    tu.add_argument("--jpda", action="store_true", help="also try JPDA at the best GNN setting")
    common(tu)
    c = sub.add_parser("compare", help="peer vs rcmot radar vs rcmot fusion table")
    c.add_argument("--seeds", default="101-110")
    c.add_argument("--md", help="also write the table to this file")
    c.add_argument("--cached-only", action="store_true",
                   help="only the recordings already under --work (no rcmot sim/replay)")
    common(c)
    args = ap.parse_args()
    if args.selftest:
        selftest()
    elif args.cmd == "track":
        cmd_track(args)
    elif args.cmd == "tune":
        if any(s > 10 for s in seeds_arg(args.seeds)):
            raise SystemExit("tune: only tuning seeds 1-10 (101+ are held out)")
        cmd_tune(args)
    elif args.cmd == "compare":
        cmd_compare(args)
    else:
        ap.print_help()


if __name__ == "__main__":
    main()
