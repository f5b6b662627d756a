//! The `health` channel: a rig bridge's once-a-period summary (JSON, schema
//! [`HEALTH_SCHEMA`]): what it forwarded and dropped, and the latency the rig's tracks carry.
//!
//! ```
//! let h = rcmot_net::health::RigHealth { rig: "north".into(), ..Default::default() };
//! let text = serde_json::to_string(&h).unwrap();
//! assert_eq!(rcmot_net::health::RigHealth::parse(text.as_bytes()).unwrap().rig, "north");
//! ```

use serde::{Deserialize, Serialize};

/// Schema name and version of [`RigHealth`].
pub const HEALTH_SCHEMA: &str = "rcmot.RigHealth.v1";

/// One channel's counters (cumulative since the bridge started).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelCounts {
    /// Channel name.
    pub channel: String,
    /// Samples taken from iceoryx2.
    pub received: u64,
    /// Samples published on Zenoh.
    pub published: u64,
    /// Samples dropped because the bridge's queue was full (never waited for).
    pub dropped_queue: u64,
    /// Sequence numbers the iceoryx2 subscriber missed (its queue overwrote them).
    pub missed_upstream: u64,
}

/// A rig bridge's summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigHealth {
    /// Always [`HEALTH_SCHEMA`].
    pub schema: String,
    /// Site.
    pub site: String,
    /// Rig.
    pub rig: String,
    /// The bridge's wall clock at the report (ns).
    pub t_wall_ns: u64,
    /// Bridge restarts are visible as a new `started_wall_ns`.
    pub started_wall_ns: u64,
    /// Per channel.
    pub channels: Vec<ChannelCounts>,
    /// End-to-end latency of the rig's fusion tracks (frame capture → tracks published), over
    /// the last period: p50, p99, max (ms); None without tracks.
    pub tracks_e2e_ms: Option<[f64; 3]>,
    /// Bridge latency on the rig (tracks published → handed to Zenoh), last period: p50, p99,
    /// max (ms).
    pub bridge_ms: Option<[f64; 3]>,
}

impl RigHealth {
    /// Parses a report; refuses another schema naming both.
    pub fn parse(bytes: &[u8]) -> Result<Self, String> {
        let h: RigHealth =
            serde_json::from_slice(bytes).map_err(|e| format!("health report: {e}"))?;
        if h.schema != HEALTH_SCHEMA && !h.schema.is_empty() {
            return Err(format!(
                "health report schema {} received, this build reads {HEALTH_SCHEMA}",
                h.schema
            ));
        }
        Ok(h)
    }
}
