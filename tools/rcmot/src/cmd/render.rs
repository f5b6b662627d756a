//! `rcmot render`: PNG images of the RA heatmap with radar detections (white boxes, centre
//! cross) and ground-truth positions (magenta rings) when the recording has gt.csv.
//!
//! Image: one pixel per (azimuth bin, range bin) scaled by `--scale`, range increasing upwards,
//! azimuth bin A/2 (boresight) in the middle, left = negative azimuth; colour = dB heatmap on a
//! fixed ramp from the frame's 5th percentile to its maximum.

use anyhow::{Context, Result};
use rcmot_offline::detect_recording;
use rcmot_radar_fft::FftOptions;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory.
    #[arg(long)]
    pub recording: PathBuf,
    /// Frames `A..B` (half-open).
    #[arg(long, default_value = "0..10")]
    pub frames: String,
    /// Output directory (created): `ra_<frame>.png`.
    #[arg(long)]
    pub out: PathBuf,
    /// Detector TOML; default: built-in CFAR settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Pixels per bin.
    #[arg(long, default_value_t = 2)]
    pub scale: usize,
}

fn ramp(t: f32) -> [u8; 3] {
    // Dark blue → cyan → yellow → red.
    let t = t.clamp(0.0, 1.0);
    let stops = [
        (0.0, [10.0, 10.0, 60.0]),
        (0.35, [20.0, 120.0, 200.0]),
        (0.7, [250.0, 230.0, 60.0]),
        (1.0, [220.0, 30.0, 20.0]),
    ];
    for w in stops.windows(2) {
        let ((t0, c0), (t1, c1)) = (w[0], w[1]);
        if t <= t1 {
            let f = (t - t0) / (t1 - t0);
            return [0, 1, 2].map(|i| (c0[i] + f * (c1[i] - c0[i])) as u8);
        }
    }
    [220, 30, 20]
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: isize, y: isize, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
}

fn write_png(path: &Path, c: &Canvas) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), c.w as u32, c.h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    wr.write_image_data(&c.px)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let cfg = super::detect::load_config(args.config.as_ref())?;
    let range = super::detect::parse_frames(&args.frames)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let rec = rcmot_recording::Recording::open(&args.recording)?;
    let mut gt: HashMap<u64, Vec<(f32, f32)>> = HashMap::new();
    if rec.has_gt() {
        for r in rcmot_recording::read_gt_csv(&rec.gt_csv)? {
            gt.entry(r.frame).or_default().push((r.x, r.y));
        }
    }
    let s = args.scale.max(1);
    let mut written = 0;
    let mut err = None;
    detect_recording(
        &args.recording,
        &cfg,
        FftOptions::default(),
        Some(range),
        |f| {
            let (rows, cols) = f.detector.heatmap_dims();
            let db = f.detector.heatmap();
            let mut sorted: Vec<f32> = db.to_vec();
            sorted.sort_by(f32::total_cmp);
            let lo = sorted[sorted.len() / 20];
            let hi = sorted[sorted.len() - 1].max(lo + 1.0);
            let mut c = Canvas {
                w: cols * s,
                h: rows * s,
                px: vec![0; cols * s * rows * s * 3],
            };
            for r in 0..rows {
                for a in 0..cols {
                    let col = ramp((db[r * cols + a] - lo) / (hi - lo));
                    for dy in 0..s {
                        for dx in 0..s {
                            c.put(
                                (a * s + dx) as isize,
                                ((rows - 1 - r) * s + dy) as isize,
                                col,
                            );
                        }
                    }
                }
            }
            let to_px = |r: f32, a: f32| {
                (
                    (a * s as f32) as isize,
                    ((rows as f32 - 1.0 - r) * s as f32) as isize,
                )
            };
            let h = f.header;
            for d in f.detections.as_slice() {
                let (x0, y1) = to_px(d.range_bin_lo as f32, d.azimuth_bin_lo as f32);
                let (x1, y0) = to_px(d.range_bin_hi as f32 + 1.0, d.azimuth_bin_hi as f32 + 1.0);
                for x in x0..=x1 {
                    c.put(x, y0, [255, 255, 255]);
                    c.put(x, y1, [255, 255, 255]);
                }
                for y in y0..=y1 {
                    c.put(x0, y, [255, 255, 255]);
                    c.put(x1, y, [255, 255, 255]);
                }
                let rb = d.range_m / h.range_resolution_m;
                let ab = d.azimuth_rad.sin() * cols as f32 / 2.0 + cols as f32 / 2.0;
                let (cx, cy) = to_px(rb, ab);
                for k in -4..=4 {
                    c.put(cx + k, cy, [255, 255, 255]);
                    c.put(cx, cy + k, [255, 255, 255]);
                }
            }
            for &(x, y) in gt.get(&f.index).map(Vec::as_slice).unwrap_or(&[]) {
                let r = (x * x + y * y).sqrt() / h.range_resolution_m;
                let a =
                    (x / (x * x + y * y).sqrt().max(1e-6)) * cols as f32 / 2.0 + cols as f32 / 2.0;
                let (cx, cy) = to_px(r, a);
                for k in 0..48 {
                    let t = k as f32 / 48.0 * std::f32::consts::TAU;
                    c.put(
                        cx + (6.0 * t.cos()) as isize,
                        cy + (6.0 * t.sin()) as isize,
                        [255, 0, 255],
                    );
                }
            }
            let path = args.out.join(format!("ra_{:06}.png", f.index));
            match write_png(&path, &c) {
                Ok(()) => {
                    written += 1;
                    true
                }
                Err(e) => {
                    err = Some(e);
                    false
                }
            }
        },
    )
    .with_context(|| format!("rendering recording {}", args.recording.display()))?;
    if let Some(e) = err {
        return Err(e);
    }
    eprintln!("wrote {written} images to {}", args.out.display());
    Ok(())
}
