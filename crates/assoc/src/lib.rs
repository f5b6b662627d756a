//! Radar–camera association shared by the calibrator (`rcmot-calibrate`) and the tracker
//! (`rcmot-track`), and by the evaluator (`rcmot-eval`) for its optimal matching:
//!
//! - [`lsap`]: optimal linear sum assignment (allocation-free after construction).
//! - [`cfd`]: the Common Feature Discriminator — [`cfd::FrameView`] (one time-aligned radar and
//!   camera frame), [`cfd::ScoreMatrix`], the [`cfd::CommonFeatureDiscriminator`] trait,
//!   [`cfd::match_unique`] and the calibration-free [`cfd::BuiltinCfd`].
//! - [`pairing`]: the radar–camera frame pairer ([`pairing::FrameRing`]: nearest frame in time
//!   within a tolerance) of the tracker and the calibrator.
//! - [`clutter`]: the static-clutter map ([`clutter::ClutterMap`]) of the tracker and the CFD.
//!
//! Process crates are leaves: what two of them share lives here, never in one of them.
//!
//! ```
//! use rcmot_assoc::lsap::Lsap;
//! let mut lsap = Lsap::with_capacity(2, 2);
//! assert_eq!(lsap.solve(2, 2, &[1.0, 0.0, 0.0, 1.0]).unwrap(), &[1, 0]);
//! ```

// `!(x > 0.0)` is used on purpose: it also rejects NaN, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The CFD works on small parallel fixed-size arrays indexed together.
#![allow(clippy::needless_range_loop)]

pub mod cfd;
pub mod clutter;
pub mod lsap;
#[cfg(feature = "onnx")]
pub mod onnx_cfd;
pub mod pairing;
