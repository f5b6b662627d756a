//! `rcmot export-dataset`: what the live radar chain produces on a recording, written for the
//! training scripts under `tools/train/` (docs in tools/train/README.md).
//!
//! ```text
//! rcmot export-dataset --recording rec/ --out ds/ [--every 3] [--frames 0..300]
//! ```
//!
//! It runs the offline pipeline's radar chain (`rcmot_offline::radar`: the live file source, the
//! FFT with the fused RA power map, `detect_with_power` with the default CFAR detector), so every
//! array is what `radar_detect` sees or publishes:
//!
//! - `ra_db.npy` — `[F, R, A]` f32, the detector's dB heatmap `10·log10(Σ_d |RAD|² + 1)` (the
//!   RadarYOLO input before normalisation) of every `--every`-th frame;
//! - `frames.csv` — `row,frame,t_ns`: which recording frame each row of `ra_db.npy` is;
//! - `cfar.csv` — the CFAR detections of those frames (the `rcmot detect` CSV);
//! - `radar.json` — the cube dims and resolutions.

use anyhow::{Context, Result};
use rcmot_offline::{CSV_HEADER, detect_recording, write_csv_rows};
use rcmot_radar_fft::FftOptions;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Arguments of `rcmot export-dataset`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (radar.cfg, adc.bin, meta.json).
    #[arg(long)]
    pub recording: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Keep every N-th frame (consecutive frames are nearly the same scene).
    #[arg(long, default_value_t = 1)]
    pub every: u64,
    /// Frames `A..B` (half-open); default: all.
    #[arg(long)]
    pub frames: Option<String>,
    /// Detector TOML for `cfar.csv` (default: the built-in CFAR settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// A `.npy` v1.0 header for a C-order little-endian f32 array of `shape`, padded to 64 bytes.
#[cfg(test)]
fn npy_header(shape: &[usize]) -> Vec<u8> {
    npy_header_of("<f4", shape)
}

/// A `.npy` v1.0 header for a C-order array of numpy type `descr` (`<f4`, `|u1`) of `shape`.
fn npy_header_of(descr: &str, shape: &[usize]) -> Vec<u8> {
    // numpy's spelling: `(3,)` for one dimension, `(3, 256, 128)` for more.
    let dims = match shape {
        [d] => format!("{d},"),
        _ => shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", "),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({dims}), }}");
    // Magic (6) + version (2) + length (2) + dict + '\n', a multiple of 64.
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    h.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h
}

/// A `.npy` file written row by row whose first dimension is known only at the end: the
/// header is reserved first and rewritten by [`NpyWriter::finish`].
pub(crate) struct NpyWriter {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    descr: &'static str,
    row_shape: Vec<usize>,
    reserve: usize,
    rows: usize,
}

impl NpyWriter {
    /// Creates `path` for rows of shape `row_shape` of type `descr` (`<f4` or `|u1`).
    pub(crate) fn create(path: PathBuf, descr: &'static str, row_shape: &[usize]) -> Result<Self> {
        let mut file = create(&path)?;
        let mut big = vec![usize::MAX >> 8];
        big.extend(row_shape.iter().map(|_| 65536usize));
        let reserve = npy_header_of(descr, &big).len();
        file.write_all(&vec![b' '; reserve])
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self {
            path,
            file,
            descr,
            row_shape: row_shape.to_vec(),
            reserve,
            rows: 0,
        })
    }

    /// Appends one row of f32 values (`<f4` files).
    pub(crate) fn push_f32(&mut self, row: &[f32]) -> Result<()> {
        let mut bytes = Vec::with_capacity(row.len() * 4);
        for v in row {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.push_bytes(&bytes)
    }

    /// Appends one row of raw bytes.
    pub(crate) fn push_bytes(&mut self, row: &[u8]) -> Result<()> {
        self.file
            .write_all(row)
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written.
    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Writes the real header (padded to the reserved size) and closes the file.
    pub(crate) fn finish(self) -> Result<()> {
        let path = self.path;
        let mut file = self
            .file
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("writing {}", path.display()))?;
        let mut shape = vec![self.rows];
        shape.extend_from_slice(&self.row_shape);
        let mut header = npy_header_of(self.descr, &shape);
        // Spaces before the final newline up to the reserved size.
        header.pop();
        header.resize(self.reserve - 1, b' ');
        header.push(b'\n');
        let dict_len = (header.len() - 10) as u16;
        header[8..10].copy_from_slice(&dict_len.to_le_bytes());
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&header)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }
}

fn create(path: &Path) -> Result<BufWriter<std::fs::File>> {
    Ok(BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    ))
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    anyhow::ensure!(args.every >= 1, "--every must be at least 1");
    let cfg = super::detect::load_config(args.config.as_ref())?;
    let range = args
        .frames
        .as_deref()
        .map(super::detect::parse_frames)
        .transpose()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let npy_path = args.out.join("ra_db.npy");
    let mut npy: Option<NpyWriter> = None;
    let mut frames_csv = String::from("row,frame,t_ns\n");
    let mut cfar = String::from(CSV_HEADER);
    cfar.push('\n');
    let (mut rows, mut dims, mut info) = (0usize, (0usize, 0usize), None);
    let mut write_err = None;
    let n = detect_recording(&args.recording, &cfg, FftOptions::default(), range, |f| {
        if f.index % args.every != 0 {
            return true;
        }
        let h = f.header;
        dims = (h.range_bins as usize, h.azimuth_bins as usize);
        info.get_or_insert_with(|| {
            serde_json::json!({
                "range_bins": h.range_bins,
                "azimuth_bins": h.azimuth_bins,
                "doppler_bins": h.doppler_bins,
                "range_resolution_m": h.range_resolution_m,
                "velocity_resolution_mps": h.velocity_resolution_mps,
                "wavelength_m": h.wavelength_m,
            })
        });
        let w = match npy.as_mut() {
            Some(w) => w,
            None => match NpyWriter::create(npy_path.clone(), "<f4", &[dims.0, dims.1]) {
                Ok(w) => npy.insert(w),
                Err(e) => {
                    write_err = Some(e);
                    return false;
                }
            },
        };
        if let Err(e) = w.push_f32(f.detector.heatmap()) {
            write_err = Some(e);
            return false;
        }
        frames_csv.push_str(&format!("{rows},{},{}\n", f.index, f.t_ns));
        write_csv_rows(f.index, f.t_ns, f.detections, &mut cfar);
        rows += 1;
        true
    })
    .with_context(|| format!("exporting recording {}", args.recording.display()))?;
    if let Some(e) = write_err {
        return Err(e);
    }
    match npy {
        Some(w) => w.finish()?,
        None => NpyWriter::create(npy_path, "<f4", &[dims.0, dims.1])?.finish()?,
    }
    for (name, text) in [
        ("frames.csv", frames_csv),
        ("cfar.csv", cfar),
        (
            "radar.json",
            serde_json::to_string_pretty(&info.unwrap_or_default())?,
        ),
    ] {
        let p = args.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!("{n} frames read, {rows} exported -> {}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::npy_header;

    #[test]
    fn npy_header_is_aligned_and_names_the_shape() {
        let h = npy_header(&[3, 256, 128]);
        assert_eq!(h.len() % 64, 0);
        let text = String::from_utf8_lossy(&h[10..]);
        assert!(text.contains("'shape': (3, 256, 128)"), "{text}");
        let one = npy_header(&[7]);
        assert!(String::from_utf8_lossy(&one).contains("'shape': (7,)"));
        assert_eq!(u16::from_le_bytes([h[8], h[9]]) as usize, h.len() - 10);
    }
}
