//! Telemetry: every process → supervisor, periodically, on `service_names::TELEMETRY`.
//!
//! One sample = [`TelemetryHeader`] (identity and the cumulative [`StageCounters`]) + a `[u8]`
//! payload of at most [`TELEMETRY_MAX_BYTES`]:
//!
//! ```text
//! preamble (32 bytes, little endian):
//!   magic  b"RCTL" | version u16 = 1 | count u16 | flags u32 | reserved u32
//!   interval_start_ns u64 | interval_end_ns u64            (CLOCK_MONOTONIC)
//! then `count` entries:
//!   name_len u16 | name (UTF-8) | hist_len u32 | HdrHistogram V2 serialization (hist_len bytes)
//! ```
//!
//! Histograms are **interval** histograms (reset after each send; values in nanoseconds);
//! counters are cumulative since the process started. `flags` bit 0 = final sample (process
//! shutting down), bit 1 = truncated (histograms left out for lack of room).
//!
//! ```
//! use rcmot_ipc::{LatencySet, StageCounters, telemetry};
//! let mut set = LatencySet::new();
//! let id = set.register("proc").unwrap();
//! set.record(id, 42_000);
//! let mut buf = Vec::new();
//! telemetry::encode_payload(&set, 10, 20, 0, &mut buf).unwrap();
//! let header = telemetry::header_for("radar_fft", 7, 3, 20, &StageCounters::default());
//! let report = telemetry::decode_telemetry(&header, &buf).unwrap();
//! assert_eq!(report.process, "radar_fft");
//! assert_eq!(report.histograms[0].0, "proc");
//! assert_eq!(report.histograms[0].1.len(), 1);
//! ```

use std::io::Cursor;

use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use shm_types::{
    FrameHeader, ServiceSizing, TELEMETRY_MAX_BYTES, TelemetryHeader, fixed_str, service_names,
    str_from_fixed,
};

use crate::latency::LatencySet;
use crate::node::IpcNode;
use crate::service::{
    Inbox, OpenError, PublishError, ReceiveError, SlicePublisher, SliceSubscriber,
};
use crate::stats::StageCounters;

/// Magic bytes at the start of every telemetry payload.
pub const MAGIC: [u8; 4] = *b"RCTL";
/// Payload format version.
pub const VERSION: u16 = 1;
/// Bytes of the preamble.
pub const PREAMBLE_LEN: usize = 32;
/// Flag: the process is shutting down; this is its last sample.
pub const FLAG_FINAL: u32 = 1 << 0;
/// Flag: some histograms were left out because the payload was full.
pub const FLAG_TRUNCATED: u32 = 1 << 1;

/// Errors of [`encode_payload`].
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The HdrHistogram serializer failed.
    #[error("serializing histogram {name:?}: {reason}")]
    Serialize {
        /// Histogram name.
        name: String,
        /// hdrhistogram's reason.
        reason: String,
    },
}

/// Errors of [`decode_telemetry`]; offsets are byte offsets in the payload.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than the preamble or an entry header says.
    #[error("telemetry payload truncated at byte {offset} (need {need} more bytes, field {field})")]
    Truncated {
        /// Where the missing bytes start.
        offset: usize,
        /// How many are missing.
        need: usize,
        /// Which field was being read.
        field: &'static str,
    },
    /// Wrong magic or version.
    #[error("not an rcmot telemetry payload (magic {magic:?}, version {version})")]
    BadMagic {
        /// Magic found.
        magic: [u8; 4],
        /// Version found.
        version: u16,
    },
    /// A histogram name is not UTF-8.
    #[error("histogram name at byte {offset} is not UTF-8")]
    BadName {
        /// Offset of the name.
        offset: usize,
    },
    /// A count or a histogram header exceeds what rcmot ever encodes (checked before anything
    /// is allocated from it).
    #[error("telemetry payload at byte {offset}: {reason}")]
    Limit {
        /// Offset of the offending field.
        offset: usize,
        /// What is out of bounds.
        reason: String,
    },
    /// A V2 histogram did not deserialize.
    #[error("histogram {name:?} at byte {offset}: {reason}")]
    Histogram {
        /// Histogram name.
        name: String,
        /// Offset of its bytes.
        offset: usize,
        /// hdrhistogram's reason.
        reason: String,
    },
}

/// One decoded telemetry sample.
#[derive(Debug, Clone)]
pub struct TelemetryReport {
    /// Process (node) name.
    pub process: String,
    /// OS process id.
    pub pid: u32,
    /// Telemetry sequence number of this process (restarts at 0 when the process restarts).
    pub seq: u64,
    /// Monotonic send time.
    pub t_send_ns: u64,
    /// Start of the interval the histograms cover.
    pub interval_start_ns: u64,
    /// End of that interval.
    pub interval_end_ns: u64,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Cumulative counters.
    pub counters: StageCounters,
    /// Interval histograms (ns), by name.
    pub histograms: Vec<(String, Histogram<u64>)>,
}

impl TelemetryReport {
    /// True for the last sample of a process that shut down cleanly.
    pub fn is_final(&self) -> bool {
        self.flags & FLAG_FINAL != 0
    }

    /// The histogram called `name`.
    pub fn histogram(&self, name: &str) -> Option<&Histogram<u64>> {
        self.histograms
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, h)| h)
    }
}

/// Builds the telemetry header (identity, sequence, send time, counters).
pub fn header_for(
    process: &str,
    pid: u32,
    seq: u64,
    t_send_ns: u64,
    c: &StageCounters,
) -> TelemetryHeader {
    TelemetryHeader {
        frame: FrameHeader {
            seq,
            t_capture_ns: t_send_ns,
            ..FrameHeader::default()
        },
        process: fixed_str(process),
        pid,
        reserved: 0,
        received: c.received,
        processed: c.processed,
        dropped_overflow: c.dropped_overflow,
        dropped_late: c.dropped_late,
        errors: c.errors,
        produced: c.produced,
        incomplete: c.incomplete,
        missing_bytes: c.missing_bytes,
        rejected: c.rejected,
        reserved2: 0,
    }
}

/// Encodes `set` into `out` (cleared first) in the framing of the module docs; histograms that
/// would push the payload past [`TELEMETRY_MAX_BYTES`] are left out and `FLAG_TRUNCATED` is set.
/// Allocates (the serializer's buffers): call it off the per-frame path.
pub fn encode_payload(
    set: &LatencySet,
    interval_start_ns: u64,
    interval_end_ns: u64,
    flags: u32,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    let mut serializer = V2Serializer::new();
    let mut scratch = Vec::new();
    encode_payload_with(
        &mut serializer,
        &mut scratch,
        set,
        interval_start_ns,
        interval_end_ns,
        flags,
        out,
    )
}

fn encode_payload_with(
    serializer: &mut V2Serializer,
    scratch: &mut Vec<u8>,
    set: &LatencySet,
    interval_start_ns: u64,
    interval_end_ns: u64,
    mut flags: u32,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes()); // count, patched below
    out.extend_from_slice(&0u32.to_le_bytes()); // flags, patched below
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&interval_start_ns.to_le_bytes());
    out.extend_from_slice(&interval_end_ns.to_le_bytes());
    let mut count: u16 = 0;
    for (name, h) in set.iter() {
        scratch.clear();
        serializer
            .serialize(h, scratch)
            .map_err(|e| EncodeError::Serialize {
                name: name.to_owned(),
                reason: format!("{e:?}"),
            })?;
        let entry = 2 + name.len() + 4 + scratch.len();
        if out.len() + entry > TELEMETRY_MAX_BYTES || count == u16::MAX {
            flags |= FLAG_TRUNCATED;
            continue;
        }
        out.extend_from_slice(&(name.len() as u16).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&(scratch.len() as u32).to_le_bytes());
        out.extend_from_slice(scratch);
        count += 1;
    }
    out[6..8].copy_from_slice(&count.to_le_bytes());
    out[8..12].copy_from_slice(&flags.to_le_bytes());
    Ok(())
}

fn take<'a>(
    bytes: &'a [u8],
    pos: &mut usize,
    n: usize,
    field: &'static str,
) -> Result<&'a [u8], DecodeError> {
    let start = *pos;
    let end = start.checked_add(n).filter(|&e| e <= bytes.len());
    match end {
        Some(end) => {
            *pos = end;
            Ok(&bytes[start..end])
        }
        None => Err(DecodeError::Truncated {
            offset: start,
            need: n.saturating_sub(bytes.len().saturating_sub(start)),
            field,
        }),
    }
}

fn le_u16(b: &[u8]) -> u16 {
    let mut a = [0u8; 2];
    a.copy_from_slice(&b[..2]);
    u16::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    u32::from_le_bytes(a)
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// Most histograms [`decode_telemetry`] accepts in one payload.
pub const MAX_DECODED_HISTOGRAMS: usize = 256;

/// The hdrhistogram V2 (uncompressed) cookie.
const V2_COOKIE: u32 = 0x1c84_9303 | 0x10;

/// Checks a serialised V2 histogram header against what [`crate::LatencySet`] writes, before
/// hdrhistogram allocates from it: its deserializer sizes the count array from the header's
/// bounds and digits, and a buffer from its payload length (a 40-byte header claiming a 4 GiB
/// payload or `high = u64::MAX` with 5 digits used to cost that much memory).
fn check_v2_header(b: &[u8]) -> Result<(), String> {
    let be32 = |i: usize| {
        b.get(i..i + 4)
            .map(|s| u32::from_be_bytes([s[0], s[1], s[2], s[3]]))
    };
    let be64 = |i: usize| {
        b.get(i..i + 8).map(|s| {
            let mut a = [0u8; 8];
            a.copy_from_slice(s);
            u64::from_be_bytes(a)
        })
    };
    let (Some(cookie), Some(payload_len), Some(digits), Some(low), Some(high)) =
        (be32(0), be32(4), be32(12), be64(16), be64(24))
    else {
        return Err(format!("{} bytes, shorter than a V2 header (40)", b.len()));
    };
    if cookie != V2_COOKIE {
        return Err(format!(
            "cookie {cookie:#x} is not an uncompressed V2 histogram"
        ));
    }
    if payload_len as usize > b.len().saturating_sub(40) {
        return Err(format!(
            "payload length {payload_len} exceeds the {} bytes present",
            b.len().saturating_sub(40)
        ));
    }
    if digits > u32::from(crate::latency::HIST_SIGFIG)
        || low < 1
        || high > crate::latency::HIST_MAX_NS
    {
        return Err(format!(
            "bounds [{low}, {high}] with {digits} digits; rcmot writes [1, {}] with {}",
            crate::latency::HIST_MAX_NS,
            crate::latency::HIST_SIGFIG
        ));
    }
    Ok(())
}

/// Decodes one telemetry sample (the supervisor's side). Counts and histogram headers are
/// checked against what rcmot writes before anything is allocated from them.
pub fn decode_telemetry(
    header: &TelemetryHeader,
    payload: &[u8],
) -> Result<TelemetryReport, DecodeError> {
    let mut pos = 0usize;
    let magic_b = take(payload, &mut pos, 4, "magic")?;
    let mut magic = [0u8; 4];
    magic.copy_from_slice(magic_b);
    let version = le_u16(take(payload, &mut pos, 2, "version")?);
    if magic != MAGIC || version != VERSION {
        return Err(DecodeError::BadMagic { magic, version });
    }
    let count = le_u16(take(payload, &mut pos, 2, "count")?);
    let flags = le_u32(take(payload, &mut pos, 4, "flags")?);
    let _reserved = take(payload, &mut pos, 4, "reserved")?;
    let interval_start_ns = le_u64(take(payload, &mut pos, 8, "interval_start_ns")?);
    let interval_end_ns = le_u64(take(payload, &mut pos, 8, "interval_end_ns")?);
    if usize::from(count) > MAX_DECODED_HISTOGRAMS {
        return Err(DecodeError::Limit {
            offset: 6,
            reason: format!("{count} histograms, at most {MAX_DECODED_HISTOGRAMS}"),
        });
    }
    let mut deserializer = Deserializer::new();
    let mut histograms = Vec::with_capacity(count as usize);
    for _ in 0..count {
        let name_len = le_u16(take(payload, &mut pos, 2, "name_len")?) as usize;
        let name_at = pos;
        let name = std::str::from_utf8(take(payload, &mut pos, name_len, "name")?)
            .map_err(|_| DecodeError::BadName { offset: name_at })?
            .to_owned();
        let len = le_u32(take(payload, &mut pos, 4, "hist_len")?) as usize;
        let at = pos;
        let bytes = take(payload, &mut pos, len, "histogram")?;
        check_v2_header(bytes).map_err(|reason| DecodeError::Limit {
            offset: at,
            reason: format!("histogram {name:?}: {reason}"),
        })?;
        let h: Histogram<u64> = deserializer
            .deserialize(&mut Cursor::new(bytes))
            .map_err(|e| DecodeError::Histogram {
                name: name.clone(),
                offset: at,
                reason: format!("{e:?}"),
            })?;
        histograms.push((name, h));
    }
    Ok(TelemetryReport {
        process: str_from_fixed(&header.process).to_owned(),
        pid: header.pid,
        seq: header.frame.seq,
        t_send_ns: header.frame.t_capture_ns,
        interval_start_ns,
        interval_end_ns,
        flags,
        counters: StageCounters {
            received: header.received,
            processed: header.processed,
            dropped_overflow: header.dropped_overflow,
            dropped_late: header.dropped_late,
            errors: header.errors,
            produced: header.produced,
            incomplete: header.incomplete,
            missing_bytes: header.missing_bytes,
            rejected: header.rejected,
        },
        histograms,
    })
}

/// Errors of [`TelemetryPublisher::publish`].
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// Encoding failed.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// Publishing failed.
    #[error(transparent)]
    Publish(#[from] PublishError),
}

/// The process side: owns the counters and histograms and sends them every period.
pub struct TelemetryPublisher {
    publisher: SlicePublisher<u8, TelemetryHeader>,
    process: String,
    pid: u32,
    seq: u64,
    period_ns: u64,
    interval_start_ns: u64,
    serializer: V2Serializer,
    scratch: Vec<u8>,
    buf: Vec<u8>,
    /// Cumulative frame accounting (update it on the frame path; plain integer adds).
    pub counters: StageCounters,
    /// Interval latency histograms (register at start-up, record on the frame path).
    pub latency: LatencySet,
}

impl std::fmt::Debug for TelemetryPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TelemetryPublisher")
            .field("process", &self.process)
            .field("seq", &self.seq)
            .field("period_ns", &self.period_ns)
            .field("counters", &self.counters)
            .finish()
    }
}

impl TelemetryPublisher {
    /// Opens the telemetry service; `period_ms` = 0 disables periodic sends (the final one on
    /// shutdown is still sent).
    pub fn open(node: &IpcNode, period_ms: u64) -> Result<Self, OpenError> {
        let publisher = SlicePublisher::open(
            node,
            service_names::TELEMETRY,
            &ServiceSizing::TELEMETRY,
            TELEMETRY_MAX_BYTES,
        )?;
        Ok(Self {
            publisher,
            process: node.name().to_owned(),
            pid: std::process::id(),
            seq: 0,
            period_ns: period_ms.saturating_mul(1_000_000),
            interval_start_ns: shm_types::monotonic_ns(),
            serializer: V2Serializer::new(),
            scratch: Vec::with_capacity(64 * 1024),
            buf: Vec::with_capacity(TELEMETRY_MAX_BYTES),
            counters: StageCounters::default(),
            latency: LatencySet::new(),
        })
    }

    /// Nanoseconds until the next periodic send is due (`u64::MAX` when disabled).
    pub fn due_in_ns(&self, now_ns: u64) -> u64 {
        if self.period_ns == 0 {
            return u64::MAX;
        }
        (self.interval_start_ns + self.period_ns).saturating_sub(now_ns)
    }

    /// Sends if the period has passed; returns whether it sent.
    pub fn maybe_publish(&mut self, now_ns: u64) -> Result<bool, TelemetryError> {
        if self.due_in_ns(now_ns) == 0 {
            self.publish(now_ns, 0)?;
            Ok(true)
        } else {
            Ok(false)
        }
    }

    /// Encodes and sends now (flags: [`FLAG_FINAL`] for the last one), then starts a new
    /// interval (histograms reset).
    pub fn publish(&mut self, now_ns: u64, flags: u32) -> Result<(), TelemetryError> {
        encode_payload_with(
            &mut self.serializer,
            &mut self.scratch,
            &self.latency,
            self.interval_start_ns,
            now_ns,
            flags,
            &mut self.buf,
        )?;
        let header = header_for(&self.process, self.pid, self.seq, now_ns, &self.counters);
        self.publisher.publish_copy(&header, &self.buf)?;
        self.seq += 1;
        self.interval_start_ns = now_ns;
        self.latency.reset();
        Ok(())
    }
}

/// The supervisor side: a subscriber on the telemetry service plus its wake inbox.
#[derive(Debug)]
pub struct TelemetrySubscriber {
    subscriber: SliceSubscriber<u8, TelemetryHeader>,
    inbox: Inbox,
}

/// Errors of [`TelemetrySubscriber::receive`].
#[derive(Debug, thiserror::Error)]
pub enum TelemetryReceiveError {
    /// iceoryx2 receive failed.
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    /// The payload did not decode.
    #[error("telemetry from {process:?} (pid {pid}): {source}")]
    Decode {
        /// Sending process.
        process: String,
        /// Its pid.
        pid: u32,
        /// What was wrong.
        source: DecodeError,
    },
}

impl TelemetrySubscriber {
    /// Opens the telemetry service of the node's namespace.
    pub fn open(node: &IpcNode) -> Result<Self, OpenError> {
        Ok(Self {
            subscriber: SliceSubscriber::open(
                node,
                service_names::TELEMETRY,
                &ServiceSizing::TELEMETRY,
            )?,
            inbox: Inbox::open(node, &[service_names::TELEMETRY])?,
        })
    }

    /// The inbox to block on until telemetry arrives.
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }

    /// Takes and decodes the oldest queued sample.
    pub fn receive(&self) -> Result<Option<TelemetryReport>, TelemetryReceiveError> {
        let Some(sample) = self.subscriber.receive()? else {
            return Ok(None);
        };
        let h = sample.header();
        decode_telemetry(h, sample.payload())
            .map(Some)
            .map_err(|source| TelemetryReceiveError::Decode {
                process: str_from_fixed(&h.process).to_owned(),
                pid: h.pid,
                source,
            })
    }
}

#[cfg(test)]
mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn valid_payload() -> Vec<u8> {
        let mut set = LatencySet::new();
        let a = set.register("proc").expect("a");
        for i in 1..200u64 {
            set.record(a, i * 1000);
        }
        let mut buf = Vec::new();
        encode_payload(&set, 100, 200, 0, &mut buf).expect("encode");
        buf
    }

    /// Fuzz finding: a histogram header is trusted by hdrhistogram's deserializer, which
    /// allocates its payload buffer (here 4 GiB) and count array from it before reading.
    #[test]
    fn a_histogram_header_cannot_size_memory() {
        let mut p = valid_payload();
        // The first histogram's bytes start after the preamble, name_len + name, hist_len.
        let at = PREAMBLE_LEN + 2 + 4 + 4;
        p[at + 4..at + 8].copy_from_slice(&u32::MAX.to_be_bytes());
        let e = decode_telemetry(&TelemetryHeader::default(), &p).unwrap_err();
        assert!(matches!(e, DecodeError::Limit { .. }), "{e}");
        let mut p = valid_payload();
        p[at + 24..at + 32].copy_from_slice(&u64::MAX.to_be_bytes());
        assert!(matches!(
            decode_telemetry(&TelemetryHeader::default(), &p),
            Err(DecodeError::Limit { .. })
        ));
        let mut p = valid_payload();
        p[6..8].copy_from_slice(&u16::MAX.to_le_bytes());
        assert!(matches!(
            decode_telemetry(&TelemetryHeader::default(), &p),
            Err(DecodeError::Limit { .. })
        ));
        assert!(decode_telemetry(&TelemetryHeader::default(), &valid_payload()).is_ok());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3000),
        ))]
        /// Arbitrary bytes, and a valid payload with bytes overwritten: a clear error or a
        /// report, never a panic or an allocation sized by the input.
        #[test]
        fn decode_never_panics(
            bytes in proptest::collection::vec(any::<u8>(), 0..200),
            edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
            keep_magic in any::<bool>(),
        ) {
            let h = TelemetryHeader::default();
            let mut b = bytes.clone();
            if keep_magic && b.len() >= 6 {
                b[..4].copy_from_slice(&MAGIC);
                b[4..6].copy_from_slice(&VERSION.to_le_bytes());
            }
            let _ = decode_telemetry(&h, &b);
            let mut p = valid_payload();
            for (pos, byte) in edits {
                let k = pos % p.len();
                p[k] = byte;
            }
            if let Ok(r) = decode_telemetry(&h, &p) {
                prop_assert!(r.histograms.len() <= MAX_DECODED_HISTOGRAMS);
            }
            let cut = bytes.len() % (p.len() + 1);
            let _ = decode_telemetry(&h, &p[..cut]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let mut set = LatencySet::new();
        let a = set.register("proc").expect("a");
        let b = set.register("e2e.radar").expect("b");
        for i in 1..1000u64 {
            set.record(a, i * 1000);
        }
        set.record(b, 5_000_000);
        let mut buf = Vec::new();
        encode_payload(&set, 100, 200, FLAG_FINAL, &mut buf).expect("encode");
        let c = StageCounters {
            received: 5,
            processed: 4,
            dropped_overflow: 1,
            errors: 0,
            dropped_late: 0,
            produced: 0,
            incomplete: 2,
            missing_bytes: 2912,
            rejected: 3,
        };
        let h = header_for("track", 42, 9, 200, &c);
        let r = decode_telemetry(&h, &buf).expect("decode");
        assert_eq!(r.process, "track");
        assert_eq!(r.pid, 42);
        assert_eq!(r.seq, 9);
        assert_eq!(r.counters, c);
        assert!(r.is_final());
        assert_eq!((r.interval_start_ns, r.interval_end_ns), (100, 200));
        let p = r.histogram("proc").expect("proc");
        assert_eq!(p.len(), 999);
        let p50 = p.value_at_quantile(0.5);
        assert!((495_000..=505_000).contains(&p50), "{p50}");
        assert_eq!(r.histogram("e2e.radar").map(|h| h.len()), Some(1));

        // every truncation is an error, never a panic
        for cut in 0..buf.len() {
            assert!(decode_telemetry(&h, &buf[..cut]).is_err(), "cut {cut}");
        }
        let mut bad = buf.clone();
        bad[0] = b'X';
        assert!(matches!(
            decode_telemetry(&h, &bad),
            Err(DecodeError::BadMagic { .. })
        ));
    }
}
