//! Radar, camera and fusion multi-object trackers (the logic of process `rcmot-track`, no IPC).
//!
//! - [`kalman`]: constant-velocity Kalman filter in the radar ground plane, `dt` from timestamps.
//! - [`tracker`]: one tracker — `update` in phases predict → gate → assign → lifecycle →
//!   birth, the gate maths in module `gate`; gated optimal assignment (LSAP from [`rcmot_assoc::lsap`]) with
//!   the category-consistency check, M-of-N confirmation, deletion, class vote.
//! - [`fusion`]: measurements from detections and the paper's two-stage radar–camera fusion
//!   (CFD score > 0.8 first, then distance).
//! - [`node`]: [`TrackNode`] — the three trackers driven by radar frames paired with the nearest
//!   camera frame, falling back to one sensor when the other stops.
//!
//! Nothing allocates per update after construction (`tests/track_alloc.rs` proves it).
//!
//! ```
//! use rcmot_track::{TrackConfig, TrackNode};
//! use shm_types::{Calibration, CameraDetection, CameraDetections, ObjectClass, Tracks};
//! let mut node = TrackNode::new(TrackConfig::default()).unwrap();
//! // Camera only (the radar never sends): identity homography image (u, v) → radar (x, y).
//! node.on_calibration(&Calibration { epoch: 1, upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.], ..Default::default() });
//! let mut cam = Box::new(CameraDetections::EMPTY);
//! let mut out = Box::new([Tracks::EMPTY; 3]);
//! for i in 0..6u64 {
//!     let t = 1 + i * 33_333_333;
//!     cam.clear();
//!     cam.frame.t_capture_ns = t;
//!     cam.push(CameraDetection::from_box(ObjectClass::Car, 0.9, [1.0, 5.0, 3.0, 12.0]));
//!     node.on_camera(&cam, t);
//!     while node.poll(t + 150_000_000, &mut out) {}
//! }
//! let fused = out[2].as_slice();
//! assert_eq!(fused.len(), 1);
//! // The car's centre lies `priors.camera_depth_m.car_m` beyond its box's ground point (2, 12).
//! let k = (148f32.sqrt() + TrackConfig::default().priors.camera_depth_m.car_m) / 148f32.sqrt();
//! assert!((fused[0].x_m - 2.0 * k).abs() < 1e-3 && (fused[0].y_m - 12.0 * k).abs() < 1e-3);
//! assert_eq!(fused[0].class, ObjectClass::Car as u8);
//! assert_ne!(out[2].flags & Tracks::FLAG_RADAR_MISSING, 0);
//! ```

/// The static-clutter map moved to `rcmot-assoc` (one map for the tracker and the CFD);
/// re-exported so `rcmot_track::clutter::*` keeps working.
pub use rcmot_assoc::clutter;
pub mod config;
pub mod fusion;
pub(crate) mod gate;
pub mod kalman;
pub mod node;
pub mod stage;
pub mod tracker;
pub mod view;

pub use config::{
    BirthConfig, CameraNoise, ClassPriors, ClusterConfig, ClutterConfig, DepthOffsets,
    FusionConfig, GateConfig, LifecycleConfig, MergeConfig, MotionConfig, PairingConfig,
    RadarNoise, StaticTracksConfig, TrackConfig, TrackConfigError,
};
pub use fusion::{Fuser, NoCfd};
pub use node::{TrackNode, TrackNodeStats};
pub use rcmot_assoc::cfd::{BuiltinCfd, CommonFeatureDiscriminator, FrameView};

/// The learned CFD head at `path` for fusion stage 1 ([`TrackNode::set_cfd`]); a missing or
/// mismatched model is an error naming it.
pub fn load_onnx_cfd(
    path: &std::path::Path,
) -> Result<Box<dyn CommonFeatureDiscriminator + Send>, String> {
    #[cfg(feature = "onnx")]
    {
        Ok(Box::new(rcmot_assoc::onnx_cfd::load_head(path)?))
    }
    #[cfg(not(feature = "onnx"))]
    {
        Err(format!(
            "{}: the learned CFD needs rcmot-track built with its `onnx` feature",
            path.display()
        ))
    }
}
pub use tracker::{IDS_PER_GENERATION, MAX_MEASUREMENTS, Measurement, Tracker, id_base};
pub use view::CameraView;
