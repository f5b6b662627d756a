//! rcmot's MCAP recordings: what `rcmot-recorder` writes, `rcmot play` republishes, `rcmot
//! export-mcap` converts simulator recordings into, and `rcmot replay` / `rcmot eval` read.
//!
//! - [`channels`]: one channel per recorded iceoryx2 service, topic `/rcmot/<service>`,
//!   message encoding `rcmot.raw` (the exact shared-memory bytes: header, then slice
//!   elements), schema named after the header's versioned iceoryx2 type name
//!   (`rcmot.Tracks.v1`), so replay is exact and a layout change is refused.
//! - [`foxglove`]: derived Foxglove channels (JSON): images, the RA heatmap, scene updates,
//!   the camera pose ([`pose`]: from a calibration and the camera intrinsics).
//! - [`write::RecordingWriter`] and [`read::Recording`] (a checked reader: truncation and
//!   corruption are reported with the file and the byte offset; a schema this binary does not
//!   read is refused naming both versions).
//!
//! Times: `log_time` = when the message was published, `publish_time` = the capture time of
//! its sensor frame, both on the recorder's wall clock (monotonic + the `clock_offset_ns` of
//! the `rcmot.recording` metadata); the rcmot bytes keep the pipeline's monotonic stamps.
//!
//! ```
//! use rcmot_mcap::{RcmotChannel, read::Recording, write::RecordingWriter, channels::value_bytes};
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("r.mcap");
//! let mut w = RecordingWriter::create(&path, "doc", 0, &Default::default()).unwrap();
//! let t = shm_types::Tracks::EMPTY;
//! w.write_rcmot(RcmotChannel::TracksFusion, 2, 1, value_bytes(&t)).unwrap();
//! w.finish().unwrap();
//! let r = Recording::open(&path).unwrap();
//! assert_eq!(r.messages_of(RcmotChannel::TracksFusion).count(), 1);
//! ```

#![warn(missing_docs)]

pub mod channels;
pub mod foxglove;
pub mod play;
pub mod pose;
pub mod read;
pub mod write;

pub use channels::RcmotChannel;

/// True for a path with the `.mcap` extension (any case): how commands that take a recording
/// directory or an MCAP file tell them apart.
pub fn is_mcap(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}
pub use read::{ReadError, Recording};
pub use write::{RecordingWriter, WriteError};
