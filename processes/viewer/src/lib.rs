//! `rcmot-viewer`: a live view of a running pipeline.
//!
//! A plain iceoryx2 subscriber (it never back-pressures the pipeline: every service it reads is
//! safe-overflow, and it only holds a sample while converting it) to the track lists, the radar
//! and camera detections, the calibration, the RA power map and the camera frames. It serves on
//! one local TCP port (default `127.0.0.1:8765`):
//!
//! - the **Foxglove WebSocket protocol** v1 ([`foxglove`]), JSON encoding with Foxglove
//!   well-known schemas ([`scene`]): `foxglove.SceneUpdate` for tracks and detections in the radar
//!   ground frame, `foxglove.CompressedImage` for the camera and the RA heatmap,
//!   `foxglove.ImageAnnotations` for the camera boxes;
//! - a self-contained **web page** (`web/index.html`, embedded with `include_str!`, no CDN) that
//!   speaks the same protocol and draws the camera with boxes, the RA heatmap and a bird's-eye
//!   view of the tracks with ids, classes and trails ([`server`]).
//!
//! What is sent is rate-limited (images at most `--image-fps`, downscaled to `--image-max-width`,
//! encoded on a worker thread; tracks every frame) and every client has a bounded queue: a slow
//! browser loses messages (counted), never slows the receive loop ([`server::Hub`]).
//!
//! ```
//! use rcmot_viewer::foxglove::{Channel, message_data};
//! let frame = message_data(7, 42, b"{}");
//! assert_eq!(frame[0], 1); // opcode: message data
//! assert_eq!(u32::from_le_bytes(frame[1..5].try_into().unwrap()), 7);
//! assert_eq!(Channel::TracksFusion.topic(), "/tracks/fusion");
//! ```

#![warn(missing_docs)]

pub mod foxglove;
pub mod node;
pub mod picture;
pub mod scene;
pub mod server;

pub use node::{Viewer, ViewerConfig, ViewerError};
pub use server::{Hub, HubStats, Server, ServerError};
