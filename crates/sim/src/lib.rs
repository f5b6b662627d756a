//! Scenario simulator: physically based FMCW radar ADC, camera detections and ground truth.
//!
//! No public recording can be downloaded here, so rcmot is developed, tested, demonstrated and
//! evaluated on simulated scenarios. The simulator renders, from a [`Scenario`] TOML:
//!
//! - the complex int16 ADC samples of every chirp of every radar frame for any TI mmWave
//!   profile (beat tone from range, Doppler phase including the TDM-MIMO slot offsets, array
//!   phase per virtual antenna of the AWR1843BOOST layout, radar equation amplitude, extended
//!   targets, pedestrian micro-Doppler, thermal noise, quantisation with saturation),
//! - camera detections at the camera's own rate from a pinhole projection of each object's 3D box
//!   with a detector error model (box noise, misses, false positives, class confusion, occlusion),
//! - ground truth per radar frame in the radar frame,
//!
//! honouring sensor outages and camera decalibration events.
//!
//! # Truth stays out of the pipeline
//! Only [`live`] ([`live::LiveRadar`], [`live::LiveCamera`]) is public by default: it hands out
//! ADC samples and `CameraDetections`, never poses, intrinsics or ground truth. The scenario
//! types, the synthesisers and the recording writer are behind the `truth` feature, which only
//! the simulator CLI, the evaluator side and tests enable; a pipeline crate that names them
//! does not build on its own (`cargo build -p <crate>`).
//!
//! ```
//! use rcmot_sim::live::LiveCamera;
//! let mut cam = LiveCamera::new("campus-street", 7).unwrap();
//! let mut dets = Box::new(shm_types::CameraDetections::EMPTY);
//! cam.frame(10, &mut dets);
//! assert!(dets.as_slice().iter().all(|d| d.u1 >= d.u0 && d.v1 >= d.v0));
//! ```

#![warn(missing_docs)]
#![cfg_attr(not(feature = "truth"), allow(dead_code, unused_imports))]

pub mod live;
#[cfg(feature = "truth")]
pub mod rng;
#[cfg(not(feature = "truth"))]
mod rng;

macro_rules! truth_mod {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[cfg(feature = "truth")]
        pub mod $name;
        #[cfg(not(feature = "truth"))]
        mod $name;
    };
}

truth_mod!(
    /// Camera projection and detector model.
    camera
);
truth_mod!(
    /// Radar ADC synthesis.
    radar
);
truth_mod!(
    /// Scenario files and presets.
    scenario
);
truth_mod!(
    /// Scene: objects to scatterers, ground truth.
    scene
);
truth_mod!(
    /// Object trajectories.
    world
);
#[cfg(feature = "truth")]
pub mod record;
/// Multi-rig sites: one world seen by several rigs, one recording per rig plus site truth.
#[cfg(feature = "truth")]
pub mod site;
/// A small deterministic truth generator for the tracker's tests and benchmarks (moved out of
/// the tracker's production library, `rcmot_track::synthetic` before).
#[cfg(feature = "truth")]
pub mod synthetic;
#[cfg(feature = "truth")]
pub mod truth_score;

#[cfg(feature = "truth")]
pub use camera::{CameraSynth, PinholeCamera};
#[cfg(feature = "truth")]
pub use radar::{RadarSynth, Scatterer};
#[cfg(feature = "truth")]
pub use record::{RecordError, RecordOptions, RecordSummary, write_recording};
#[cfg(feature = "truth")]
pub use scenario::{PRESETS, Scenario, ScenarioError};
#[cfg(feature = "truth")]
pub use scene::Scene;
