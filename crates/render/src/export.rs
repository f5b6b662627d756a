//! Rendered frames and their labels on disk, next to a recording: `camera/<frame:06>.png`
//! (RGB8) and `camera_gt.csv` (`frame,t_ns,id,class,u0,v0,u1,v1,visible`, one row per visible
//! object; `t_ns` as in `camera.csv`: ns since radar frame 0). Frames in a scenario camera
//! outage get no image and no rows.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use rcmot_sim::Scenario;

use crate::{RenderError, RenderOptions, Renderer};

/// Header of `camera_gt.csv`.
pub const GT_CSV_HEADER: &str = "frame,t_ns,id,class,u0,v0,u1,v1,visible";

/// Errors of [`write_frames`].
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file or directory could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A PNG could not be encoded.
    #[error("encoding {path}: {reason}")]
    Png {
        /// The path.
        path: PathBuf,
        /// The encoder's message.
        reason: String,
    },
    /// The renderer refused the buffer (cannot happen with the buffer made here).
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// What [`write_frames`] wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// Images written.
    pub images: u64,
    /// Frames skipped (camera outage).
    pub outage_frames: u64,
    /// Rows of `camera_gt.csv`.
    pub labels: u64,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes one PNG of an RGB8 image.
pub fn write_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), ExportError> {
    let png_err = |e: png::EncodingError| ExportError::Png {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let f = std::fs::File::create(path).map_err(io(path))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(png_err)?;
    wr.write_image_data(rgb).map_err(png_err)?;
    wr.finish().map_err(png_err)
}

/// Renders camera frames `frames` (half-open; clamped to the scenario's frames) of `scenario`
/// with `seed` into `dir/camera/` and writes `dir/camera_gt.csv`.
pub fn write_frames(
    scenario: &Scenario,
    seed: u64,
    opts: RenderOptions,
    frames: (u64, u64),
    dir: &Path,
) -> Result<ExportSummary, ExportError> {
    let mut r = Renderer::new(scenario, seed, opts);
    let (w, h) = r.image_size();
    let img_dir = dir.join("camera");
    std::fs::create_dir_all(&img_dir).map_err(io(&img_dir))?;
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    let mut csv = String::with_capacity(1 << 16);
    csv.push_str(GT_CSV_HEADER);
    csv.push('\n');
    let mut summary = ExportSummary::default();
    let end = frames.1.min(r.num_frames());
    for k in frames.0..end {
        if r.in_outage(k) {
            summary.outage_frames += 1;
            continue;
        }
        r.render(k, &mut rgb, 3 * w as usize)?;
        let path = img_dir.join(format!("{k:06}.png"));
        write_png(&path, &rgb, w, h)?;
        summary.images += 1;
        let t_ns = (r.offset_ns() as f64 + k as f64 * r.period_ns() as f64)
            .max(0.0)
            .round() as u64;
        for l in r.labels() {
            let [u0, v0, u1, v1] = l.box_px;
            // Writing into a String cannot fail.
            let _ = writeln!(
                csv,
                "{k},{t_ns},{},{},{u0:.2},{v0:.2},{u1:.2},{v1:.2},{:.3}",
                l.id,
                l.class.name(),
                l.visible
            );
            summary.labels += 1;
        }
    }
    let gt = dir.join("camera_gt.csv");
    let mut f = std::fs::File::create(&gt).map_err(io(&gt))?;
    f.write_all(csv.as_bytes()).map_err(io(&gt))?;
    Ok(summary)
}
