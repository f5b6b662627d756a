//! The radar branch of the learned Common Feature Discriminator (issue 17; the paper's CFD): an
//! ONNX model that turns the RAD crop of each radar detection — real and imaginary parts, the
//! whole Doppler axis kept — into the 128-d embedding the CFD head
//! (`rcmot_calibrate::onnx_cfd::OnnxCfd`, `cfd = "onnx"` in `calibrate` and `track`) compares
//! with the image branch's embedding of the camera crop.
//!
//! It runs where the cube is (`radar_detect`, detector TOML `[cfd] model = …`), reading the
//! shared-memory cube in place, after either backend (CFAR or RadarYOLO) has found the
//! detections, and writes the embedding into `RadarDetection::feature` (replacing the hand-made
//! feature of [`crate::features`]). Model signature (`models/cfd_radar.onnx`, trained by
//! `tools/train/cfd.py`):
//!
//! - input `rad_crop` f32 `[N, 2, CROP_RANGE, CROP_AZIMUTH, D]`: [`rad_crop`] of each detection;
//! - input `radar_geometry` f32 `[N, 5]`: [`radar_geometry`] of each detection;
//! - output `embedding` f32 `[N, 128]`.
//!
//! The training data is cut by the same functions (`rcmot export-cfd`). The crops are written
//! into reused buffers and handed to ONNX Runtime as views: nothing of rcmot's is allocated or
//! copied per frame (`tests/cfd_alloc.rs`); ONNX Runtime allocates its output per run.

use serde::{Deserialize, Serialize};
use shm_types::{
    C32, FEATURE_DIM, MAX_RADAR_DETECTIONS, RadCubeHeader, RadarDetection, RadarDetections,
};
use std::path::{Path, PathBuf};

/// Range bins of the crop (peak − 4 .. peak + 3: 1.6 m at 0.195 m bins).
pub const CROP_RANGE: usize = 8;
/// Azimuth samples of the crop.
pub const CROP_AZIMUTH: usize = 8;
/// Azimuth bins between crop samples (peak − 16, peak − 12, …, peak + 12: the main lobe of
/// the 8-element virtual array is ~32 of the 256 bins wide).
pub const AZIMUTH_STEP: usize = 4;
/// Values of one radar geometry.
pub const GEOMETRY_LEN: usize = 5;
/// Input name of the crops.
pub const CROP_INPUT: &str = "rad_crop";
/// Input name of the geometry.
pub const GEOMETRY_INPUT: &str = "radar_geometry";
/// Output name of the embedding.
pub const EMBEDDING_OUTPUT: &str = "embedding";

/// Values of one crop for `doppler_bins` Doppler bins.
pub const fn crop_len(doppler_bins: usize) -> usize {
    2 * CROP_RANGE * CROP_AZIMUTH * doppler_bins
}

/// The RA cell of a detection's position (nearest bin; clamped into the cube).
pub fn peak_cell(h: &RadCubeHeader, d: &RadarDetection) -> (usize, usize) {
    let (rows, cols) = (h.range_bins as usize, h.azimuth_bins as usize);
    let r = (d.range_m / h.range_resolution_m.max(1e-6)).round();
    let s = d.azimuth_rad.sin();
    let a = ((s + 1.0) * cols as f32 / 2.0).round();
    let clamp = |x: f32, n: usize| -> usize {
        if x.is_finite() {
            (x.max(0.0) as usize).min(n.saturating_sub(1))
        } else {
            0
        }
    };
    (clamp(r, rows), clamp(a, cols))
}

/// Writes the crop of the cube around RA cell `(r, a)` into `out` (`crop_len(D)` values, layout
/// `[2, CROP_RANGE, CROP_AZIMUTH, D]`: channel 0 the real parts, 1 the imaginary parts) and
/// divides it by its largest absolute value, so the crop does not depend on the object's power
/// (that is in [`radar_geometry`]). Cells outside the cube are 0. Returns the divisor (0 for an
/// all-zero crop).
pub fn rad_crop(h: &RadCubeHeader, cube: &[C32], r: usize, a: usize, out: &mut [f32]) -> f32 {
    let (rows, cols, dbins) = (
        h.range_bins as usize,
        h.azimuth_bins as usize,
        h.doppler_bins as usize,
    );
    let n = crop_len(dbins);
    let out = &mut out[..n];
    out.fill(0.0);
    let plane = CROP_RANGE * CROP_AZIMUTH * dbins;
    let mut max = 0f32;
    for i in 0..CROP_RANGE {
        let Some(rr) = (r + i).checked_sub(CROP_RANGE / 2).filter(|&x| x < rows) else {
            continue;
        };
        for j in 0..CROP_AZIMUTH {
            let Some(aa) = (a + j * AZIMUTH_STEP)
                .checked_sub(CROP_AZIMUTH / 2 * AZIMUTH_STEP)
                .filter(|&x| x < cols)
            else {
                continue;
            };
            let base = h.index(rr, aa, 0);
            let Some(cell) = cube.get(base..base + dbins) else {
                continue;
            };
            let o = (i * CROP_AZIMUTH + j) * dbins;
            for (d, v) in cell.iter().enumerate() {
                out[o + d] = v.re;
                out[plane + o + d] = v.im;
                max = max.max(v.re.abs()).max(v.im.abs());
            }
        }
    }
    if max > 0.0 && max.is_finite() {
        let inv = 1.0 / max;
        for x in out.iter_mut() {
            *x *= inv;
        }
        max
    } else {
        out.fill(0.0);
        0.0
    }
}

/// The detection's measurements the crop does not show: `[range / max range, sin θ, radial
/// velocity / max velocity, SNR dB / 50, log10(crop scale + 1) / 5]` (`scale`: what
/// [`rad_crop`] returned).
pub fn radar_geometry(h: &RadCubeHeader, d: &RadarDetection, scale: f32) -> [f32; GEOMETRY_LEN] {
    let max_range = (h.range_bins as f32 * h.range_resolution_m).max(1e-6);
    let max_vel = (h.doppler_bins as f32 / 2.0 * h.velocity_resolution_mps).max(1e-6);
    let g = [
        d.range_m / max_range,
        d.azimuth_rad.sin(),
        d.velocity_mps / max_vel,
        d.snr_db / 50.0,
        (scale.max(0.0) + 1.0).log10() / 5.0,
    ];
    g.map(|x| if x.is_finite() { x } else { 0.0 })
}

/// `[cfd]` table of the detector config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadarBranchConfig {
    /// The radar branch model (`models/cfd_radar.onnx`); relative to the detector TOML.
    pub model: PathBuf,
    /// The ONNX Runtime library (default: `ORT_DYLIB_PATH`, then `.venv`).
    #[serde(default)]
    pub onnxruntime: Option<PathBuf>,
    /// ONNX Runtime intra-op threads (0 = its default, all cores).
    #[serde(default = "one")]
    pub intra_threads: usize,
}

fn one() -> usize {
    1
}

/// Errors of loading the branch.
#[derive(Debug, thiserror::Error)]
pub enum RadarBranchError {
    /// ONNX Runtime could not be found or loaded.
    #[error(transparent)]
    Runtime(#[from] rcmot_onnx::InitError),
    /// The model could not be loaded, or has another signature.
    #[error(transparent)]
    Model(#[from] rcmot_onnx::ModelError),
}

/// The radar branch, loaded once.
#[derive(Debug)]
pub struct RadarBranch {
    model: rcmot_onnx::Model,
    doppler_bins: usize,
    crops: Vec<f32>,
    geometry: Vec<f32>,
    out: Vec<f32>,
    /// Runs that failed (the frame's features are zeroed: the head then pairs nothing).
    pub failed_runs: u64,
}

impl RadarBranch {
    /// Loads ONNX Runtime (once per process) and the model, and checks its signature: `rad_crop`
    /// `[N, 2, 8, 8, D]` (D read from the model), `radar_geometry` `[N, 5]`, `embedding`
    /// `[N, 128]`. A model of another layout is refused with the reason.
    pub fn load(cfg: &RadarBranchConfig) -> Result<Self, RadarBranchError> {
        let rt = rcmot_onnx::init_default(cfg.onnxruntime.as_deref())?;
        let opts = rcmot_onnx::ModelOptions {
            intra_threads: cfg.intra_threads,
            ..Default::default()
        };
        let model = rcmot_onnx::Model::load(&rt, &cfg.model, &opts)?;
        // [N, 2 (re/im), range, azimuth, D]: D (every Doppler bin) is read from the model.
        let crop = model.f32_input_shape(
            CROP_INPUT,
            &[
                Some(2),
                Some(CROP_RANGE as i64),
                Some(CROP_AZIMUTH as i64),
                None,
            ],
        )?;
        let d = crop[4] as usize;
        model.f32_input_shape(GEOMETRY_INPUT, &[Some(GEOMETRY_LEN as i64)])?;
        model.check_output_last_dim(EMBEDDING_OUTPUT, FEATURE_DIM as i64)?;
        let mut b = Self {
            model,
            doppler_bins: d,
            crops: vec![0.0; MAX_RADAR_DETECTIONS * crop_len(d)],
            geometry: vec![0.0; MAX_RADAR_DETECTIONS * GEOMETRY_LEN],
            out: vec![0.0; MAX_RADAR_DETECTIONS * FEATURE_DIM],
            failed_runs: 0,
        };
        // A warm-up run now (ONNX Runtime's first run is slow), which also proves the model runs.
        let cl = crop_len(d);
        b.model.run2_f32_views(
            (
                CROP_INPUT,
                &[1, 2, CROP_RANGE, CROP_AZIMUTH, d],
                &b.crops[..cl],
            ),
            (
                GEOMETRY_INPUT,
                &[1, GEOMETRY_LEN],
                &b.geometry[..GEOMETRY_LEN],
            ),
            EMBEDDING_OUTPUT,
            &mut b.out,
        )?;
        Ok(b)
    }

    /// Doppler bins the model was trained for.
    pub fn doppler_bins(&self) -> usize {
        self.doppler_bins
    }

    /// Replaces the feature of every detection of `dets` with its embedding (one batched run).
    /// A cube with another Doppler size than the model's is an error naming both.
    pub fn embed(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        dets: &mut RadarDetections,
    ) -> Result<(), String> {
        if h.doppler_bins as usize != self.doppler_bins {
            return Err(format!(
                "the CFD radar branch {} was trained on {} Doppler bins; the cube has {}",
                self.model.path().display(),
                self.doppler_bins,
                h.doppler_bins
            ));
        }
        let n = dets.as_slice().len().min(MAX_RADAR_DETECTIONS);
        if n == 0 {
            return Ok(());
        }
        let cl = crop_len(self.doppler_bins);
        for (k, d) in dets.as_slice().iter().take(n).enumerate() {
            let (r, a) = peak_cell(h, d);
            let scale = rad_crop(h, cube, r, a, &mut self.crops[k * cl..(k + 1) * cl]);
            self.geometry[k * GEOMETRY_LEN..(k + 1) * GEOMETRY_LEN]
                .copy_from_slice(&radar_geometry(h, d, scale));
        }
        let res = self.model.run2_f32_views(
            (
                CROP_INPUT,
                &[n, 2, CROP_RANGE, CROP_AZIMUTH, self.doppler_bins],
                &self.crops[..n * cl],
            ),
            (
                GEOMETRY_INPUT,
                &[n, GEOMETRY_LEN],
                &self.geometry[..n * GEOMETRY_LEN],
            ),
            EMBEDDING_OUTPUT,
            &mut self.out,
        );
        let ok = matches!(res, Ok(len) if len >= n * FEATURE_DIM);
        if !ok {
            self.failed_runs += 1;
            tracing::warn!(result = ?res.err(), n, "CFD radar branch run failed");
        }
        rcmot_onnx::scatter_rows(
            &self.out,
            ok,
            dets.as_mut_slice()
                .iter_mut()
                .take(n)
                .map(|d| &mut d.feature[..]),
        );
        Ok(())
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        self.model.path()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(r: u32, a: u32, d: u32) -> RadCubeHeader {
        RadCubeHeader {
            range_bins: r,
            azimuth_bins: a,
            doppler_bins: d,
            range_resolution_m: 0.2,
            velocity_resolution_mps: 0.1,
            ..RadCubeHeader::default()
        }
    }

    #[test]
    fn the_crop_is_centred_on_the_peak_normalised_and_zero_outside_the_cube() {
        let h = header(32, 64, 4);
        let mut cube = vec![C32 { re: 0.0, im: 0.0 }; h.len()];
        cube[h.index(10, 20, 2)] = C32 { re: 4.0, im: -2.0 };
        cube[h.index(9, 16, 1)] = C32 { re: 1.0, im: 0.0 };
        let mut out = vec![0f32; crop_len(4)];
        let s = rad_crop(&h, &cube, 10, 20, &mut out);
        assert_eq!(s, 4.0);
        let plane = CROP_RANGE * CROP_AZIMUTH * 4;
        // Peak at crop (4, 4); the other cell at (3, 3) (one range bin, one azimuth step).
        assert_eq!(out[(4 * CROP_AZIMUTH + 4) * 4 + 2], 1.0);
        assert_eq!(out[plane + (4 * CROP_AZIMUTH + 4) * 4 + 2], -0.5);
        assert_eq!(out[(3 * CROP_AZIMUTH + 3) * 4 + 1], 0.25);
        // At the cube's corner, the cells outside are zero and nothing panics.
        let s = rad_crop(&h, &cube, 0, 0, &mut out);
        assert_eq!(s, 0.0);
        assert!(out.iter().all(|&x| x == 0.0));
        rad_crop(&h, &cube, 31, 63, &mut out);
    }

    #[test]
    fn the_peak_cell_inverts_the_bin_conventions() {
        let h = header(256, 256, 64);
        let d = RadarDetection {
            range_m: 10.0,
            azimuth_rad: 0.25f32.asin(),
            ..RadarDetection::ZERO
        };
        assert_eq!(peak_cell(&h, &d), (50, 160));
        let g = radar_geometry(&h, &d, 0.0);
        assert!((g[0] - 10.0 / 51.2).abs() < 1e-6 && (g[1] - 0.25).abs() < 1e-6);
        let bad = RadarDetection {
            range_m: f32::NAN,
            ..RadarDetection::ZERO
        };
        assert_eq!(peak_cell(&h, &bad), (0, 128));
        assert!(
            radar_geometry(&h, &bad, f32::NAN)
                .iter()
                .all(|x| x.is_finite())
        );
    }
}
