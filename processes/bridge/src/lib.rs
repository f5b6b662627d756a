//! `rcmot-bridge`: rcmot's iceoryx2 services to and from Zenoh (docs/fleet.md).
//!
//! - **export** (on a rig): subscribes to the configured local services (`tracks/fusion`, ...)
//!   and publishes each sample on `rcmot/<site>/<rig>/<channel>` in the [`rcmot_net::wire`]
//!   format, plus a `health` summary once a period.
//! - **import** (on a server): subscribes to one rig's key expressions and publishes every
//!   sample into the same service names of a local iceoryx2 namespace, so the recorder, the
//!   viewer or any other consumer runs on a remote rig's data unchanged.
//! - **router**: a Zenoh router (the site server's), with TLS, user/password authentication and
//!   access control from the `[zenoh]` section.
//!
//! The iceoryx2 side never waits for the network: samples go through a bounded [`Pool`] of
//! preallocated buffers; when it is empty (the network is slower than the pipeline) the sample
//! is dropped and counted, and the pipeline is not back-pressured. Zenoh publishers use
//! `CongestionControl::Drop`. The per-sample path on the iceoryx2 side allocates nothing (it
//! copies the sample's used bytes into a pooled buffer); the Zenoh thread hands each message to
//! Zenoh as a copy of that buffer (Zenoh owns its payloads).

#![warn(missing_docs)]

pub mod export;
pub mod import;
#[cfg(feature = "zenoh")]
pub mod net;

use rcmot_config::{Invalid, Validate};
use rcmot_net::{Channel, ZenohSection, keys};
use serde::{Deserialize, Serialize};

/// What a bridge process does.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Local iceoryx2 → Zenoh (a rig).
    #[default]
    Export,
    /// Zenoh → local iceoryx2 (a server, one process per rig).
    Import,
    /// A Zenoh router (the server).
    Router,
}

fn default_queue() -> usize {
    64
}
fn default_health_ms() -> u64 {
    1000
}
fn default_channels() -> Vec<String> {
    vec![
        Channel::TracksFusion.name().to_owned(),
        Channel::Health.name().to_owned(),
    ]
}

/// The `[bridge]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeSection {
    /// `export` (default), `import` or `router`.
    #[serde(default)]
    pub direction: Direction,
    /// Site name (key expressions `rcmot/<site>/...`).
    #[serde(default)]
    pub site: String,
    /// Rig name: this rig (export) or the rig to import.
    #[serde(default)]
    pub rig: String,
    /// Channels: `tracks/fusion`, `tracks/radar`, `tracks/camera`, `radar_detections`,
    /// `camera_detections`, `calibration`, `health` (default: `tracks/fusion` and `health`).
    #[serde(default = "default_channels")]
    pub channels: Vec<String>,
    /// Samples in flight between the iceoryx2 side and the Zenoh side; more are dropped
    /// (counted), never waited for.
    #[serde(default = "default_queue")]
    pub queue_samples: usize,
    /// Period of the `health` summary (ms).
    #[serde(default = "default_health_ms")]
    pub health_period_ms: u64,
    /// Added to this host's wall clock in everything the bridge stamps (ms). 0 in a
    /// deployment; the fault tests set it to play a rig whose clock is off.
    #[serde(default)]
    pub clock_offset_ms: i64,
}

impl Default for BridgeSection {
    fn default() -> Self {
        Self {
            direction: Direction::Export,
            site: String::new(),
            rig: String::new(),
            channels: default_channels(),
            queue_samples: default_queue(),
            health_period_ms: default_health_ms(),
            clock_offset_ms: 0,
        }
    }
}

/// A bridge config file: `[bridge]` and `[zenoh]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// What to bridge.
    #[serde(default)]
    pub bridge: BridgeSection,
    /// How to reach Zenoh.
    #[serde(default)]
    pub zenoh: ZenohSection,
}

impl BridgeConfig {
    /// The parsed channels (validated by [`Validate`]).
    pub fn channels(&self) -> Vec<Channel> {
        let mut out: Vec<Channel> = self
            .bridge
            .channels
            .iter()
            .filter_map(|c| Channel::parse(c).ok())
            .collect();
        out.sort();
        out.dedup();
        out
    }
}

impl Validate for BridgeConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.zenoh.validate().map_err(|e| e.within("zenoh"))?;
        let b = &self.bridge;
        if b.direction == Direction::Router {
            return Ok(());
        }
        keys::validate_name("site", &b.site)
            .map_err(|e| Invalid::new("bridge.site", e.to_string()))?;
        keys::validate_name("rig", &b.rig)
            .map_err(|e| Invalid::new("bridge.rig", e.to_string()))?;
        if b.channels.is_empty() {
            return Err(Invalid::new("bridge.channels", "empty: nothing to bridge"));
        }
        for (i, c) in b.channels.iter().enumerate() {
            Channel::parse(c)
                .map_err(|e| Invalid::new(format!("bridge.channels[{i}]"), e.to_string()))?;
        }
        if !(1..=4096).contains(&b.queue_samples) {
            return Err(Invalid::new(
                "bridge.queue_samples",
                format!("must be 1..=4096, got {}", b.queue_samples),
            ));
        }
        if !(10..=60_000).contains(&b.health_period_ms) {
            return Err(Invalid::new(
                "bridge.health_period_ms",
                format!("must be 10..=60000, got {}", b.health_period_ms),
            ));
        }
        if b.clock_offset_ms.abs() > 86_400_000 {
            return Err(Invalid::new(
                "bridge.clock_offset_ms",
                "more than a day: not a clock error this bridge plays",
            ));
        }
        Ok(())
    }
}

/// A message in flight: the channel and its encoded bytes.
#[derive(Debug)]
pub struct Message {
    /// Channel.
    pub channel: Channel,
    /// Encoded bytes ([`rcmot_net::wire`]), in a pooled buffer.
    pub bytes: Vec<u8>,
}

/// A bounded pool of preallocated message buffers and the queue between the two sides: the
/// producer takes a free buffer ([`Pool::take`], never blocks; `None` = full, drop the sample),
/// fills it and [`Pool::send`]s it; the consumer receives it and [`Pool::give_back`]s the
/// buffer.
#[derive(Debug, Clone)]
pub struct Pool {
    free_tx: crossbeam_channel::Sender<Vec<u8>>,
    free_rx: crossbeam_channel::Receiver<Vec<u8>>,
    full_tx: crossbeam_channel::Sender<Message>,
    full_rx: crossbeam_channel::Receiver<Message>,
}

impl Pool {
    /// `n` buffers of `capacity` bytes each.
    pub fn new(n: usize, capacity: usize) -> Self {
        let (free_tx, free_rx) = crossbeam_channel::bounded(n);
        let (full_tx, full_rx) = crossbeam_channel::bounded(n);
        for _ in 0..n {
            let _ = free_tx.try_send(Vec::with_capacity(capacity));
        }
        Self {
            free_tx,
            free_rx,
            full_tx,
            full_rx,
        }
    }

    /// A free buffer, or None when every buffer is in flight (never blocks).
    pub fn take(&self) -> Option<Vec<u8>> {
        self.free_rx.try_recv().ok()
    }

    /// Queues a filled buffer (never blocks: the queue holds as many as the pool has).
    pub fn send(&self, m: Message) {
        if let Err(e) = self.full_tx.try_send(m) {
            // Cannot happen (as many queue slots as buffers); keep the buffer anyway.
            self.give_back(e.into_inner().bytes);
        }
    }

    /// The next queued message, waiting at most `timeout`.
    pub fn recv(&self, timeout: std::time::Duration) -> Option<Message> {
        self.full_rx.recv_timeout(timeout).ok()
    }

    /// Returns a buffer to the pool.
    pub fn give_back(&self, mut bytes: Vec<u8>) {
        bytes.clear();
        let _ = self.free_tx.try_send(bytes);
    }

    /// Messages queued now.
    pub fn queued(&self) -> usize {
        self.full_rx.len()
    }
}

/// Largest encoded message of any channel (the pool's buffer size).
pub fn max_message_len() -> usize {
    use rcmot_net::wire::max_message_len as m;
    [
        m::<shm_types::Tracks>(),
        m::<shm_types::RadarDetections>(),
        m::<shm_types::CameraDetections>(),
        m::<shm_types::Calibration>(),
    ]
    .into_iter()
    .max()
    .unwrap_or(0)
    .max(4096)
}

/// p50, p99 and max of `h` in milliseconds (None when empty).
pub fn summary_ms(h: &hdrhistogram::Histogram<u64>) -> Option<[f64; 3]> {
    if h.is_empty() {
        return None;
    }
    Some([
        h.value_at_quantile(0.5) as f64 * 1e-6,
        h.value_at_quantile(0.99) as f64 * 1e-6,
        h.max() as f64 * 1e-6,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_checks_name_the_field() {
        let bad = |t: &str| {
            rcmot_config::parse::<BridgeConfig>(t, "bridge.toml")
                .unwrap_err()
                .to_string()
        };
        let zen = "[zenoh]\nconnect = [\"tcp/127.0.0.1:7447\"]\n";
        assert_eq!(
            bad(&format!("[bridge]\nsite = \"s\"\nrig = \"a/b\"\n{zen}")),
            "bridge.toml: bridge.rig: rig \"a/b\": use 1 to 32 characters of A-Z a-z 0-9 _ -"
        );
        assert!(
            bad(&format!(
                "[bridge]\nsite = \"s\"\nrig = \"r\"\nchannels = [\"adc\"]\n{zen}"
            ))
            .contains("bridge.channels[0]")
        );
        assert!(
            bad(&format!(
                "[bridge]\nsite = \"s\"\nrig = \"r\"\nqueue_samples = 0\n{zen}"
            ))
            .contains("bridge.queue_samples")
        );
        assert!(bad("[bridge]\nsite = \"s\"\nrig = \"r\"\n").contains("zenoh.connect"));
        assert!(
            bad("[bridge]\nsite = \"s\"\nrgi = \"r\"\n")
                .starts_with("bridge.toml:3:1: unknown field `rgi`")
        );
        let ok: BridgeConfig =
            rcmot_config::parse(&format!("[bridge]\nsite = \"s\"\nrig = \"r\"\n{zen}"), "b")
                .unwrap();
        assert_eq!(ok.channels(), vec![Channel::TracksFusion, Channel::Health]);
    }

    #[test]
    fn pool_never_blocks_and_bounds() {
        let p = Pool::new(2, 16);
        let a = p.take().unwrap();
        let b = p.take().unwrap();
        assert!(p.take().is_none(), "a third buffer: the pool is bounded");
        p.send(Message {
            channel: Channel::TracksFusion,
            bytes: a,
        });
        p.give_back(b);
        let m = p.recv(std::time::Duration::from_millis(10)).unwrap();
        p.give_back(m.bytes);
        assert!(p.take().is_some() && p.take().is_some());
    }
}
