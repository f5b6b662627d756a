//! Online targetless radar–camera calibration from common features (Cheng & Cao).
//!
//! Radar and camera detections that a [`cfd::CommonFeatureDiscriminator`] judges to be the same
//! object become point pairs; the pairs of a sliding window are spread evenly over the image by
//! [`sampling::BlockSampler`], split at `v = 2/3·H` into an upper (far) and a lower (near) set, and
//! each set gives a homography from the image to the radar ground plane
//! ([`homography::Ransac`]: normalised DLT + RANSAC + Levenberg–Marquardt). The result is a
//! [`shm_types::Calibration`]. [`OnlineCalibrator`] does all of this frame by frame and detects
//! decalibration (a knocked camera) from the reprojection error of fresh pairs.
//!
//! ```
//! use rcmot_calibrate::{CalibConfig, OnlineCalibrator, PairSample};
//! // Offline fit of known pairs (image (u, v) ↔ radar (x, y)) from a synthetic pinhole camera.
//! let mut pairs = Vec::new();
//! for i in 0..40 {
//!     for j in 0..12 {
//!         let (x, y) = (-6.0 + 0.3 * i as f32, 3.0 + 1.5 * j as f32);
//!         let (u, v) = (320.0 + 400.0 * x / y, 180.0 + 800.0 / y);
//!         pairs.push(PairSample { u, v, x_m: x, y_m: y, range_m: x.hypot(y), azimuth_rad: x.atan2(y), ..Default::default() });
//!     }
//! }
//! let mut cal = OnlineCalibrator::new(CalibConfig::default()).unwrap();
//! let fit = cal.fit_pairs(&pairs, 640, 480).map_err(|e| e.to_string()).unwrap();
//! let mut c = fit.calibration;
//! c.epoch = 1;
//! let (x, y) = c.radar_from_image(360.0, 260.0).unwrap();
//! assert!((x - 1.0).abs() < 1e-3 && (y - 10.0).abs() < 1e-3);
//! ```

// `!(x > 0.0)` is used on purpose: it also rejects NaN, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The CFD works on small parallel fixed-size arrays indexed together.
#![allow(clippy::needless_range_loop)]

/// The CFD types and the built-in CFD moved to `rcmot-assoc` (shared with the tracker);
/// re-exported so `rcmot_calibrate::cfd::*` keeps working.
pub use rcmot_assoc::cfd;
pub mod homography;
pub mod node;
pub mod online;
#[cfg(feature = "onnx")]
pub use rcmot_assoc::onnx_cfd;
pub mod pairs;
pub mod persist;
pub mod sampling;

pub use cfd::{BuiltinCfd, BuiltinCfdConfig, CommonFeatureDiscriminator};
pub use online::{
    CalibConfig, ConfigError, FitError, FitReport, OnlineCalibrator, OnlineStats, PairSample,
    TargetPlane,
};
pub use persist::{load, load_if_exists, save};
