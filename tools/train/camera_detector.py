#!/usr/bin/env python3
"""Trains rcmot's shipped camera detector on the simulator's rendered frames and exports
`models/camera_detector.onnx` (see tools/train/README.md and models/camera_detector.md).

Stages (each reuses what the previous run cached under --work):

1. data   `target/release/rcmot render-camera` renders frames and their labels (camera_gt.csv:
          the boxes of what was drawn) of several scenario presets, seeds and weathers:
          train = seeds 1000+ (presets and camera-pose variants of them), val = seeds 1-10
          (checkpoint and threshold choice), eval = seeds 101-120 (model-card numbers only).
2. train  a small anchor-free single-stage CNN (three levels, strides 8/16/32, YOLOX-style box
          parametrisation, focal + GIoU loss) on CPU with one thread, seeded.
3. export ONNX, opset 17: input `images` [1,3,256,320] (RGB in [0,1], letterboxed with pad 114,
          exactly what rcmot's Letterboxer writes: a 640x480 frame becomes 320x240 + 8 rows of
          padding above and below), output `output0` [1, 4+C, N] in the ultralytics YOLOv8
          layout (cx, cy, w, h in input pixels, sigmoid class scores), `names` metadata.
4. eval   the exported model through ONNX Runtime (same letterbox, decode and per-class NMS as
          rcmot_onnx) on the held-out seeds: AP50 and recall per class for boxes >= 24 px tall.

Run (about 28 min on the shared 2-core dev VM; never run by CI):

    cargo build --release -p rcmot
    python3 -m venv /work/venv-train && /work/venv-train/bin/pip install torch numpy onnx onnxruntime pillow
    OMP_NUM_THREADS=1 /work/venv-train/bin/python tools/train/camera_detector.py

Everything random (frame choice, pose variants, weights, augmentation, batch order) comes from
--seed, with one torch thread and deterministic algorithms (two --quick runs gave identical files).
"""

import argparse
import csv
import json
import math
import os
import random
import shutil
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CLASSES = ["person", "bicycle", "car", "truck"]  # what the renderer draws (rcmot ObjectClass names)
IMG_W, IMG_H = 640, 480  # the scenarios' camera
IN_W, IN_H = 320, 256  # model input; 640x480 letterboxes to scale 0.5, pad_y 8
SCALE, PAD_Y = 0.5, 8
STRIDES = (8, 16, 32)
MIN_H_PX = 24.0  # evaluated boxes: at least this tall in the 640x480 frame
MIN_VISIBLE = 0.5  # and at least this fraction visible; smaller/occluded objects are ignored
TRAIN_MIN_VISIBLE = 0.3  # training positives; less visible objects are ignore regions

TRAIN_PRESETS = ["campus-street", "controlled-1", "controlled-2", "controlled-3", "urban-intersection", "decalibration"]
EVAL_PRESETS = ["campus-street", "controlled-1", "controlled-2", "urban-intersection"]


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


# ----------------------------------------------------------------------------------------------
# data


def variant_toml(preset, rng, out):
    """A camera-pose variant of `preset` (same name, so the same ground layout): height, pitch,
    yaw and roll jittered around the preset's camera. Returns the TOML path."""
    text = (REPO / "scenarios" / f"{preset}.toml").read_text()
    cam = tomllib.loads(text).get("camera", {})
    base = {"height_m": 1.635, "pitch_deg": -5.0, "yaw_deg": 0.0, "roll_deg": 0.0}
    jitter = {"height_m": 0.35, "pitch_deg": 2.5, "yaw_deg": 6.0, "roll_deg": 1.5}
    lines = []
    for k, v in base.items():
        if k in cam:
            continue
        lines.append(f"{k} = {v + rng.uniform(-jitter[k], jitter[k]):.4f}")
    if "[camera]\n" in text:
        text = text.replace("[camera]\n", "[camera]\n" + "\n".join(lines) + "\n", 1)
    else:
        text += "\n[camera]\n" + "\n".join(lines) + "\n"
    out.write_text(text)
    return str(out)


def render_frame(rcmot, scenario, seed, weather, frame, out_dir):
    """Renders one frame; returns (rgb uint8 HxWx3, labels [(cls, u0, v0, u1, v1, visible)])."""
    from PIL import Image

    png = out_dir / "camera" / f"{frame:06d}.png"
    gt = out_dir / "camera_gt.csv"
    if not png.exists():
        cmd = [rcmot, "render-camera", "--scenario", scenario, "--seed", str(seed), "--weather", weather,
               "--frames", f"{frame}..{frame + 1}", "--out", str(out_dir)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    if not png.exists():  # camera outage frame
        return None
    rgb = np.asarray(Image.open(png).convert("RGB"))
    labels = []
    with open(gt) as f:
        for row in csv.DictReader(f):
            if row["class"] not in CLASSES:
                continue
            labels.append((CLASSES.index(row["class"]), float(row["u0"]), float(row["v0"]), float(row["u1"]),
                           float(row["v1"]), float(row["visible"])))
    return rgb, labels


def letterbox_u8(rgb):
    """rcmot's bilinear letterbox of a 640x480 frame into 320x256 (the 2x2 mean, pad 114)."""
    assert rgb.shape == (IMG_H, IMG_W, 3), rgb.shape
    half = rgb.reshape(IMG_H // 2, 2, IMG_W // 2, 2, 3).astype(np.float32).mean(axis=(1, 3))
    out = np.full((IN_H, IN_W, 3), 114.0, np.float32)
    out[PAD_Y:PAD_Y + IMG_H // 2] = half
    return out  # float 0..255


def build_split(name, jobs, rcmot, work, workers):
    """Renders `jobs` [(scenario, seed, weather, frames, tag)] into work/<name>.npz (cached)."""
    cache = work / f"{name}.npz"
    if cache.exists():
        d = np.load(cache, allow_pickle=True)
        log(f"{name}: {len(d['images'])} frames from cache {cache}")
        return d["images"], list(d["labels"]), list(d["meta"])
    tasks = [(sc, seed, w, k, tag) for sc, seed, w, frames, tag in jobs for k in frames]
    t0 = time.time()

    def one(t):
        sc, seed, w, k, tag = t
        d = work / "render" / name / f"{tag}-s{seed}-{w}" / f"{k:06d}"
        r = render_frame(rcmot, sc, seed, w, k, d)
        if r is None:
            return None
        rgb, labels = r
        img = np.clip(np.rint(letterbox_u8(rgb)), 0, 255).astype(np.uint8)
        shutil.rmtree(d, ignore_errors=True)
        return img, np.array(labels, np.float32).reshape(-1, 6), f"{tag} seed {seed} {w} frame {k}"

    images, labels, meta = [], [], []
    with ThreadPoolExecutor(workers) as ex:
        for i, r in enumerate(ex.map(one, tasks)):
            if r is not None:
                images.append(r[0])
                labels.append(r[1])
                meta.append(r[2])
            if (i + 1) % 200 == 0:
                log(f"{name}: rendered {i + 1}/{len(tasks)} ({time.time() - t0:.0f} s)")
    images = np.stack(images)
    lab = np.empty(len(labels), object)
    lab[:] = labels
    np.savez(cache, images=images, labels=lab, meta=np.array(meta, object))
    log(f"{name}: {len(images)} frames, {sum(len(x) for x in labels)} labels in {time.time() - t0:.0f} s")
    return images, labels, meta


def jobs_train(args, rng, work):
    """Seeds 1000+: every preset, half the seeds a camera-pose variant, weathers mixed."""
    jobs = []
    seed = 1000
    (work / "variants").mkdir(parents=True, exist_ok=True)
    for preset in TRAIN_PRESETS:
        for j in range(args.train_seeds):
            w = rng.choices(["clear", "rain", "night"], weights=[0.45, 0.3, 0.25])[0]
            sc = preset
            tag = preset
            if j % 2 == 1:
                sc = variant_toml(preset, rng, work / "variants" / f"{preset}-s{seed}.toml")
                tag = f"{preset}-pose"
            frames = sorted(rng.sample(range(0, 900), args.train_frames))
            jobs.append((sc, seed, w, frames, tag))
            seed += 1
    return jobs


def jobs_eval(seeds, frames_per_seed, weather_fn):
    jobs = []
    for preset in EVAL_PRESETS:
        for s in seeds:
            # Frames spread over the 30 s scenario, shifted per seed.
            frames = [(k * 900 // frames_per_seed + 7 * s) % 900 for k in range(frames_per_seed)]
            jobs.append((preset, s, weather_fn(preset, s), sorted(frames), preset))
    return jobs


def default_weather(preset, _seed):
    return "rain" if preset == "urban-intersection" else "clear"


# ----------------------------------------------------------------------------------------------
# model


def make_model(nc):
    import torch
    from torch import nn

    def cbr(ci, co, s=1, k=3):
        return nn.Sequential(nn.Conv2d(ci, co, k, s, k // 2, bias=False), nn.BatchNorm2d(co), nn.ReLU(inplace=True))

    class Det(nn.Module):
        def __init__(self):
            super().__init__()
            self.s4 = nn.Sequential(cbr(3, 16, 2), cbr(16, 32, 2))  # 1/4
            self.s8 = nn.Sequential(cbr(32, 48, 2), cbr(48, 48))  # 1/8
            self.s16 = nn.Sequential(cbr(48, 64, 2), cbr(64, 64))  # 1/16
            self.s32 = nn.Sequential(cbr(64, 96, 2), cbr(96, 96))  # 1/32
            self.lat5 = cbr(96, 48, k=1)
            self.fuse4 = cbr(64 + 48, 64)
            self.lat4 = cbr(64, 32, k=1)
            self.fuse3 = cbr(48 + 32, 48)
            chans = (48, 64, 96)
            self.heads = nn.ModuleList(nn.Sequential(cbr(c, c), nn.Conv2d(c, 4 + nc, 1)) for c in chans)
            prior = -math.log((1 - 0.01) / 0.01)
            for h in self.heads:
                nn.init.constant_(h[1].bias[4:], prior)
                nn.init.zeros_(h[1].bias[:4])

        def forward(self, x):
            up = nn.functional.interpolate
            c8 = self.s8(self.s4(x))
            c16 = self.s16(c8)
            c32 = self.s32(c16)
            p5 = c32
            p4 = self.fuse4(torch.cat([c16, up(self.lat5(c32), scale_factor=2.0, mode="nearest")], 1))
            p3 = self.fuse3(torch.cat([c8, up(self.lat4(p4), scale_factor=2.0, mode="nearest")], 1))
            # raw per level: [B, 4+nc, H*W]
            return [h(p).flatten(2) for h, p in zip(self.heads, (p3, p4, p5))]

    return Det()


def grids():
    """Cell centres (px, input) and strides of all candidates, in output order."""
    xs, ys, ss = [], [], []
    for s in STRIDES:
        gh, gw = IN_H // s, IN_W // s
        gy, gx = np.meshgrid(np.arange(gh), np.arange(gw), indexing="ij")
        xs.append(((gx + 0.5) * s).ravel())
        ys.append(((gy + 0.5) * s).ravel())
        ss.append(np.full(gh * gw, s))
    return (np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.float32),
            np.concatenate(ss).astype(np.float32))


def decode_boxes(raw, gx, gy, gs):
    """raw [B, 4+nc, N] -> boxes cx, cy, w, h (input px) [B, 4, N]: YOLOX-style offsets + log size."""
    import torch

    cx = gx + raw[:, 0] * gs
    cy = gy + raw[:, 1] * gs
    w = torch.exp(raw[:, 2].clamp(-6, 6)) * gs
    h = torch.exp(raw[:, 3].clamp(-6, 6)) * gs
    return torch.stack([cx, cy, w, h], 1)


# ----------------------------------------------------------------------------------------------
# training


LEVEL_RANGES = ((0.0, 64.0), (64.0, 128.0), (128.0, 1e9))  # max side in input px


def assign(labels_in, gx, gy, gs):
    """Targets for one image: labels_in [(cls, x0, y0, x1, y1, visible)] in input px.
    Returns cls index per candidate (-1 background, -2 ignore) and the target box per candidate."""
    n = len(gx)
    cls = np.full(n, -1, np.int64)
    box = np.zeros((n, 4), np.float32)
    best_area = np.full(n, np.inf, np.float32)
    lvl_of = np.concatenate([np.full((IN_H // s) * (IN_W // s), i) for i, s in enumerate(STRIDES)])
    for c, x0, y0, x1, y1, vis in labels_in:
        w, h = x1 - x0, y1 - y0
        if w < 1.0 or h < 1.5:
            continue
        inside = (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
        if vis < TRAIN_MIN_VISIBLE:
            cls[inside & (cls == -1)] = -2
            continue
        size = max(w, h)
        lvl = next(i for i, (lo, hi) in enumerate(LEVEL_RANGES) if lo <= size < hi)
        s = STRIDES[lvl]
        cxg, cyg = (x0 + x1) / 2, (y0 + y1) / 2
        on = lvl_of == lvl
        near = on & (np.abs(gx - cxg) <= 1.5 * s) & (np.abs(gy - cyg) <= 1.5 * s) & inside
        # always the cell holding the centre (tiny boxes may contain no cell centre)
        centre = on & (np.abs(gx - cxg) <= s / 2) & (np.abs(gy - cyg) <= s / 2)
        pos = near | centre
        area = w * h
        take = pos & (area < best_area)
        cls[take] = int(c)
        box[take] = (x0, y0, x1, y1)
        best_area[take] = area
    return cls, box


def labels_to_input(lab, flip):
    """Frame labels (640x480 px) -> input px (scale 0.5, pad_y 8), optionally mirrored."""
    out = []
    for c, u0, v0, u1, v1, vis in lab:
        x0, x1 = u0 * SCALE, u1 * SCALE
        if flip:
            x0, x1 = IN_W - x1, IN_W - x0
        out.append((c, x0, v0 * SCALE + PAD_Y, x1, v1 * SCALE + PAD_Y, vis))
    return out


def giou_loss(p, t):
    """p, t: [M, 4] x0 y0 x1 y1."""
    import torch

    ix0, iy0 = torch.max(p[:, 0], t[:, 0]), torch.max(p[:, 1], t[:, 1])
    ix1, iy1 = torch.min(p[:, 2], t[:, 2]), torch.min(p[:, 3], t[:, 3])
    inter = (ix1 - ix0).clamp(min=0) * (iy1 - iy0).clamp(min=0)
    ap = (p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1])
    at = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1])
    union = ap + at - inter + 1e-6
    iou = inter / union
    ex0, ey0 = torch.min(p[:, 0], t[:, 0]), torch.min(p[:, 1], t[:, 1])
    ex1, ey1 = torch.max(p[:, 2], t[:, 2]), torch.max(p[:, 3], t[:, 3])
    enc = (ex1 - ex0) * (ey1 - ey0) + 1e-6
    return 1 - (iou - (enc - union) / enc), iou.detach()


def augment_batch(x, rng):
    """Photometric jitter on a float batch in [0, 1] (padding rows included, as they are grey)."""
    import torch

    b = x.shape[0]
    gain = torch.from_numpy(rng.uniform(0.6, 1.4, (b, 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-0.12, 0.12, (b, 1, 1, 1)).astype(np.float32))
    tint = torch.from_numpy(rng.uniform(0.9, 1.1, (b, 3, 1, 1)).astype(np.float32))
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * gain + mean + bias
    x = x * tint
    sigma = torch.from_numpy(rng.uniform(0.0, 0.03, (b, 1, 1, 1)).astype(np.float32))
    g = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    x = x + torch.randn(x.shape, generator=g) * sigma
    return x.clamp(0, 1)


def train(args, images, labels, val, work):
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)
    nc = len(CLASSES)
    model = make_model(nc)
    nparams = sum(p.numel() for p in model.parameters())
    gx, gy, gs = (torch.from_numpy(a) for a in grids())
    n = len(images)
    steps_per_epoch = n // args.batch
    total = steps_per_epoch * args.epochs
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=5e-4)
    warm = max(1, min(300, total // 10))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: min(1.0, (k + 1) / warm) * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(k, total) / total))))
    log(f"model: {nparams} parameters; {n} training frames, {args.epochs} epochs x {steps_per_epoch} steps, batch {args.batch}")
    t0 = time.time()
    step = 0
    best = (-1.0, None)
    history = []
    for ep in range(args.epochs):
        model.train()
        order = rng.permutation(n)
        sums = np.zeros(3)
        for bi in range(steps_per_epoch):
            idx = order[bi * args.batch:(bi + 1) * args.batch]
            flips = rng.random(len(idx)) < 0.5
            imgs = images[idx]
            imgs = np.where(flips[:, None, None, None], imgs[:, :, ::-1], imgs)
            x = torch.from_numpy(np.ascontiguousarray(imgs)).permute(0, 3, 1, 2).float() / 255.0
            x = augment_batch(x, rng)
            tc, tb = zip(*(assign(labels_to_input(labels[i], f), gx.numpy(), gy.numpy(), gs.numpy())
                           for i, f in zip(idx, flips)))
            tc = torch.from_numpy(np.stack(tc))
            tb = torch.from_numpy(np.stack(tb))
            raw = torch.cat(model(x), 2)  # [B, 4+nc, N]
            logits = raw[:, 4:].transpose(1, 2)  # [B, N, nc]
            pos = tc >= 0
            npos = max(1, int(pos.sum()))
            target = torch.zeros_like(logits)
            target[pos, tc[pos]] = 1.0
            valid = (tc != -2).unsqueeze(-1).float()
            p = torch.sigmoid(logits)
            ce = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
            pt = p * target + (1 - p) * (1 - target)
            alpha = 0.25 * target + 0.75 * (1 - target)
            l_cls = (alpha * (1 - pt) ** 2 * ce * valid).sum() / npos
            if pos.any():
                b = decode_boxes(raw, gx, gy, gs).transpose(1, 2)[pos]  # [M, 4] cx cy w h
                pb = torch.stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 0] + b[:, 2] / 2,
                                  b[:, 1] + b[:, 3] / 2], 1)
                lg, _ = giou_loss(pb, tb[pos])
                l_box = lg.mean()
            else:
                l_box = raw.sum() * 0
            loss = l_cls + 2.0 * l_box
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            step += 1
            sums += (loss.item(), l_cls.item(), l_box.item())
            if step % 50 == 0:
                el = time.time() - t0
                log(f"epoch {ep + 1}/{args.epochs} step {step}/{total} loss {sums[0] / (bi + 1):.3f} "
                    f"(cls {sums[1] / (bi + 1):.3f} box {sums[2] / (bi + 1):.3f}) lr {sched.get_last_lr()[0]:.2e} "
                    f"{el / 60:.1f} min, eta {el / step * (total - step) / 60:.1f} min")
        # validation on seeds 1-10 (checkpoint choice)
        ap = None
        if val is not None:
            res = evaluate(torch_predict(model, val[0]), val[1], 0.25)
            ap = res["mAP50"]
            log(f"epoch {ep + 1}: val (seeds 1-10) mAP50 {ap:.3f}, recall@0.25 {res['recall_all']:.3f}, "
                f"precision@0.25 {res['precision_all']:.3f}")
            if ap > best[0]:
                best = (ap, {k: v.clone() for k, v in model.state_dict().items()})
                torch.save(best[1], work / "best.pt")
        history.append({"epoch": ep + 1, "loss": sums[0] / steps_per_epoch, "val_map50": ap})
    if best[1] is not None:
        model.load_state_dict(best[1])
    minutes = (time.time() - t0) / 60
    log(f"trained in {minutes:.1f} min; best val mAP50 {best[0]:.3f}")
    return model, {"train_minutes": round(minutes, 1), "parameters": nparams, "history": history,
                   "steps": total}


def torch_predict(model, images_u8):
    """Per-image (boxes [K,4] x0y0x1y1 frame px, scores [K], classes [K]) with the export's decode."""
    import torch

    model.eval()
    gx, gy, gs = (torch.from_numpy(a) for a in grids())
    outs = []
    with torch.no_grad():
        for i in range(0, len(images_u8), 16):
            x = torch.from_numpy(images_u8[i:i + 16]).permute(0, 3, 1, 2).float() / 255.0
            raw = torch.cat(model(x), 2)
            b = decode_boxes(raw, gx, gy, gs)
            out = torch.cat([b, torch.sigmoid(raw[:, 4:])], 1).numpy()
            outs.extend(out)
    model.train()
    return [postprocess(o) for o in outs]


# ----------------------------------------------------------------------------------------------
# export + ONNX Runtime inference (rcmot_onnx's decode: per-class NMS at IoU 0.45, 64 boxes)


def export(model, path, card):
    import onnx
    import torch

    model.eval()
    gx, gy, gs = (torch.from_numpy(a) for a in grids())

    class Export(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.m = model
            self.register_buffer("gx", gx)
            self.register_buffer("gy", gy)
            self.register_buffer("gs", gs)

        def forward(self, images):
            raw = torch.cat(self.m(images), 2)
            return torch.cat([decode_boxes(raw, self.gx, self.gy, self.gs), torch.sigmoid(raw[:, 4:])], 1)

    x = torch.zeros(1, 3, IN_H, IN_W)
    torch.onnx.export(Export(), (x,), str(path), input_names=["images"], output_names=["output0"],
                      opset_version=17, dynamo=False, do_constant_folding=True)
    m = onnx.load(str(path))
    meta = {
        "names": "{" + ", ".join(f"{i}: '{c}'" for i, c in enumerate(CLASSES)) + "}",
        "imgsz": f"[{IN_H}, {IN_W}]",
        "stride": str(max(STRIDES)),
        "task": "detect",
        "description": "rcmot camera detector for the simulator's rendered frames (see camera_detector.md)",
        "author": "rcmot tools/train/camera_detector.py",
        "license": "same as rcmot",
        "training": json.dumps(card),
    }
    del m.metadata_props[:]
    for k, v in meta.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    log(f"exported {path} ({path.stat().st_size / 1e6:.2f} MB)")


def nms(boxes, scores, iou_thr):
    order = np.argsort(-scores, kind="stable")
    keep = []
    while len(order):
        i = order[0]
        keep.append(i)
        if len(order) == 1:
            break
        rest = order[1:]
        iou = box_iou(boxes[i:i + 1], boxes[rest])[0]
        order = rest[iou <= iou_thr]
    return keep


def postprocess(out, conf=0.001, iou_thr=0.45, max_det=64):
    """out [4+nc, N] (cx, cy, w, h input px, scores) -> frame-px boxes, scores, classes."""
    cx, cy, w, h = out[:4]
    sc = out[4:]
    cls = sc.argmax(0)
    score = sc.max(0)
    k = score >= conf
    b = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)[k]
    b[:, [1, 3]] -= PAD_Y
    b /= SCALE
    b[:, [0, 2]] = b[:, [0, 2]].clip(0, IMG_W)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, IMG_H)
    score, cls = score[k], cls[k]
    keep = []
    for c in np.unique(cls):
        idx = np.nonzero(cls == c)[0]
        keep.extend(idx[nms(b[idx], score[idx], iou_thr)])
    keep = np.array(sorted(keep, key=lambda i: -score[i])[:max_det], np.int64)
    if len(keep) == 0:
        return np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)
    return b[keep], score[keep], cls[keep]


def ort_predict(path, images_u8):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    res = []
    for im in images_u8:
        x = (im.astype(np.float32) / 255.0).transpose(2, 0, 1)[None]
        res.append(postprocess(sess.run(None, {"images": x})[0][0]))
    return res


# ----------------------------------------------------------------------------------------------
# evaluation


def box_iou(a, b):
    ix0 = np.maximum(a[:, None, 0], b[None, :, 0])
    iy0 = np.maximum(a[:, None, 1], b[None, :, 1])
    ix1 = np.minimum(a[:, None, 2], b[None, :, 2])
    iy1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(ix1 - ix0, 0, None) * np.clip(iy1 - iy0, 0, None)
    aa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    ab = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(aa[:, None] + ab[None, :] - inter, 1e-9)


def match_frame(boxes, scores, classes, lab):
    """Per prediction: 1 = true positive, 0 = false positive, -1 = ignored; and the evaluated
    ground truth per class. Ground truth is evaluated when >= MIN_H_PX tall and >= MIN_VISIBLE
    visible; the rest are ignore regions: an unmatched prediction on one (IoU >= 0.5, same class),
    or shorter than MIN_H_PX itself, counts neither way. Greedy by score, IoU >= 0.5, same class."""
    lab = np.asarray(lab, np.float32).reshape(-1, 6)
    care = (lab[:, 4] - lab[:, 2] >= MIN_H_PX) & (lab[:, 5] >= MIN_VISIBLE)
    flags = np.full(len(scores), 0, np.int64)
    used = np.zeros(len(lab), bool)
    order = np.argsort(-scores, kind="stable")
    iou = box_iou(boxes, lab[:, 1:5]) if len(lab) and len(boxes) else np.zeros((len(boxes), len(lab)))
    for i in order:
        same = lab[:, 0] == classes[i] if len(lab) else np.zeros(0, bool)
        cand = np.nonzero(same & care & ~used & (iou[i] >= 0.5))[0] if len(lab) else []
        if len(cand):
            j = cand[np.argmax(iou[i, cand])]
            used[j] = True
            flags[i] = 1
        elif (len(lab) and np.any(same & ~care & (iou[i] >= 0.5))) or boxes[i, 3] - boxes[i, 1] < MIN_H_PX:
            flags[i] = -1
    ngt = np.bincount(lab[care, 0].astype(np.int64), minlength=len(CLASSES)) if len(lab) else np.zeros(len(CLASSES), np.int64)
    return flags, ngt


def average_precision(tp, conf, npos):
    """VOC all-point interpolated AP."""
    if npos == 0:
        return float("nan")
    if len(tp) == 0:
        return 0.0
    o = np.argsort(-conf, kind="stable")
    tp = tp[o]
    ctp = np.cumsum(tp)
    cfp = np.cumsum(1 - tp)
    rec = ctp / npos
    prec = ctp / np.maximum(ctp + cfp, 1e-9)
    mrec = np.concatenate([[0], rec, [1]])
    mpre = np.concatenate([[1], prec, [0]])
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    idx = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))


def evaluate(preds, labels, conf_thr):
    """AP50 per class (all predictions) and recall / precision at `conf_thr`."""
    per = {c: {"tp": [], "conf": [], "npos": 0} for c in range(len(CLASSES))}
    for (b, s, c), lab in zip(preds, labels):
        flags, ngt = match_frame(b, s, c, lab)
        for k in range(len(CLASSES)):
            per[k]["npos"] += int(ngt[k])
            m = (c == k) & (flags >= 0)
            per[k]["tp"].extend(flags[m].tolist())
            per[k]["conf"].extend(s[m].tolist())
    out = {"frames": len(preds), "conf_threshold": conf_thr, "classes": {}}
    aps, tp_all, fp_all, npos_all = [], 0, 0, 0
    for k, name in enumerate(CLASSES):
        tp = np.array(per[k]["tp"], np.float64)
        conf = np.array(per[k]["conf"], np.float64)
        npos = per[k]["npos"]
        ap = average_precision(tp, conf, npos)
        sel = conf >= conf_thr
        ntp, nfp = int(tp[sel].sum()), int((1 - tp[sel]).sum())
        out["classes"][name] = {
            "gt": npos, "AP50": None if math.isnan(ap) else round(ap, 4),
            "recall": None if npos == 0 else round(ntp / npos, 4),
            "precision": None if ntp + nfp == 0 else round(ntp / (ntp + nfp), 4),
        }
        if not math.isnan(ap):
            aps.append(ap)
        tp_all, fp_all, npos_all = tp_all + ntp, fp_all + nfp, npos_all + npos
    out["mAP50"] = round(float(np.mean(aps)), 4) if aps else 0.0
    out["recall_all"] = round(tp_all / max(npos_all, 1), 4)
    out["precision_all"] = round(tp_all / max(tp_all + fp_all, 1), 4)
    return out


def choose_threshold(preds, labels):
    """The score threshold (from a grid) with the best F1 on the validation seeds."""
    best = (0.0, 0.25)
    for t in [0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]:
        r = evaluate(preds, labels, t)
        p, rc = r["precision_all"], r["recall_all"]
        f1 = 2 * p * rc / max(p + rc, 1e-9)
        log(f"val threshold {t:.2f}: recall {rc:.3f} precision {p:.3f} F1 {f1:.3f}")
        if f1 > best[0] + 1e-4:
            best = (f1, t)
    return best[1]


# ----------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rcmot", default=str(REPO / "target/release/rcmot"))
    ap.add_argument("--work", default="/tmp/rcmot-camera-detector", help="render cache and checkpoints")
    ap.add_argument("--out", default=str(REPO / "models/camera_detector.onnx"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-seeds", type=int, default=16, help="seeds per training preset (from 1000)")
    ap.add_argument("--train-frames", type=int, default=50, help="frames per training seed")
    ap.add_argument("--epochs", type=int, default=16)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--workers", type=int, default=2, help="parallel renderer processes")
    ap.add_argument("--eval-only", action="store_true", help="evaluate --out on the held-out seeds")
    ap.add_argument("--threshold", type=float, default=None, help="eval score threshold (default: chosen on val)")
    ap.add_argument("--quick", action="store_true", help="smoke test: 2 seeds per split, 1 epoch")
    args = ap.parse_args()
    random.seed(args.seed)
    rng = random.Random(args.seed)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    out = Path(args.out)
    t_start = time.time()

    val_seeds, eval_seeds = range(1, 11), range(101, 121)
    if args.quick:
        val_seeds, eval_seeds = range(1, 3), range(101, 103)
        args.train_seeds, args.train_frames, args.epochs = 2, 5, 1
    val_jobs = jobs_eval(val_seeds, 6, lambda p, s: ["clear", "rain", "night"][s % 3])
    val = build_split("val", val_jobs, args.rcmot, work, args.workers)
    eval_jobs = jobs_eval(eval_seeds, 10, default_weather)
    night_jobs = [(p, s, "night", fr, t) for p, s, _, fr, t in jobs_eval(eval_seeds, 4, default_weather)]

    card = {}
    if not args.eval_only:
        tr_jobs = jobs_train(args, rng, work)
        images, labels, _ = build_split("train", tr_jobs, args.rcmot, work, args.workers)
        t_data = (time.time() - t_start) / 60
        model, info = train(args, images, labels, val, work)
        thr = args.threshold or choose_threshold(torch_predict(model, val[0]), val[1])
        card = {
            "classes": CLASSES, "input": [1, 3, IN_H, IN_W], "seed": args.seed,
            "train_presets": TRAIN_PRESETS, "train_seeds": f"1000-{1000 + len(tr_jobs) - 1}",
            "train_frames": int(len(images)), "train_labels": int(sum(len(x) for x in labels)),
            "val_seeds": "1-10", "val_frames": int(len(val[0])), "conf_threshold": thr,
            "data_minutes": round(t_data, 1), **info,
        }
        out.parent.mkdir(parents=True, exist_ok=True)
        export(model, out, {k: card[k] for k in ("classes", "train_seeds", "train_frames", "seed", "conf_threshold")})
    else:
        thr = args.threshold or choose_threshold(ort_predict(out, val[0]), val[1])
        card["conf_threshold"] = thr

    ev = build_split("eval", eval_jobs, args.rcmot, work, args.workers)
    ev_night = build_split("eval-night", night_jobs, args.rcmot, work, args.workers)
    res = {
        "model": str(out.relative_to(REPO) if out.is_relative_to(REPO) else out),
        "size_bytes": out.stat().st_size,
        "eval_seeds": "101-120",
        "eval_presets": EVAL_PRESETS,
        "criteria": f"IoU >= 0.5, same class; ground truth >= {MIN_H_PX:.0f} px tall and >= {MIN_VISIBLE} visible "
                    "(others are ignore regions); predictions shorter than 24 px that match nothing are ignored",
        "eval_default_weather": evaluate(ort_predict(out, ev[0]), ev[1], thr),
        "eval_night": evaluate(ort_predict(out, ev_night[0]), ev_night[1], thr),
        "val": evaluate(ort_predict(out, val[0]), val[1], thr),
        "training": card,
        "total_minutes": round((time.time() - t_start) / 60, 1),
    }
    metrics = out.with_suffix(".metrics.json")
    metrics.write_text(json.dumps(res, indent=1) + "\n")
    log(f"wrote {metrics}")
    for k in ("eval_default_weather", "eval_night", "val"):
        r = res[k]
        log(f"{k}: mAP50 {r['mAP50']:.3f} recall {r['recall_all']:.3f} precision {r['precision_all']:.3f} "
            f"@{thr}: " + ", ".join(f"{c} AP50 {v['AP50']} R {v['recall']} P {v['precision']} (n={v['gt']})"
                                   for c, v in r["classes"].items()))


if __name__ == "__main__":
    sys.exit(main())
