//! The Zenoh side of the bridge (feature `zenoh`).
//!
//! - [`Sender`]: a thread that takes queued messages from the [`Pool`], stamps their send time
//!   and `put`s them on their key expression (`CongestionControl::Drop`, express), then gives the
//!   buffer back. A slow or absent network costs dropped samples at the pool, never a wait on
//!   the iceoryx2 side.
//! - [`Receiver`]: subscribers whose callbacks (Zenoh's threads) copy each message into a
//!   pooled buffer and queue it for the iceoryx2 side; a full pool drops the message (counted).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hdrhistogram::Histogram;
use rcmot_net::Channel;
use rcmot_net::keys;
use rcmot_net::wire;
use shm_types::wall_ns;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

use crate::{Message, Pool};

/// Errors of the Zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// Declaring a publisher or subscriber failed.
    #[error("declaring the {what} on {key}: {reason}")]
    Declare {
        /// `publisher` or `subscriber`.
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's message.
        reason: String,
    },
}

/// Offset of `stage_publish_ns[Stage::Track]` in a track list's payload.
const TRACK_STAMP_AT: usize = 24 + 8 * shm_types::Stage::Track as usize;

/// Counters of the sending thread.
#[derive(Debug, Default)]
pub struct SendStats {
    /// Published per channel, in [`Channel::ALL`] order.
    pub published: [AtomicU64; Channel::ALL.len()],
    /// `put` failures.
    pub errors: AtomicU64,
    /// Tracks published on the rig → handed to Zenoh (ns).
    pub bridge_hop: Mutex<Option<Histogram<u64>>>,
}

fn channel_index(c: Channel) -> usize {
    Channel::ALL.iter().position(|x| *x == c).unwrap_or(0)
}

/// The sending thread of an exporting bridge.
#[derive(Debug)]
pub struct Sender {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Its counters.
    pub stats: Arc<SendStats>,
}

impl Sender {
    /// Declares a publisher per channel on `rcmot/<site>/<rig>/<channel>` and starts the thread.
    /// `clock_offset_ms` is added to the send stamps (as the iceoryx2 side does).
    pub fn start(
        session: &zenoh::Session,
        site: &str,
        rig: &str,
        channels: &[Channel],
        pool: Pool,
        clock_offset_ms: i64,
    ) -> Result<Self, NetError> {
        let mut publishers = Vec::new();
        for &c in channels {
            let key = keys::rig_key(site, rig, c);
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .priority(if c == Channel::Health {
                    Priority::Data
                } else {
                    Priority::DataHigh
                })
                .express(true)
                .wait()
                .map_err(|e| NetError::Declare {
                    what: "publisher",
                    key,
                    reason: e.to_string(),
                })?;
            publishers.push((c, p));
        }
        let stats = Arc::new(SendStats {
            bridge_hop: Mutex::new(Some(
                Histogram::new_with_bounds(1, rcmot_ipc::HIST_MAX_NS, 2)
                    .expect("static histogram bounds are valid"),
            )),
            ..Default::default()
        });
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stop, stats) = (stop.clone(), stats.clone());
            std::thread::Builder::new()
                .name("zenoh-send".into())
                .spawn(move || {
                    let offset_ns = clock_offset_ms.saturating_mul(1_000_000);
                    while !stop.load(Ordering::Relaxed) || pool.queued() > 0 {
                        let Some(mut m) = pool.recv(Duration::from_millis(20)) else {
                            continue;
                        };
                        let Some((_, p)) = publishers.iter().find(|(c, _)| *c == m.channel) else {
                            pool.give_back(m.bytes);
                            continue;
                        };
                        let t_sent = wall_ns().saturating_add_signed(offset_ns);
                        if m.channel != Channel::Health && m.bytes.len() >= wire::ENVELOPE_LEN {
                            m.bytes[24..32].copy_from_slice(&t_sent.to_le_bytes());
                            hop(&stats, &m.bytes, t_sent);
                        }
                        match p.put(m.bytes.as_slice()).wait() {
                            Ok(()) => {
                                stats.published[channel_index(m.channel)]
                                    .fetch_add(1, Ordering::Relaxed);
                            }
                            Err(e) => {
                                stats.errors.fetch_add(1, Ordering::Relaxed);
                                tracing::debug!(error = %e, "zenoh put failed");
                            }
                        }
                        pool.give_back(m.bytes);
                    }
                })
                .expect("spawning the zenoh sender thread")
        };
        Ok(Self {
            stop,
            thread: Some(thread),
            stats,
        })
    }

    /// Published count per channel of `channels`.
    pub fn published(&self, channels: &[Channel]) -> Vec<u64> {
        channels
            .iter()
            .map(|c| self.stats.published[channel_index(*c)].load(Ordering::Relaxed))
            .collect()
    }

    /// Sends what is queued and stops the thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Records the rig's bridge hop (tracks published → put) of a track-list message.
fn hop(stats: &SendStats, bytes: &[u8], t_sent_wall: u64) {
    let Ok(h) = wire::peek(bytes) else { return };
    if !h.type_name.starts_with("rcmot.Tracks.") || h.payload.len() < TRACK_STAMP_AT + 8 {
        return;
    }
    let mut a = [0u8; 8];
    a.copy_from_slice(&h.payload[TRACK_STAMP_AT..TRACK_STAMP_AT + 8]);
    let t_pub = u64::from_le_bytes(a);
    if t_pub == 0 {
        return;
    }
    let pub_wall = t_pub.saturating_add_signed(h.envelope.clock_offset_ns);
    if let Ok(mut g) = stats.bridge_hop.lock()
        && let Some(hist) = g.as_mut()
    {
        let _ = hist.record(t_sent_wall.saturating_sub(pub_wall).max(1));
    }
}

/// Subscribers of an importing bridge (or any consumer of one rig's channels).
#[derive(Debug)]
pub struct Receiver {
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Messages dropped because the pool was full.
    pub dropped: Arc<AtomicU64>,
    /// Messages received.
    pub received: Arc<AtomicU64>,
}

impl Receiver {
    /// Subscribes to `rcmot/<site>/<rig>/<channel>` for each channel; messages go into `pool`.
    pub fn start(
        session: &zenoh::Session,
        site: &str,
        rig: &str,
        channels: &[Channel],
        pool: Pool,
    ) -> Result<Self, NetError> {
        let dropped = Arc::new(AtomicU64::new(0));
        let received = Arc::new(AtomicU64::new(0));
        let mut subs = Vec::new();
        for &c in channels {
            let key = keys::rig_key(site, rig, c);
            let (pool, dropped, received) = (pool.clone(), dropped.clone(), received.clone());
            let s = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    received.fetch_add(1, Ordering::Relaxed);
                    let Some(mut buf) = pool.take() else {
                        dropped.fetch_add(1, Ordering::Relaxed);
                        return;
                    };
                    let bytes = sample.payload().to_bytes();
                    if bytes.len() > buf.capacity() {
                        // Larger than any rcmot message: refused here, without allocating.
                        dropped.fetch_add(1, Ordering::Relaxed);
                        pool.give_back(buf);
                        return;
                    }
                    buf.extend_from_slice(&bytes);
                    pool.send(Message {
                        channel: c,
                        bytes: buf,
                    });
                })
                .wait()
                .map_err(|e| NetError::Declare {
                    what: "subscriber",
                    key,
                    reason: e.to_string(),
                })?;
            subs.push(s);
        }
        Ok(Self {
            _subscribers: subs,
            dropped,
            received,
        })
    }
}
