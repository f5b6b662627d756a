#!/usr/bin/env python3
"""Trains the learned Common Feature Discriminator (the paper's CFD) and exports its three parts.

    OMP_NUM_THREADS=2 /work/venv-train/bin/python tools/train/cfd.py [--work /tmp/rcmot-cfd]

The CFD decides whether a radar detection and a camera detection are the same object. As in the
paper it has a radar branch on the RAD crop (3-D convolutions over the real and imaginary parts,
the whole Doppler axis kept), an image branch on the image crop, 128-d each, concatenated into a
binary head. rcmot runs the three parts where their data lives (tools/train/README.md):

    models/cfd_radar.onnx  radar_detect   rad_crop [N,2,8,8,64], radar_geometry [N,5] -> embedding [N,128]
    models/cfd_image.onnx  camera_detect  image_crop [N,3,32,32], box_geometry [N,4]  -> embedding [N,128]
    models/cfd_head.onnx   calibrate, track  radar_feature [N,128], camera_feature [N,128] -> score [N,1]

Data (seeds never used for evaluation): `rcmot sim` + `rcmot export-cfd`, which cuts the crops
with the same functions the live processes use, from the live radar chain (CFAR detections) and
the pixel camera (rendered frames, the shipped camera detector); labels from the simulator's
truth (a radar detection within 1.5 m of an object is that object; a camera box is the object
whose true box it overlaps).

- train: seeds 1000-1079, random scenes (3-9 objects of every class, random clutter), and seeds
  1200-1247, the presets campus-street, controlled-1/2/3, urban-intersection, decalibration with
  the camera pose jittered (height +-0.35 m, pitch +-2.5 deg, yaw +-6 deg, roll +-1.5 deg), 10 s
  each, every 8th camera frame;
- val: seeds 1-5 of campus-street, controlled-1, urban-intersection, decalibration: picks the
  epoch (best pair F1 at the 0.8 threshold). The held-out comparison with the built-in CFD
  (seeds 101+) is `rcmot cfd-eval` (docs/calibration.md), never run here.

Pairs: every camera box with its true object against every radar detection of that object
(positives), the two other objects' detections nearest in range (hard negatives: another
object, often the same class at a similar range), and two random other detections (clutter,
ghosts); a false camera box against two random detections. Everything random comes from
--seed.
"""

import argparse
import json
import os
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from radar_dataset import random_scene_toml  # noqa: E402

PRESETS = ["campus-street", "controlled-1", "controlled-2", "controlled-3", "urban-intersection", "decalibration"]
VAL_PRESETS = ["campus-street", "controlled-1", "urban-intersection", "decalibration"]


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stderr[-2000:]}")


def pose_variant(preset, rng, out):
    """The preset with its camera pose jittered (same name: same ground layout)."""
    text = (REPO / "scenarios" / f"{preset}.toml").read_text()
    cam = tomllib.loads(text).get("camera", {})
    base = {"height_m": 1.635, "pitch_deg": -5.0, "yaw_deg": 0.0, "roll_deg": 0.0}
    jitter = {"height_m": 0.35, "pitch_deg": 2.5, "yaw_deg": 6.0, "roll_deg": 1.5}
    lines = [f"{k} = {v + rng.uniform(-jitter[k], jitter[k]):.4f}" for k, v in base.items() if k not in cam]
    if "[camera]\n" in text:
        text = text.replace("[camera]\n", "[camera]\n" + "\n".join(lines) + "\n", 1)
    else:
        text += "\n[camera]\n" + "\n".join(lines) + "\n"
    out.write_text(text)
    return str(out)


def export_one(rcmot, scenario, seed, seconds, every, out: Path):
    """sim + export-cfd into out/data.npz (cached), radar crops as float16."""
    npz = out / "data.npz"
    if npz.exists():
        return npz
    out.mkdir(parents=True, exist_ok=True)
    rec, ds = out / "rec", out / "ds"
    run([rcmot, "sim", "--scenario", scenario, "--seed", str(seed), "--seconds", str(seconds), "--out", str(rec), "--quiet"])
    run([rcmot, "export-cfd", "--recording", str(rec), "--out", str(ds), "--every", str(every),
         "--camera-model", str(REPO / "models" / "camera_detector.onnx")])
    arrays = {n: np.load(ds / f"{n}.npy") for n in
              ["radar_crop", "radar_geometry", "radar_meta", "image_crop", "box_geometry", "camera_meta"]}
    arrays["radar_crop"] = arrays["radar_crop"].astype(np.float16)
    np.savez(npz, **arrays)
    for p in list(ds.iterdir()) + list(rec.iterdir()):
        p.unlink()
    ds.rmdir()
    rec.rmdir()
    return npz


def make_jobs(args, rng, work):
    train, val = [], []
    (work / "scenes").mkdir(parents=True, exist_ok=True)
    for seed in range(1000, 1000 + args.random_scenes):
        sc = random_scene_toml(seed, work / "scenes" / f"random-{seed}.toml", args.seconds)
        train.append((str(sc), seed, f"random-{seed}"))
    seed = 1200
    for preset in PRESETS:
        for _ in range(args.preset_seeds):
            sc = pose_variant(preset, rng, work / "scenes" / f"{preset}-pose-{seed}.toml")
            train.append((sc, seed, f"{preset}-pose-{seed}"))
            seed += 1
    for preset in VAL_PRESETS:
        for s in range(1, 1 + args.val_seeds):
            val.append((preset, s, f"val-{preset}-{s}"))
    return train, val


def load_all(rcmot, jobs, args, work):
    t0 = time.time()
    done = [0]

    def one(job):
        sc, seed, tag = job
        p = export_one(rcmot, sc, seed, args.seconds, args.every, work / "data" / tag)
        done[0] += 1
        if done[0] % 10 == 0:
            el = time.time() - t0
            log(f"  {done[0]}/{len(jobs)} recordings, {el:.0f} s, ETA {el / done[0] * (len(jobs) - done[0]):.0f} s")
        return p

    with ThreadPoolExecutor(args.jobs) as ex:
        paths = list(ex.map(one, jobs))
    return [dict(np.load(p)) for p in paths]


def build_pairs(recs, rng, hard=2, rand=2):
    """(radar row, camera row, label) triples over all recordings (rows into concatenated arrays)."""
    pr, pc, lab = [], [], []
    r_off = c_off = 0
    for d in recs:
        rm, cm = d["radar_meta"], d["camera_meta"]
        by_pair_r = {}
        for i, p in enumerate(rm[:, 0].astype(int)):
            by_pair_r.setdefault(p, []).append(i)
        for ci, row in enumerate(cm):
            rs = by_pair_r.get(int(row[0]), [])
            if not rs:
                continue
            rs = np.array(rs)
            cid = row[1]
            if cid >= 0:
                pos = rs[rm[rs, 1] == cid][:3]
                others = rs[(rm[rs, 1] >= 0) & (rm[rs, 1] != cid)]
                # Hard negatives: other objects nearest in range to the true object's detection.
                if len(pos) and len(others):
                    r0 = np.hypot(rm[pos[0], 3], rm[pos[0], 4])
                    rr = np.hypot(rm[others, 3], rm[others, 4])
                    others = others[np.argsort(np.abs(rr - r0))]
                neg = list(others[:hard])
                rest = rs[rm[rs, 1] != cid]
                if len(rest):
                    neg += list(rng.choice(rest, size=min(rand, len(rest)), replace=False))
                for j in pos:
                    pr.append(r_off + j), pc.append(c_off + ci), lab.append(1.0)
            else:
                neg = list(rng.choice(rs, size=min(rand, len(rs)), replace=False))
            for j in set(int(x) for x in neg):
                pr.append(r_off + j), pc.append(c_off + ci), lab.append(0.0)
        r_off += len(rm)
        c_off += len(cm)
    return np.array(pr), np.array(pc), np.array(lab, dtype=np.float32)


def concat(recs, key):
    return np.concatenate([d[key] for d in recs])


def make_model(doppler):
    import torch
    from torch import nn

    class Compress(nn.Module):
        """sign(x)·|x|^¼: the RAD crop's dynamic range (peak vs sidelobes) squeezed inside the model."""

        def forward(self, x):
            return torch.sign(x) * (torch.abs(x) + 1e-12) ** 0.25

    def c3(ci, co, s):
        return nn.Sequential(nn.Conv3d(ci, co, 3, stride=s, padding=1, bias=False), nn.BatchNorm3d(co), nn.ReLU())

    def c2(ci, co, s):
        return nn.Sequential(nn.Conv2d(ci, co, 3, stride=s, padding=1, bias=False), nn.BatchNorm2d(co), nn.ReLU())

    class RadarBranch(nn.Module):
        def __init__(self):
            super().__init__()
            self.pre = Compress()
            # [2, 8 range, 8 azimuth, D Doppler]: the Doppler axis is kept whole and reduced by the strides.
            self.conv = nn.Sequential(c3(2, 8, (1, 1, 4)), c3(8, 32, (2, 2, 2)), c3(32, 64, (2, 2, 2)),
                                      nn.AdaptiveAvgPool3d(1), nn.Flatten())
            self.geo = nn.Sequential(nn.Linear(5, 32), nn.ReLU())
            self.out = nn.Linear(96, 128)

        def forward(self, rad_crop, radar_geometry):
            return self.out(torch.cat([self.conv(self.pre(rad_crop)), self.geo(radar_geometry)], 1))

    class ImageBranch(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Sequential(c2(3, 16, 2), c2(16, 32, 2), c2(32, 64, 2), nn.AdaptiveAvgPool2d(1), nn.Flatten())
            self.geo = nn.Sequential(nn.Linear(4, 32), nn.ReLU())
            self.out = nn.Linear(96, 128)

        def forward(self, image_crop, box_geometry):
            return self.out(torch.cat([self.conv(image_crop), self.geo(box_geometry)], 1))

    class Head(nn.Module):
        def __init__(self):
            super().__init__()
            self.mlp = nn.Sequential(nn.Linear(256, 128), nn.ReLU(), nn.Linear(128, 64), nn.ReLU(), nn.Linear(64, 1))

        def logits(self, radar_feature, camera_feature):
            return self.mlp(torch.cat([radar_feature, camera_feature], 1))

        def forward(self, radar_feature, camera_feature):
            return torch.sigmoid(self.logits(radar_feature, camera_feature))

    return RadarBranch(), ImageBranch(), Head()


def tensors(recs):
    import torch

    return {
        "rc": torch.from_numpy(concat(recs, "radar_crop")),  # f16, converted per batch
        "rg": torch.from_numpy(concat(recs, "radar_geometry")),
        "ic": torch.from_numpy(concat(recs, "image_crop")),  # u8
        "bg": torch.from_numpy(concat(recs, "box_geometry")),
    }


def forward(models, t, ri, ci):
    import torch

    rb, ib, head = models
    r = rb(t["rc"][ri].float(), t["rg"][ri])
    c = ib(t["ic"][ci].float() / 255.0, t["bg"][ci])
    return head.logits(r, c).squeeze(1)


def evaluate(models, t, pairs, thr=0.8, bs=1024):
    import torch

    for m in models:
        m.eval()
    pr, pc, lab = pairs
    scores = []
    with torch.no_grad():
        for k in range(0, len(lab), bs):
            ri, ci = torch.from_numpy(pr[k:k + bs]), torch.from_numpy(pc[k:k + bs])
            scores.append(torch.sigmoid(forward(models, t, ri, ci)).numpy())
    s = np.concatenate(scores)
    pred = s >= thr
    tp = float((pred & (lab > 0.5)).sum())
    prec = tp / max(pred.sum(), 1)
    rec = tp / max((lab > 0.5).sum(), 1)
    f1 = 2 * prec * rec / max(prec + rec, 1e-9)
    return {"precision": prec, "recall": rec, "f1": f1, "pairs": int(len(lab)), "positives": int((lab > 0.5).sum())}


def export(models, doppler, out_dir: Path, summary):
    import onnx
    import torch

    rb, ib, head = models
    for m in models:
        m.eval()
    n = 3
    specs = [
        (rb, (torch.zeros(n, 2, 8, 8, doppler), torch.zeros(n, 5)), ["rad_crop", "radar_geometry"], "cfd_radar.onnx"),
        (ib, (torch.zeros(n, 3, 32, 32), torch.zeros(n, 4)), ["image_crop", "box_geometry"], "cfd_image.onnx"),
    ]
    for model, args, names, file in specs:
        path = out_dir / file
        torch.onnx.export(model, args, str(path), input_names=names, output_names=["embedding"], opset_version=17,
                          dynamic_axes={**{k: {0: "n"} for k in names}, "embedding": {0: "n"}}, dynamo=False)
        add_meta(path, summary)
    path = out_dir / "cfd_head.onnx"
    torch.onnx.export(head, (torch.zeros(n, 128), torch.zeros(n, 128)), str(path),
                      input_names=["radar_feature", "camera_feature"], output_names=["score"], opset_version=17,
                      dynamic_axes={"radar_feature": {0: "n"}, "camera_feature": {0: "n"}, "score": {0: "n"}},
                      dynamo=False)
    add_meta(path, summary)
    for f in ["cfd_radar.onnx", "cfd_image.onnx", "cfd_head.onnx"]:
        onnx.checker.check_model(str(out_dir / f))


def add_meta(path, summary):
    import onnx

    m = onnx.load(str(path))
    for k, v in {"producer": "rcmot tools/train/cfd.py", "training": json.dumps(summary)}.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(m, str(path))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/rcmot-cfd"))
    ap.add_argument("--rcmot", default=str(REPO / "target" / "release" / "rcmot"))
    ap.add_argument("--out", type=Path, default=REPO / "models")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--random-scenes", type=int, default=80)
    ap.add_argument("--preset-seeds", type=int, default=8, help="pose-variant seeds per preset")
    ap.add_argument("--val-seeds", type=int, default=5, help="validation seeds per preset (1..N)")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--every", type=int, default=8)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--jobs", type=int, default=2, help="recordings exported in parallel")
    args = ap.parse_args()

    import torch

    torch.manual_seed(args.seed)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
    rng = np.random.default_rng(args.seed)
    t_start = time.time()
    args.work.mkdir(parents=True, exist_ok=True)
    train_jobs, val_jobs = make_jobs(args, rng, args.work)
    log(f"data: {len(train_jobs)} training and {len(val_jobs)} validation recordings")
    train = load_all(args.rcmot, train_jobs, args, args.work)
    val = load_all(args.rcmot, val_jobs, args, args.work)
    t_data = time.time() - t_start
    doppler = train[0]["radar_crop"].shape[-1]
    tr_pairs = build_pairs(train, rng)
    va_pairs = build_pairs(val, np.random.default_rng(1))
    log(f"train: {len(tr_pairs[2])} pairs ({int(tr_pairs[2].sum())} positive); val: {len(va_pairs[2])} "
        f"({int(va_pairs[2].sum())} positive); data {t_data:.0f} s")
    tt, tv = tensors(train), tensors(val)
    models = make_model(doppler)
    params = [p for m in models for p in m.parameters()]
    log(f"model: {sum(p.numel() for p in params)} parameters")
    opt = torch.optim.AdamW(params, lr=2e-3, weight_decay=1e-4)
    steps = args.epochs * ((len(tr_pairs[2]) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps, pct_start=0.1)
    lossf = torch.nn.BCEWithLogitsLoss()
    best, best_state, history = -1.0, None, []
    gen = torch.Generator().manual_seed(args.seed)
    t_train = time.time()
    for ep in range(args.epochs):
        for m in models:
            m.train()
        perm = torch.randperm(len(tr_pairs[2]), generator=gen).numpy()
        tot, nb = 0.0, 0
        for k in range(0, len(perm), args.batch):
            idx = perm[k:k + args.batch]
            ri, ci = torch.from_numpy(tr_pairs[0][idx]), torch.from_numpy(tr_pairs[1][idx])
            y = torch.from_numpy(tr_pairs[2][idx])
            loss = lossf(forward(models, tt, ri, ci), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += loss.item()
            nb += 1
        m_val = evaluate(models, tv, va_pairs)
        history.append({"epoch": ep + 1, "loss": tot / max(nb, 1), **m_val})
        el = time.time() - t_train
        log(f"epoch {ep + 1}/{args.epochs}: loss {tot / max(nb, 1):.4f}, val P {m_val['precision']:.3f} "
            f"R {m_val['recall']:.3f} F1 {m_val['f1']:.3f}; {el:.0f} s, ETA {el / (ep + 1) * (args.epochs - ep - 1):.0f} s")
        if m_val["f1"] > best:
            best = m_val["f1"]
            best_state = [{k: v.clone() for k, v in m.state_dict().items()} for m in models]
    for m, s in zip(models, best_state):
        m.load_state_dict(s)
    val_best = max(history, key=lambda h: h["f1"])
    summary = {
        "seed": args.seed,
        "train": f"seeds 1000-{999 + args.random_scenes} random scenes, 1200-{1199 + args.preset_seeds * len(PRESETS)} "
                 f"pose variants of {', '.join(PRESETS)}; {args.seconds:.0f} s each, every {args.every}th camera frame",
        "val": f"seeds 1-{args.val_seeds} of {', '.join(VAL_PRESETS)}",
        "train_pairs": int(len(tr_pairs[2])),
        "train_positives": int(tr_pairs[2].sum()),
        "val_best": val_best,
        "parameters": {"radar": sum(p.numel() for p in models[0].parameters()),
                       "image": sum(p.numel() for p in models[1].parameters()),
                       "head": sum(p.numel() for p in models[2].parameters())},
        "minutes": {"data": round(t_data / 60, 1), "train": round((time.time() - t_train) / 60, 1)},
        "torch": torch.__version__,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    export(models, doppler, args.out, summary)
    (args.out / "cfd.train.json").write_text(json.dumps({**summary, "history": history}, indent=2) + "\n")
    log(f"exported to {args.out}: val F1 {val_best['f1']:.3f} (epoch {val_best['epoch']}); "
        f"{(time.time() - t_start) / 60:.1f} min in all")


if __name__ == "__main__":
    main()
