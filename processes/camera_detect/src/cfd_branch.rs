//! The image branch of the learned Common Feature Discriminator (issue 17; the paper's CFD):
//! an ONNX model that turns the image crop of each camera box into the 128-d embedding the CFD
//! head (`rcmot_calibrate::onnx_cfd::OnnxCfd`, `cfd = "onnx"` in `calibrate` and `track`)
//! compares with the radar branch's embedding of the RAD crop.
//!
//! It runs where the pixels are (`camera_detect --source frames --cfd-image-model …`), on the
//! shared-memory frame in place, and writes the embedding into `CameraDetection::feature`
//! (replacing the built-in geometric feature and crop descriptor, which only the ONNX head could
//! read). Model signature (`models/cfd_image.onnx`, trained by `tools/train/cfd.py`):
//!
//! - input `image_crop` f32 `[N, 3, CROP, CROP]`: [`image_crop`] of each box, RGB in [0, 1];
//! - input `box_geometry` f32 `[N, 4]`: [`box_geometry`] of each box;
//! - output `embedding` f32 `[N, 128]`.
//!
//! The training data is cut by the same two functions (`rcmot export-cfd`), so the model sees
//! exactly what it sees live. The crops are written into reused buffers and handed to ONNX
//! Runtime as views: nothing of rcmot's is allocated or copied per frame (`tests/cfd_alloc.rs`);
//! ONNX Runtime allocates its output per run.

use rcmot_onnx::{FrameView, Model, ModelError, ModelOptions, Runtime, scatter_rows};
use shm_types::{CameraDetection, CameraDetections, FEATURE_DIM, MAX_CAMERA_DETECTIONS};
use std::path::Path;

/// Side of the square image crop (pixels of the model input).
pub const CROP: usize = 32;
/// Values of one image crop: `3 × CROP × CROP`.
pub const CROP_LEN: usize = 3 * CROP * CROP;
/// Values of one box geometry.
pub const GEOMETRY_LEN: usize = 4;
/// Input name of the crops.
pub const CROP_INPUT: &str = "image_crop";
/// Input name of the geometry.
pub const GEOMETRY_INPUT: &str = "box_geometry";
/// Output name of the embedding.
pub const EMBEDDING_OUTPUT: &str = "embedding";

/// Writes the crop of the box `[u0, v0, u1, v1]` (pixels) into `out` (`CROP_LEN` values, layout
/// `[3, CROP, CROP]`, RGB in [0, 1]): the box stretched to `CROP × CROP`, each value the
/// nearest pixel to a lattice point (any pixel format, through [`FrameView::rgb`]). Lattice
/// points outside the image (a clipped box) and a box that is not finite give 0.
pub fn image_crop(view: &FrameView<'_>, bbox: [f32; 4], out: &mut [f32]) {
    let out = &mut out[..CROP_LEN];
    out.fill(0.0);
    if bbox.iter().any(|x| !x.is_finite()) || view.width() == 0 || view.height() == 0 {
        return;
    }
    let [u0, v0, u1, v1] = bbox;
    let (du, dv) = ((u1 - u0) / CROP as f32, (v1 - v0) / CROP as f32);
    let plane = CROP * CROP;
    for y in 0..CROP {
        let v = v0 + (y as f32 + 0.5) * dv;
        if !(v >= 0.0 && v < view.height() as f32) {
            continue;
        }
        for x in 0..CROP {
            let u = u0 + (x as f32 + 0.5) * du;
            if !(u >= 0.0 && u < view.width() as f32) {
                continue;
            }
            let px = view.rgb(u as usize, v as usize);
            let k = y * CROP + x;
            for (c, p) in px.iter().enumerate() {
                out[c * plane + k] = p / 255.0;
            }
        }
    }
}

/// Where the box is in the image: `[centre u / W, bottom v / H, width / W, height / H]` (the
/// cues that tell apart two look-alike objects: bearing and distance).
pub fn box_geometry(d: &CameraDetection, width: u32, height: u32) -> [f32; GEOMETRY_LEN] {
    let (w, h) = (width.max(1) as f32, height.max(1) as f32);
    let g = [
        0.5 * (d.u0 + d.u1) / w,
        d.v1 / h,
        (d.u1 - d.u0) / w,
        (d.v1 - d.v0) / h,
    ];
    g.map(|x| if x.is_finite() { x } else { 0.0 })
}

/// The image branch, loaded once.
#[derive(Debug)]
pub struct ImageBranch {
    model: Model,
    crops: Vec<f32>,
    geometry: Vec<f32>,
    out: Vec<f32>,
    /// Runs that failed (the frame's features are zeroed: the head then pairs nothing).
    pub failed_runs: u64,
}

impl ImageBranch {
    /// Loads the model and checks its signature: the two inputs with their trailing dimensions
    /// and the `embedding` output. A model of another layout is refused with the reason.
    pub fn load(rt: &Runtime, path: &Path, opts: &ModelOptions) -> Result<Self, ModelError> {
        let model = Model::load(rt, path, opts)?;
        model.f32_input_shape(CROP_INPUT, &[Some(3), Some(CROP as i64), Some(CROP as i64)])?;
        model.f32_input_shape(GEOMETRY_INPUT, &[Some(GEOMETRY_LEN as i64)])?;
        model.check_output_last_dim(EMBEDDING_OUTPUT, FEATURE_DIM as i64)?;
        Ok(Self {
            model,
            crops: vec![0.0; MAX_CAMERA_DETECTIONS * CROP_LEN],
            geometry: vec![0.0; MAX_CAMERA_DETECTIONS * GEOMETRY_LEN],
            out: vec![0.0; MAX_CAMERA_DETECTIONS * FEATURE_DIM],
            failed_runs: 0,
        })
    }

    /// Replaces the feature of every detection of `dets` with its embedding (one batched run).
    pub fn embed(&mut self, view: &FrameView<'_>, dets: &mut CameraDetections) {
        let (w, h) = (view.width() as u32, view.height() as u32);
        let n = dets.as_slice().len().min(MAX_CAMERA_DETECTIONS);
        if n == 0 {
            return;
        }
        for (k, d) in dets.as_slice().iter().take(n).enumerate() {
            image_crop(
                view,
                [d.u0, d.v0, d.u1, d.v1],
                &mut self.crops[k * CROP_LEN..(k + 1) * CROP_LEN],
            );
            self.geometry[k * GEOMETRY_LEN..(k + 1) * GEOMETRY_LEN]
                .copy_from_slice(&box_geometry(d, w, h));
        }
        let res = self.model.run2_f32_views(
            (CROP_INPUT, &[n, 3, CROP, CROP], &self.crops[..n * CROP_LEN]),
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
            tracing::warn!(result = ?res.err(), n, "CFD image branch run failed");
        }
        scatter_rows(
            &self.out,
            ok,
            dets.as_mut_slice()
                .iter_mut()
                .take(n)
                .map(|d| &mut d.feature[..]),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{ObjectClass, PixelFormat};

    #[test]
    fn the_crop_stretches_the_box_and_zeroes_what_lies_outside_the_image() {
        // 64×48 image: left half red, right half blue.
        let (w, h) = (64usize, 48usize);
        let mut img = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let p = &mut img[(y * w + x) * 3..][..3];
                p.copy_from_slice(if x < 32 { &[255, 0, 0] } else { &[0, 0, 255] });
            }
        }
        let view = FrameView::new(&img, w, h, w * 3, PixelFormat::Rgb8).unwrap();
        let mut out = vec![0f32; CROP_LEN];
        image_crop(&view, [16.0, 0.0, 48.0, 48.0], &mut out);
        let plane = CROP * CROP;
        assert_eq!(out[0], 1.0); // top-left: red
        assert_eq!(out[2 * plane + CROP - 1], 1.0); // top-right: blue
        assert_eq!(out[CROP - 1], 0.0);
        // A box half outside the image: its left half is zero.
        image_crop(&view, [-64.0, 0.0, 64.0, 48.0], &mut out);
        assert!(out[..CROP / 2 - 1].iter().all(|&x| x == 0.0));
        assert_eq!(out[CROP / 2 + 1], 1.0);
        image_crop(&view, [f32::NAN, 0.0, 1.0, 1.0], &mut out);
        assert!(out.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn the_geometry_is_normalised_by_the_image_size() {
        let d = CameraDetection::from_box(ObjectClass::Person, 0.9, [300.0, 200.0, 340.0, 300.0]);
        let g = box_geometry(&d, 640, 480);
        assert_eq!(
            g,
            [320.0 / 640.0, 300.0 / 480.0, 40.0 / 640.0, 100.0 / 480.0]
        );
    }
}
