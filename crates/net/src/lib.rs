//! rcmot between hosts: what a rig's bridge and the site's fleet share.
//!
//! - [`wire`]: the documented, versioned wire format of rcmot messages (fixed-layout bytes with
//!   the type name and version carried alongside); a version mismatch is refused naming both.
//! - [`keys`]: key expressions `rcmot/<site>/<rig>/<channel>` and the channels a bridge carries.
//! - [`config`]: the `[zenoh]` section (mode, endpoints, TLS, user/password, access control)
//!   and rig poses in the site frame.
//! - `session` (feature `zenoh`): a Zenoh session opened from a `[zenoh]` section.
//!
//! The wire format and configs build without Zenoh, so `rcmot validate` and the fleet's
//! algorithm do not pull it in.

#![warn(missing_docs)]

pub mod config;
pub mod health;
pub mod keys;
#[cfg(feature = "zenoh")]
pub mod session;
pub mod wire;

pub use config::{Mode, RigPose, ZenohSection};
pub use keys::{Channel, KeyError};
pub use wire::{Envelope, WireError, WireType};
