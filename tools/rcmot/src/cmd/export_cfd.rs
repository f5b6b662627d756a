//! `rcmot export-cfd`: the training data of the learned Common Feature Discriminator
//! (`tools/train/cfd.py`), cut from a simulated recording exactly as the live pipeline cuts it.
//!
//! ```text
//! rcmot export-cfd --recording rec/ --out ds/ --camera-model models/camera_detector.onnx [--every 5]
//! ```
//!
//! It runs the offline pipeline (`rcmot_offline::pipeline`): the radar chain (live file source,
//! FFT, the default CFAR detector) and the pixel camera (every frame rendered as `camera_ingest`
//! renders it and detected by the shipped camera model, as `camera_detect --source frames`).
//! Every `--every`-th camera frame is paired with the nearest radar frame (within 20 ms, the
//! calibrator's alignment), and for that pair it writes
//!
//! - `radar_crop.npy` `[Nr, 2, 8, 8, D]` f32 — `rcmot_radar_detect::cfd_branch::rad_crop` at each
//!   radar detection; `radar_geometry.npy` `[Nr, 5]` — `radar_geometry`;
//! - `image_crop.npy` `[Nc, 3, 32, 32]` u8 — `rcmot_camera_detect::cfd_branch::image_crop` of
//!   each camera box (× 255); `box_geometry.npy` `[Nc, 4]` — `box_geometry`;
//! - `radar_meta.npy` `[Nr, 8]` f32 — pair index, ground-truth id (−1: clutter or a ghost, no
//!   object within 1.5 m), its class, x m, y m, radial velocity, SNR dB, detector class;
//! - `camera_meta.npy` `[Nc, 8]` f32 — pair index, ground-truth id (−1: a false box), its class,
//!   detected class, confidence, ground point u and v, 0.
//!
//! Truth is used for the labels only (evaluator side: `gt.csv`, and the scenario's true camera
//! to know which object a box shows).

use super::export_dataset::NpyWriter;
use anyhow::{Context, Result};
use rcmot_camera_detect::cfd_branch as cam;
use rcmot_offline::pipeline::{Event, PipelineConfig, run_recording};
use rcmot_radar_detect::cfd_branch as rad;
use rcmot_sim::truth_score::CameraTruth;
use shm_types::PixelFormat;
use std::path::PathBuf;

/// Arguments of `rcmot export-cfd`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Simulated recording directory (`rcmot sim`: radar.cfg, adc.bin, gt.csv, scenario.toml).
    #[arg(long)]
    pub recording: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The camera detector run on the rendered frames.
    #[arg(long, default_value = "models/camera_detector.onnx")]
    pub camera_model: PathBuf,
    /// Keep every N-th camera frame (consecutive frames are nearly the same scene).
    #[arg(long, default_value_t = 5)]
    pub every: u64,
    /// Largest distance of a radar detection from an object's true position for it to be
    /// labelled as that object, m.
    #[arg(long, default_value_t = 1.5)]
    pub radar_gate_m: f32,
}

/// The camera half of a pair, waiting for its radar frame.
struct Pending {
    t_ns: u64,
    crops: Vec<u8>,
    geometry: Vec<[f32; cam::GEOMETRY_LEN]>,
    meta: Vec<[f32; 8]>,
}

/// One radar frame's crops, geometry and labels.
struct RadarCut {
    t_ns: u64,
    crops: Vec<f32>,
    geometry: Vec<[f32; rad::GEOMETRY_LEN]>,
    meta: Vec<[f32; 8]>,
}

struct Writers {
    radar_crop: NpyWriter,
    radar_geometry: NpyWriter,
    radar_meta: NpyWriter,
    image_crop: NpyWriter,
    box_geometry: NpyWriter,
    camera_meta: NpyWriter,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    anyhow::ensure!(args.every >= 1, "--every must be at least 1");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut truth = CameraTruth::load(&args.recording)
        .with_context(|| format!("the truth of {}", args.recording.display()))?;
    let cfg = PipelineConfig {
        pixel_camera: Some(rcmot_camera_detect::pixels::PixelDetectorConfig::for_model(
            args.camera_model.clone(),
        )),
        ..PipelineConfig::default()
    };
    let p = |n: &str| args.out.join(n);
    let mut w: Option<Writers> = None;
    let mut err: Option<anyhow::Error> = None;
    let mut pending: Option<Pending> = None;
    let mut last_radar: Option<RadarCut> = None;
    let (mut cam_frames, mut pairs) = (0u64, 0usize);
    let mut crop = vec![0f32; cam::CROP_LEN];
    let mut rcrop: Vec<f32> = Vec::new();
    let tol_ns = 20_000_000u64;
    let summary = run_recording(&args.recording, &cfg, |ev| {
        if err.is_some() {
            return;
        }
        match ev {
            Event::Camera {
                detections,
                pixels: Some((px, width, height)),
                ..
            } => {
                cam_frames += 1;
                if (cam_frames - 1) % args.every != 0 {
                    return;
                }
                let Ok(view) = rcmot_onnx::FrameView::new(
                    px,
                    width as usize,
                    height as usize,
                    3 * width as usize,
                    PixelFormat::Rgb8,
                ) else {
                    return;
                };
                let n = detections.as_slice().len();
                let mut ids = vec![(-1f32, -1f32); n];
                truth.match_frame(detections, |i, g, _| {
                    if let Some(slot) = ids.get_mut(i) {
                        *slot = (g.id as f32, g.class as u8 as f32);
                    }
                });
                let mut pend = Pending {
                    t_ns: detections.frame.t_capture_ns,
                    crops: Vec::with_capacity(n * cam::CROP_LEN),
                    geometry: Vec::with_capacity(n),
                    meta: Vec::with_capacity(n),
                };
                for (d, (id, class)) in detections.as_slice().iter().zip(ids) {
                    cam::image_crop(&view, [d.u0, d.v0, d.u1, d.v1], &mut crop);
                    pend.crops.extend(
                        crop.iter()
                            .map(|x| (x * 255.0).round().clamp(0.0, 255.0) as u8),
                    );
                    pend.geometry.push(cam::box_geometry(d, width, height));
                    pend.meta.push([
                        0.0,
                        id,
                        class,
                        d.class as f32,
                        d.confidence,
                        d.ground_u,
                        d.ground_v,
                        0.0,
                    ]);
                }
                pending = Some(pend);
            }
            Event::Radar(f) => {
                let h = f.header;
                let dbins = h.doppler_bins as usize;
                // Cut every radar frame: a waiting camera frame pairs with the nearer of the
                // previous and this one (the calibrator's nearest-frame alignment).
                let mut cut = RadarCut {
                    t_ns: f.t_ns,
                    crops: Vec::with_capacity(f.detections.as_slice().len() * rad::crop_len(dbins)),
                    geometry: Vec::new(),
                    meta: Vec::new(),
                };
                rcrop.resize(rad::crop_len(dbins), 0.0);
                let rows = truth.rows(f.index);
                for d in f.detections.as_slice() {
                    let (r, a) = rad::peak_cell(h, d);
                    let scale = rad::rad_crop(h, f.cube, r, a, &mut rcrop);
                    cut.crops.extend_from_slice(&rcrop);
                    cut.geometry.push(rad::radar_geometry(h, d, scale));
                    let best = rows
                        .iter()
                        .map(|g| ((g.x - d.x_m).hypot(g.y - d.y_m), g))
                        .filter(|(dist, _)| *dist <= args.radar_gate_m)
                        .min_by(|a, b| a.0.total_cmp(&b.0));
                    let (id, class) =
                        best.map_or((-1.0, -1.0), |(_, g)| (g.id as f32, g.class as u8 as f32));
                    cut.meta.push([
                        0.0,
                        id,
                        class,
                        d.x_m,
                        d.y_m,
                        d.velocity_mps,
                        d.snr_db,
                        d.class as f32,
                    ]);
                }
                let prev = last_radar.replace(cut);
                let Some(pend) = pending.take() else { return };
                let dist = |c: &RadarCut| c.t_ns.abs_diff(pend.t_ns);
                let chosen = match (prev.as_ref(), last_radar.as_ref()) {
                    (Some(p), Some(c)) if dist(p) < dist(c) => p,
                    (_, Some(c)) => c,
                    _ => return,
                };
                if dist(chosen) > tol_ns {
                    return;
                }
                if w.is_none() {
                    let mk = || -> Result<Writers> {
                        Ok(Writers {
                            radar_crop: NpyWriter::create(
                                p("radar_crop.npy"),
                                "<f4",
                                &[2, rad::CROP_RANGE, rad::CROP_AZIMUTH, dbins],
                            )?,
                            radar_geometry: NpyWriter::create(
                                p("radar_geometry.npy"),
                                "<f4",
                                &[rad::GEOMETRY_LEN],
                            )?,
                            radar_meta: NpyWriter::create(p("radar_meta.npy"), "<f4", &[8])?,
                            image_crop: NpyWriter::create(
                                p("image_crop.npy"),
                                "|u1",
                                &[3, cam::CROP, cam::CROP],
                            )?,
                            box_geometry: NpyWriter::create(
                                p("box_geometry.npy"),
                                "<f4",
                                &[cam::GEOMETRY_LEN],
                            )?,
                            camera_meta: NpyWriter::create(p("camera_meta.npy"), "<f4", &[8])?,
                        })
                    };
                    match mk() {
                        Ok(x) => w = Some(x),
                        Err(e) => {
                            err = Some(e);
                            return;
                        }
                    }
                }
                let Some(w) = w.as_mut() else { return };
                let cl = rad::crop_len(dbins);
                let mut write = || -> Result<()> {
                    for k in 0..chosen.meta.len() {
                        w.radar_crop.push_f32(&chosen.crops[k * cl..(k + 1) * cl])?;
                        w.radar_geometry.push_f32(&chosen.geometry[k])?;
                        let mut m = chosen.meta[k];
                        m[0] = pairs as f32;
                        w.radar_meta.push_f32(&m)?;
                    }
                    for k in 0..pend.meta.len() {
                        w.image_crop
                            .push_bytes(&pend.crops[k * cam::CROP_LEN..(k + 1) * cam::CROP_LEN])?;
                        w.box_geometry.push_f32(&pend.geometry[k])?;
                        let mut m = pend.meta[k];
                        m[0] = pairs as f32;
                        w.camera_meta.push_f32(&m)?;
                    }
                    Ok(())
                };
                if let Err(e) = write() {
                    err = Some(e);
                    return;
                }
                pairs += 1;
            }
            _ => {}
        }
    })
    .with_context(|| format!("exporting recording {}", args.recording.display()))?;
    if let Some(e) = err {
        return Err(e);
    }
    let Some(w) = w else {
        anyhow::bail!(
            "{}: no camera frame could be paired with a radar frame",
            args.recording.display()
        );
    };
    let (nr, nc) = (w.radar_meta.rows(), w.camera_meta.rows());
    for x in [
        w.radar_crop,
        w.radar_geometry,
        w.radar_meta,
        w.image_crop,
        w.box_geometry,
        w.camera_meta,
    ] {
        x.finish()?;
    }
    eprintln!(
        "{} radar frames, {} camera frames: {pairs} pairs, {nr} radar and {nc} camera detections -> {}",
        summary.radar_frames,
        summary.camera_frames,
        args.out.display()
    );
    Ok(())
}
