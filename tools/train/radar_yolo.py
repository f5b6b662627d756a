#!/usr/bin/env python3
"""RadarYOLO-lite: trains the range-azimuth detector `radar_detect --backend yolo` runs.

Data (tools/train/radar_dataset.py, all through `rcmot sim` + `rcmot export-dataset`, i.e. the
live radar chain's RA dB maps):
  train = seeds 1000+ (random scenes with every class, and the presets),
  val   = seeds 1-10 of the four evaluation presets (checkpoint and score threshold choice),
  eval  = seeds 101-120 (`radar_yolo_eval.py`, the model card's numbers only).
Model: a ~60 k-parameter CNN on the per-frame min/max-normalised dB map [1, 1, 256, 256]
(rows = range bins, columns = azimuth bins), one head at stride 8 (32 x 32 cells), per cell an
offset of the object centre, a log box size and four class scores; exported to ONNX opset 17 in
the ultralytics YOLOv8 layout [1, 8, 1024] (cx, cy, w, h in input pixels, scores) so rcmot's
decoder reads it unchanged. PyTorch on one CPU thread, seeded.

    cargo build --release -p rcmot
    OMP_NUM_THREADS=1 /work/torchvenv/bin/python tools/train/radar_yolo.py
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import radar_dataset as rd  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
IN = 256
STRIDE = 8
G = IN // STRIDE
NC = len(rd.CLASSES)


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


# ----------------------------------------------------------------------------------------------
# data


def jobs(args):
    """(scenario, seed, seconds, every, tag) per recording, by split."""
    work = Path(args.work)
    train = []
    seed = 1000
    for _ in range(args.random_scenes):
        p = rd.random_scene_toml(seed, work / "scenes" / f"random-{seed}.toml", args.seconds)
        train.append((str(p), seed, args.seconds, args.every, f"random-s{seed}"))
        seed += 1
    seed = 1500
    for preset in rd.TRAIN_PRESETS:
        for _ in range(args.preset_seeds):
            train.append((preset, seed, args.seconds, args.every, f"{preset}-s{seed}"))
            seed += 1
    val = [(p, s, 4.0, 4, f"{p}-s{s}") for p in rd.EVAL_PRESETS for s in range(1, 1 + args.val_seeds)]
    return train, val


def build(args, job_list, split):
    work = Path(args.work) / split
    rcmot = str(ROOT / "target" / "release" / "rcmot")

    def one(j):
        sc, seed, secs, every, tag = j
        return rd.simulate_and_export(rcmot, sc, seed, secs, every, work / tag)

    t0 = time.time()
    with ThreadPoolExecutor(args.jobs) as ex:
        outs = list(ex.map(one, job_list))
    log(f"{split}: {len(outs)} recordings ready in {time.time() - t0:.0f} s")
    maps, labels = [], []
    for o in outs:
        r = rd.load(o)
        for k, f in enumerate(r.frames):
            maps.append(normalise(np.asarray(r.ra_db[k])))
            labels.append(rd.label_boxes(r.gt.get(int(f), []), r.radar))
    radar = rd.load(outs[0]).radar
    return np.stack(maps).astype(np.float16), labels, radar


def normalise(db):
    """Per-frame min/max to [0, 1]: what `RadarYolo::run` does with db_min_db = db_max_db = 0."""
    lo, hi = float(db.min()), float(db.max())
    return ((db - lo) / (hi - lo if hi > lo else 1.0)).clip(0, 1)


def mirror(x, lab, a):
    """Azimuth mirror: bin m <-> A - m (sin theta -> -sin theta), bin 0 maps onto itself."""
    x = np.roll(x[:, ::-1], 1, axis=1)
    lab = lab.copy()
    lab[:, 2] = a - lab[:, 2]
    return x, lab


# ----------------------------------------------------------------------------------------------
# model


def make_model():
    import torch
    from torch import nn

    def cbr(ci, co, s=1, k=3):
        return nn.Sequential(nn.Conv2d(ci, co, k, s, k // 2, bias=False), nn.BatchNorm2d(co), nn.ReLU(inplace=True))

    class RadarYoloLite(nn.Module):
        def __init__(self):
            super().__init__()
            self.s8 = nn.Sequential(cbr(1, 8, 2), cbr(8, 16, 2), cbr(16, 32, 2), cbr(32, 32))  # 1/8
            self.s16 = nn.Sequential(cbr(32, 48, 2), cbr(48, 48))  # 1/16
            self.s32 = nn.Sequential(cbr(48, 64, 2), cbr(64, 64))  # 1/32: azimuth context (main lobe)
            self.lat = cbr(64, 32, k=1)
            self.fuse16 = cbr(48 + 32, 48)
            self.lat16 = cbr(48, 32, k=1)
            self.fuse8 = cbr(32 + 32, 48)
            self.head = nn.Sequential(cbr(48, 48), nn.Conv2d(48, 4 + NC, 1))
            nn.init.constant_(self.head[1].bias[4:], -math.log((1 - 0.01) / 0.01))
            nn.init.zeros_(self.head[1].bias[:4])

        def forward(self, x):
            up = nn.functional.interpolate
            c8 = self.s8(x)
            c16 = self.s16(c8)
            c32 = self.s32(c16)
            p16 = self.fuse16(torch.cat([c16, up(self.lat(c32), scale_factor=2.0, mode="nearest")], 1))
            p8 = self.fuse8(torch.cat([c8, up(self.lat16(p16), scale_factor=2.0, mode="nearest")], 1))
            return self.head(p8).flatten(2)  # [B, 4+NC, G*G]

    return RadarYoloLite()


def grid():
    gy, gx = np.meshgrid(np.arange(G), np.arange(G), indexing="ij")
    return ((gx + 0.5) * STRIDE).ravel().astype(np.float32), ((gy + 0.5) * STRIDE).ravel().astype(np.float32)


def decode(raw, gx, gy):
    """raw [B, 4+NC, N] -> cx, cy, w, h in input px ([B, 4, N]); cx = column + 0.5, cy = row + 0.5."""
    import torch

    cx = gx + raw[:, 0] * STRIDE
    cy = gy + raw[:, 1] * STRIDE
    w = torch.exp(raw[:, 2].clamp(-4, 4)) * STRIDE
    h = torch.exp(raw[:, 3].clamp(-4, 4)) * STRIDE
    return torch.stack([cx, cy, w, h], 1)


class Export:
    """The exported graph: raw head -> [1, 4+NC, N] boxes + sigmoid scores (YOLOv8 layout)."""

    @staticmethod
    def wrap(model):
        import torch

        gx, gy = (torch.from_numpy(a) for a in grid())

        class Wrapped(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.m = model
                self.register_buffer("gx", gx)
                self.register_buffer("gy", gy)

            def forward(self, x):
                raw = self.m(x)
                return torch.cat([decode(raw, self.gx, self.gy), torch.sigmoid(raw[:, 4:])], 1)

        return Wrapped().eval()


# ----------------------------------------------------------------------------------------------
# training


def assign(lab):
    """Targets per cell: class (-1 background), target centre (px), log size; positives are the
    cells whose centre lies within 1.2 cells of the object centre (and always the one holding it)."""
    cls = np.full(G * G, -1, np.int64)
    tgt = np.zeros((G * G, 4), np.float32)
    best = np.full(G * G, np.inf, np.float32)
    gx, gy = grid()
    for c, row, col, hr, hc in lab:
        cx, cy = col + 0.5, row + 0.5
        d = np.hypot((gx - cx) / STRIDE, (gy - cy) / STRIDE)
        pos = (d <= 1.2) | ((np.abs(gx - cx) <= STRIDE / 2) & (np.abs(gy - cy) <= STRIDE / 2))
        take = pos & (d < best)
        cls[take] = int(c)
        tgt[take] = (cx, cy, math.log(2 * hc / STRIDE), math.log(2 * hr / STRIDE))
        best[take] = d[take]
    return cls, tgt


def loss_fn(raw, tc, tt, gx, gy):
    import torch

    logits = raw[:, 4:].transpose(1, 2)  # [B, N, NC]
    pos = tc >= 0
    npos = max(1, int(pos.sum()))
    target = torch.zeros_like(logits)
    target[pos, tc[pos]] = 1.0
    p = torch.sigmoid(logits)
    ce = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    pt = p * target + (1 - p) * (1 - target)
    alpha = 0.25 * target + 0.75 * (1 - target)
    l_cls = (alpha * (1 - pt) ** 2 * ce).sum() / npos
    if pos.any():
        cx = (gx + raw[:, 0] * STRIDE)[pos]
        cy = (gy + raw[:, 1] * STRIDE)[pos]
        l_ctr = (torch.abs(cx - tt[..., 0][pos]) + torch.abs(cy - tt[..., 1][pos])).mean() / STRIDE
        l_size = (torch.abs(raw[:, 2][pos] - tt[..., 2][pos]) + torch.abs(raw[:, 3][pos] - tt[..., 3][pos])).mean()
    else:
        l_ctr = l_size = raw.sum() * 0
    return l_cls + 4.0 * l_ctr + 0.5 * l_size, (l_cls.item(), l_ctr.item(), l_size.item())


def train(args, maps, labels, radar, val):
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    model = make_model()
    log(f"model: {sum(p.numel() for p in model.parameters())} parameters, {len(maps)} training maps")
    gx, gy = (torch.from_numpy(a) for a in grid())
    n = len(maps)
    spe = n // args.batch
    total = spe * args.epochs
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=5e-4)
    warm = max(1, min(200, total // 10))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: min(1.0, (k + 1) / warm) * (0.03 + 0.97 * 0.5 * (1 + math.cos(math.pi * min(k, total) / total))))
    a = radar["azimuth_bins"]
    t0 = time.time()
    step = 0
    best = (-1.0, None, None)
    deadline = t0 + args.max_minutes * 60
    for ep in range(args.epochs):
        model.train()
        order = rng.permutation(n)
        sums = np.zeros(4)
        for bi in range(spe):
            xs, tcs, tts = [], [], []
            for i in order[bi * args.batch:(bi + 1) * args.batch]:
                x, lab = maps[i].astype(np.float32), labels[i]
                if rng.random() < 0.5:
                    x, lab = mirror(x, lab, a)
                # Gain and noise-floor jitter in the normalised map (a different radar or scene).
                g = rng.uniform(0.85, 1.15)
                x = np.clip((x - 0.5) * g + 0.5 + rng.uniform(-0.05, 0.05), 0, 1)
                xs.append(x)
                c, t = assign(lab)
                tcs.append(c)
                tts.append(t)
            x = torch.from_numpy(np.stack(xs)[:, None])
            raw = model(x)
            loss, parts = loss_fn(raw, torch.from_numpy(np.stack(tcs)), torch.from_numpy(np.stack(tts)), gx, gy)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            step += 1
            sums += (loss.item(), *parts)
            if step % 50 == 0:
                el = time.time() - t0
                m = sums / (bi + 1)
                log(f"epoch {ep + 1}/{args.epochs} step {step}/{total} loss {m[0]:.3f} (cls {m[1]:.3f} ctr {m[2]:.3f} "
                    f"size {m[3]:.3f}) {el / 60:.1f} min, eta {el / step * (total - step) / 60:.1f} min")
        res = evaluate_maps(model, val, radar)
        log(f"epoch {ep + 1}: val (seeds 1-10) best F1 {res['f1']:.3f} at {res['threshold']:.2f} "
            f"(P {res['precision']:.3f} R {res['recall']:.3f}, class acc {res['class_acc']:.3f})")
        if res["f1"] > best[0]:
            best = (res["f1"], {k: v.clone() for k, v in model.state_dict().items()}, res)
        if time.time() > deadline:
            log("time budget reached: stopping")
            break
    model.load_state_dict(best[1])
    return model.eval(), best[2]


# ----------------------------------------------------------------------------------------------
# validation in Python (checkpoint and threshold choice; the reported numbers come from the Rust
# pipeline through radar_yolo_eval.py)


def nms_centres(boxes, scores, cls, iou=0.45):
    keep = []
    order = np.argsort(-scores)
    x0, y0 = boxes[:, 0] - boxes[:, 2] / 2, boxes[:, 1] - boxes[:, 3] / 2
    x1, y1 = boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3] / 2
    area = boxes[:, 2] * boxes[:, 3]
    while len(order):
        i = order[0]
        keep.append(i)
        r = order[1:]
        iw = np.clip(np.minimum(x1[i], x1[r]) - np.maximum(x0[i], x0[r]), 0, None)
        ih = np.clip(np.minimum(y1[i], y1[r]) - np.maximum(y0[i], y0[r]), 0, None)
        inter = iw * ih
        o = inter / (area[i] + area[r] - inter + 1e-9)
        order = r[(o <= iou) | (cls[r] != cls[i])]
    return keep


def predict(model, maps, min_score=0.05):
    import torch

    wrapped = Export.wrap(model)
    out = []
    with torch.no_grad():
        for k in range(0, len(maps), 32):
            y = wrapped(torch.from_numpy(maps[k:k + 32].astype(np.float32)[:, None])).numpy()
            for o in y:
                sc = o[4:].max(0)
                cl = o[4:].argmax(0)
                m = sc >= min_score
                b, s, c = o[:4, m].T, sc[m], cl[m]
                keep = nms_centres(b, s, c)
                out.append([(b[i, 0] - 0.5, b[i, 1] - 0.5, c[i], s[i]) for i in keep])
    return out


def to_xy(col, row, radar):
    a = radar["azimuth_bins"]
    s = float(np.clip(2 * (col - a / 2) / a, -1, 1))
    r = max(row, 0) * radar["range_resolution_m"]
    return r * s, r * math.sqrt(max(0.0, 1 - s * s))


def evaluate_maps(model, val, radar, gate=1.5):
    maps, gts = val
    preds = predict(model, maps)
    best = None
    for th in np.arange(0.1, 0.91, 0.05):
        tp = fp = fn = ok = 0
        for p, g in zip(preds, gts):
            dets = [(*to_xy(c, r, radar), k) for c, r, k, s in p if s >= th]
            m = rd.greedy_match([(x, y) for _, x, y, _ in g], [(x, y) for x, y, _ in dets], gate)
            tp += len(m)
            fp += len(dets) - len(m)
            fn += len(g) - len(m)
            ok += sum(1 for gi, di, _ in m if g[gi][0] == dets[di][2])
        pr, rc = tp / max(1, tp + fp), tp / max(1, tp + fn)
        f1 = 2 * pr * rc / max(1e-9, pr + rc)
        if best is None or f1 > best["f1"]:
            best = dict(f1=f1, precision=pr, recall=rc, threshold=float(th), class_acc=ok / max(1, tp))
    return best


# ----------------------------------------------------------------------------------------------
# export


def export(model, path, meta):
    import onnx
    import torch

    wrapped = Export.wrap(model)
    x = torch.zeros(1, 1, IN, IN)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(wrapped, x, str(path), input_names=["images"], output_names=["output0"], opset_version=17,
                      dynamo=False)
    m = onnx.load(str(path))
    names = "{" + ", ".join(f"{i}: '{n}'" for i, n in enumerate(rd.CLASSES)) + "}"
    for k, v in {"names": names, "imgsz": f"[{IN}, {IN}]", "stride": str(STRIDE), "task": "detect",
                 "description": "RadarYOLO-lite (rcmot): RA dB map, per-frame min/max normalised",
                 "training": json.dumps(meta)}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, str(path))
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/rcmot-radar-yolo")
    ap.add_argument("--out", default=str(ROOT / "models" / "radar_yolo.onnx"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--random-scenes", type=int, default=64)
    ap.add_argument("--preset-seeds", type=int, default=4)
    ap.add_argument("--val-seeds", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--max-minutes", type=float, default=40.0)
    ap.add_argument("--data-only", action="store_true")
    ap.add_argument("--quick", action="store_true", help="smoke test: 2 scenes, 1 epoch")
    args = ap.parse_args()
    if args.quick:
        args.random_scenes, args.preset_seeds, args.val_seeds, args.epochs, args.seconds = 2, 0, 1, 1, 2.0
    t0 = time.time()
    tr_jobs, va_jobs = jobs(args)
    maps, labels, radar = build(args, tr_jobs, "train")
    vmaps, vlabels, _ = build(args, va_jobs, "val")
    vgts = []
    for lab in vlabels:
        vgts.append([(int(c), *to_xy(col, row, radar), 0) for c, row, col, _, _ in lab])
    counts = np.bincount(np.concatenate([l[:, 0].astype(int) for l in labels]), minlength=NC)
    log(f"train objects per class {dict(zip(rd.CLASSES, counts.tolist()))}; {len(vmaps)} val maps")
    if args.data_only:
        return
    model, res = train(args, maps, labels, radar, (vmaps, vgts))
    meta = dict(seed=args.seed, train_seeds=f"1000-{999 + args.random_scenes} random scenes, "
                f"1500-{1499 + args.preset_seeds * len(rd.TRAIN_PRESETS)} presets",
                val_seeds=f"1-{args.val_seeds}", train_maps=len(maps), val=res,
                minutes=round((time.time() - t0) / 60, 1))
    export(model, Path(args.out), meta)
    Path(args.out).with_suffix(".train.json").write_text(json.dumps(meta, indent=2) + "\n")
    log(f"done in {(time.time() - t0) / 60:.1f} min; val {res}")


if __name__ == "__main__":
    main()
