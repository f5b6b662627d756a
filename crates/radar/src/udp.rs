//! DCA1000 UDP data packets (default port 4098): encoding, frame reassembly and a receiver.
//!
//! Packet = `u32` LE sequence number, 48-bit LE byte count of all data sent before this packet,
//! then ≤ [`MAX_PAYLOAD_BYTES`] bytes of the raw `.bin` stream (see [`crate::dca1000`]).
//! The [`Reassembler`] places each payload by its byte count, so lost packets leave a zero-filled
//! gap (counted) and reordered or duplicated packets never shift later data. Frames are the
//! consecutive `frame_bytes` ranges of the stream (frame `i` = bytes `[i·F, (i+1)·F)`).
//!
//! ```
//! use rcmot_radar::udp::{encode_packet, Reassembler, ReassemblerConfig, HEADER_BYTES};
//! let stream: Vec<u8> = (0..32u8).collect(); // two frames of 16 bytes
//! let mut r = Reassembler::new(ReassemblerConfig { frame_bytes: 16, ..Default::default() });
//! let mut pkt = [0u8; HEADER_BYTES + 10];
//! for (seq, chunk) in stream.chunks(10).enumerate() {
//!     let n = encode_packet(seq as u32 + 1, seq as u64 * 10, chunk, &mut pkt).unwrap();
//!     r.push(&pkt[..n], 0).unwrap();
//! }
//! let mut frame = [0u8; 16];
//! let info = r.pop_raw(&mut frame).unwrap();
//! assert_eq!((info.index, info.zero_filled_bytes), (0, 0));
//! assert_eq!(&frame[..], &stream[..16]);
//! ```

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use shm_types::CI16;

use crate::dca1000::{self, CodecError};

/// Bytes of the packet header (sequence number + byte count).
pub const HEADER_BYTES: usize = 10;
/// Largest payload a DCA1000 sends.
pub const MAX_PAYLOAD_BYTES: usize = 1456;
/// Largest packet.
pub const MAX_PACKET_BYTES: usize = HEADER_BYTES + MAX_PAYLOAD_BYTES;
/// The DCA1000 data port.
pub const DEFAULT_DATA_PORT: u16 = 4098;
/// The DCA1000 FPGA's IP address as TI ships it (the source of its data packets).
pub const DCA1000_FPGA_IP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(192, 168, 33, 180);
/// The host address TI's DCA1000 setup expects (the interface the data packets go to).
pub const DCA1000_HOST_IP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(192, 168, 33, 30);
/// Largest byte count the 48-bit field holds.
pub const MAX_BYTE_COUNT: u64 = (1 << 48) - 1;

/// Errors of [`encode_packet`] / [`parse_packet`] / [`Packet::check`].
#[derive(Debug, Clone, Copy, thiserror::Error, PartialEq, Eq)]
pub enum PacketError {
    /// Shorter than the 10-byte header.
    #[error("packet of {len} bytes is shorter than the {HEADER_BYTES}-byte header")]
    TooShort {
        /// Packet length.
        len: usize,
    },
    /// Payload above 1456 bytes.
    #[error("payload of {len} bytes exceeds {MAX_PAYLOAD_BYTES}")]
    TooLong {
        /// Payload length.
        len: usize,
    },
    /// The output buffer cannot hold the packet.
    #[error("output buffer of {got} bytes cannot hold a {needed}-byte packet")]
    BufferTooSmall {
        /// Buffer length.
        got: usize,
        /// Needed.
        needed: usize,
    },
    /// The byte count does not fit in 48 bits, or the packet's last byte lies beyond it.
    #[error("byte count {0} does not fit in 48 bits")]
    ByteCountOverflow(u64),
    /// A data packet without payload (the DCA1000 never sends one).
    #[error("data packet without payload")]
    Empty,
    /// The payload is not a whole number of 16-bit samples.
    #[error("payload of {len} bytes is not a whole number of int16 samples")]
    OddPayload {
        /// Payload length.
        len: usize,
    },
    /// The byte count is odd: the stream is made of 16-bit samples.
    #[error("byte count {0} is odd (the stream consists of int16 samples)")]
    OddByteCount(u64),
}

/// A parsed data packet (borrows the payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// Sequence number (the DCA1000 starts at 1).
    pub seq: u32,
    /// Stream bytes sent before this packet.
    pub byte_offset: u64,
    /// Raw stream bytes.
    pub payload: &'a [u8],
}

impl Packet<'_> {
    /// Checks what a DCA1000 data packet always satisfies beyond its framing: a non-empty
    /// payload of whole int16 samples at an even byte count, ending within the 48-bit counter.
    pub fn check(&self) -> Result<(), PacketError> {
        let len = self.payload.len();
        if len == 0 {
            return Err(PacketError::Empty);
        }
        if !len.is_multiple_of(2) {
            return Err(PacketError::OddPayload { len });
        }
        if !self.byte_offset.is_multiple_of(2) {
            return Err(PacketError::OddByteCount(self.byte_offset));
        }
        if self
            .byte_offset
            .checked_add(len as u64)
            .is_none_or(|end| end > MAX_BYTE_COUNT + 1)
        {
            return Err(PacketError::ByteCountOverflow(self.byte_offset));
        }
        Ok(())
    }

    /// Stream byte after the last one of this packet.
    pub fn end(&self) -> u64 {
        self.byte_offset.saturating_add(self.payload.len() as u64)
    }
}

/// Writes a data packet into `out`, returning its length.
pub fn encode_packet(
    seq: u32,
    byte_offset: u64,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, PacketError> {
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(PacketError::TooLong { len: payload.len() });
    }
    if byte_offset > MAX_BYTE_COUNT {
        return Err(PacketError::ByteCountOverflow(byte_offset));
    }
    let n = HEADER_BYTES + payload.len();
    let Some(dst) = out.get_mut(..n) else {
        return Err(PacketError::BufferTooSmall {
            got: out.len(),
            needed: n,
        });
    };
    dst[0..4].copy_from_slice(&seq.to_le_bytes());
    dst[4..10].copy_from_slice(&byte_offset.to_le_bytes()[..6]);
    dst[10..].copy_from_slice(payload);
    Ok(n)
}

/// Parses a data packet.
pub fn parse_packet(bytes: &[u8]) -> Result<Packet<'_>, PacketError> {
    if bytes.len() < HEADER_BYTES {
        return Err(PacketError::TooShort { len: bytes.len() });
    }
    let payload = &bytes[HEADER_BYTES..];
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(PacketError::TooLong { len: payload.len() });
    }
    let seq = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
    let mut c = [0u8; 8];
    c[..6].copy_from_slice(&bytes[4..10]);
    Ok(Packet {
        seq,
        byte_offset: u64::from_le_bytes(c),
        payload,
    })
}

/// Splits a byte stream into DCA1000 packets, keeping sequence number and byte count.
///
/// ```
/// use rcmot_radar::udp::{Packetizer, parse_packet, MAX_PACKET_BYTES};
/// let mut p = Packetizer::new(1000);
/// let mut buf = [0u8; MAX_PACKET_BYTES];
/// let frame = vec![7u8; 2500];
/// let sizes: Vec<usize> = p.packets(&frame).map(|(s, o, c)| { let _ = (s, o); c.len() }).collect();
/// assert_eq!(sizes, vec![1000, 1000, 500]);
/// assert_eq!(p.byte_offset(), 2500);
/// let n = rcmot_radar::udp::encode_packet(1, 0, &frame[..10], &mut buf).unwrap();
/// assert_eq!(parse_packet(&buf[..n]).unwrap().payload.len(), 10);
/// ```
#[derive(Debug, Clone)]
pub struct Packetizer {
    payload_bytes: usize,
    next_seq: u32,
    byte_offset: u64,
}

impl Packetizer {
    /// Packets of at most `payload_bytes` (rounded down to an even number and clamped to
    /// 2..=1456: a payload is whole int16 samples); sequence numbers start at 1.
    pub fn new(payload_bytes: usize) -> Self {
        Self {
            payload_bytes: (payload_bytes & !1).clamp(2, MAX_PAYLOAD_BYTES),
            next_seq: 1,
            byte_offset: 0,
        }
    }

    /// Stream bytes emitted so far (the byte count of the next packet).
    pub fn byte_offset(&self) -> u64 {
        self.byte_offset
    }

    /// Yields `(seq, byte_offset, payload)` for `data`, the next part of the stream. The last
    /// packet of `data` may be short so that a frame is sent completely in its own time slot.
    pub fn packets<'a>(
        &'a mut self,
        data: &'a [u8],
    ) -> impl Iterator<Item = (u32, u64, &'a [u8])> + 'a {
        data.chunks(self.payload_bytes).map(move |c| {
            let item = (self.next_seq, self.byte_offset, c);
            self.next_seq = self.next_seq.wrapping_add(1);
            self.byte_offset += c.len() as u64;
            item
        })
    }
}

/// Settings of a [`Reassembler`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReassemblerConfig {
    /// Bytes per frame (`RadarConfig::adc_frame_bytes`).
    pub frame_bytes: usize,
    /// A frame still missing bytes is given up (zero-filled) once a packet arrives that starts
    /// this many bytes or more after the frame's end: the tolerated reordering distance.
    pub reorder_window_bytes: usize,
    /// Completed frames kept until popped; when full, the oldest is dropped and counted.
    pub max_ready_frames: usize,
    /// Plausibility window in frames: a packet starting more than this many frames after the
    /// stream's newest byte, or ending more than this many frames before its oldest unfinished
    /// frame, is rejected ([`RejectReason::FarAhead`] / [`RejectReason::FarBehind`]) instead of
    /// opening a phantom frame or being taken for a restart.
    pub window_frames: u32,
    /// Consecutive, mutually consistent packets outside the window (or inconsistent with the
    /// stream) after which the reassembler re-synchronises to them: a DCA1000 restart whose
    /// first packet was lost, or an outage longer than the window. Also the packets needed to
    /// join a stream first seen in the middle (a stream's first packet, sequence 1 at byte 0,
    /// joins at once). At least 2.
    pub resync_packets: u32,
}

impl Default for ReassemblerConfig {
    fn default() -> Self {
        Self {
            frame_bytes: 0,
            reorder_window_bytes: 64 * 1024,
            max_ready_frames: 2,
            window_frames: 4,
            resync_packets: 16,
        }
    }
}

/// What became of a pushed packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    /// Its bytes were placed (possibly completing a frame).
    Accepted,
    /// All of its bytes had already arrived.
    Duplicate,
    /// It belongs to frames already given up or emitted (dropped, counted).
    Late,
    /// Held or dropped while (re)synchronising: joining a stream seen first in the middle, or a
    /// possible DCA1000 restart (sequence 1 at byte 0) waiting for the packet that confirms it.
    Syncing,
    /// Rejected by the packet or stream checks (dropped, counted by reason).
    Rejected(RejectReason),
}

/// Why a packet was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// Not a well-formed DCA1000 data packet (size, odd length or byte count, 48-bit overflow).
    Malformed(PacketError),
    /// Its sequence number and byte count disagree with the stream's newest packet (the bytes
    /// between them cannot be whole packets of 2..=1456 bytes).
    Inconsistent,
    /// Its byte count lies more than [`ReassemblerConfig::window_frames`] ahead.
    FarAhead,
    /// It ends more than [`ReassemblerConfig::window_frames`] before the oldest unfinished frame.
    FarBehind,
}

/// Rejected packets by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectCounts {
    /// From a source address other than the configured DCA1000 (counted by the receiving
    /// side through [`Reassembler::count_foreign`]).
    pub foreign_source: u64,
    /// Shorter than the 10-byte header.
    pub too_short: u64,
    /// Payload above 1456 bytes.
    pub too_long: u64,
    /// No payload.
    pub empty: u64,
    /// Payload of an odd number of bytes.
    pub odd_length: u64,
    /// Odd byte count.
    pub odd_byte_count: u64,
    /// Last byte beyond the 48-bit byte counter.
    pub byte_count_overflow: u64,
    /// Sequence number and byte count inconsistent with the stream.
    pub inconsistent: u64,
    /// Byte count too far ahead of the stream.
    pub far_ahead: u64,
    /// Byte count too far behind the stream.
    pub far_behind: u64,
}

impl RejectCounts {
    /// All rejected packets.
    pub fn total(&self) -> u64 {
        self.foreign_source
            + self.too_short
            + self.too_long
            + self.empty
            + self.odd_length
            + self.odd_byte_count
            + self.byte_count_overflow
            + self.inconsistent
            + self.far_ahead
            + self.far_behind
    }

    fn count(&mut self, reason: RejectReason) {
        let c = match reason {
            RejectReason::Malformed(PacketError::TooShort { .. }) => &mut self.too_short,
            RejectReason::Malformed(PacketError::TooLong { .. }) => &mut self.too_long,
            RejectReason::Malformed(PacketError::Empty) => &mut self.empty,
            RejectReason::Malformed(PacketError::OddPayload { .. }) => &mut self.odd_length,
            RejectReason::Malformed(PacketError::OddByteCount(_)) => &mut self.odd_byte_count,
            RejectReason::Malformed(
                PacketError::ByteCountOverflow(_) | PacketError::BufferTooSmall { .. },
            ) => &mut self.byte_count_overflow,
            RejectReason::Inconsistent => &mut self.inconsistent,
            RejectReason::FarAhead => &mut self.far_ahead,
            RejectReason::FarBehind => &mut self.far_behind,
        };
        *c += 1;
    }
}

/// Totals since creation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReassemblerStats {
    /// Packets pushed (all of them, rejected ones included).
    pub packets: u64,
    /// Packets whose bytes had all been received before.
    pub duplicate_packets: u64,
    /// Packets arriving with a byte count below an earlier packet's (reordered).
    pub reordered_packets: u64,
    /// Packets for frames already emitted or given up.
    pub late_packets: u64,
    /// Packets missing (by sequence number, allowing for reordering).
    pub lost_packets: u64,
    /// Frames emitted (complete or zero-filled).
    pub frames: u64,
    /// Frames emitted with zero-filled gaps.
    pub incomplete_frames: u64,
    /// Bytes zero-filled in emitted frames.
    pub missing_bytes: u64,
    /// Frames of which no byte arrived (not emitted).
    pub missing_frames: u64,
    /// Completed frames dropped because the caller did not pop them in time.
    pub overflowed_frames: u64,
    /// DCA1000 restarts: the stream began again (sequence 1 at byte 0, confirmed by the next
    /// packet, or a re-synchronisation to a stream behind the current one).
    pub stream_restarts: u64,
    /// Re-synchronisations to a run of consistent packets outside the window.
    pub resyncs: u64,
    /// Packets dropped while (re)synchronising ([`PushOutcome::Syncing`]).
    pub sync_packets: u64,
    /// Rejected packets by reason.
    pub rejected: RejectCounts,
}

impl ReassemblerStats {
    /// Packets whose bytes were not used: rejected (any reason), late, or dropped while
    /// synchronising; duplicates are not counted (their bytes arrived). This is what an ingest
    /// stage reports as `rejected`.
    pub fn unused_packets(&self) -> u64 {
        self.rejected.total() + self.late_packets + self.sync_packets
    }
}

/// A frame handed out by the reassembler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Frame index in the stream (byte count / frame bytes).
    pub index: u64,
    /// Missing bytes, zero-filled.
    pub zero_filled_bytes: u64,
    /// Packets estimated lost inside this frame: each gap counts `ceil(gap / payload)`, with
    /// the largest payload seen (exact for the DCA1000's fixed-size packets).
    pub lost_packets: u32,
    /// The `now_ns` passed with the packet (or flush) that finished the frame.
    pub t_complete_ns: u64,
    /// Stream restarts counted before the frame's first byte arrived: frames of one epoch have
    /// growing indices; a new epoch starts again from its own first frame.
    pub epoch: u64,
}

#[derive(Debug)]
struct Slot {
    index: u64,
    epoch: u64,
    data: Vec<u8>,
    /// One bit per byte of the frame: received.
    have: Vec<u64>,
    received: usize,
}

impl Slot {
    fn new(frame_bytes: usize) -> Self {
        Self {
            index: 0,
            epoch: 0,
            data: vec![0; frame_bytes],
            have: vec![0; frame_bytes.div_ceil(64)],
            received: 0,
        }
    }

    fn reset(&mut self, index: u64, epoch: u64) {
        self.index = index;
        self.epoch = epoch;
        self.data.fill(0);
        self.have.fill(0);
        self.received = 0;
    }

    /// Marks `[a, b)` received; returns how many of those bytes were new.
    fn mark(&mut self, a: usize, b: usize) -> usize {
        let mut new = 0;
        let mut i = a;
        while i < b {
            let w = i / 64;
            let lo = i % 64;
            let hi = (b - w * 64).min(64);
            let mask = if hi - lo == 64 {
                u64::MAX
            } else {
                ((1u64 << (hi - lo)) - 1) << lo
            };
            if let Some(word) = self.have.get_mut(w) {
                new += (mask & !*word).count_ones() as usize;
                *word |= mask;
            }
            i = w * 64 + hi;
        }
        new
    }

    /// Number of missing runs and their packet estimate.
    fn lost_packets(&self, frame_bytes: usize, payload: usize) -> u32 {
        let mut lost = 0u64;
        let mut run = 0usize;
        for i in 0..frame_bytes {
            let word = self.have.get(i / 64).copied().unwrap_or(0);
            if word == u64::MAX && run == 0 {
                continue; // fully received word (common case)
            }
            let have = word & (1 << (i % 64)) != 0;
            if have {
                if run > 0 {
                    lost += run.div_ceil(payload.max(1)) as u64;
                    run = 0;
                }
            } else {
                run += 1;
            }
        }
        if run > 0 {
            lost += run.div_ceil(payload.max(1)) as u64;
        }
        lost.min(u32::MAX as u64) as u32
    }
}

/// Rebuilds frames from DCA1000 packets by their byte count. Allocates only in [`new`](Self::new).
#[derive(Debug)]
pub struct Reassembler {
    cfg: ReassemblerConfig,
    /// Frames being filled, ascending index (at most 2: a packet spans ≤ 2 frames).
    active: VecDeque<Slot>,
    /// Finished frames, oldest first.
    ready: VecDeque<(Slot, FrameInfo)>,
    free: Vec<Slot>,
    /// Frames below this index are finished (emitted or given up); `Some` once synchronised.
    next_index: Option<u64>,
    /// The newest (highest sequence number) accepted packet; `Some` once synchronised.
    anchor: Option<Anchor>,
    /// A run of consistent packets the stream checks rejected (a candidate for resync).
    chain: Option<Chain>,
    /// A packet with sequence 1 at byte 0 outside the window (a restart?), awaiting the packet
    /// that confirms it; its payload is in `pending_payload`.
    pending_restart: Option<usize>,
    pending_payload: Box<[u8; MAX_PAYLOAD_BYTES]>,
    max_offset_end: u64,
    max_payload: usize,
    highest_seq: Option<u32>,
    seq_gaps: u64,
    stats: ReassemblerStats,
}

/// Sequence number and byte range of a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Anchor {
    seq: u32,
    start: u64,
    end: u64,
}

impl Anchor {
    fn of(p: &Packet<'_>) -> Self {
        Self {
            seq: p.seq,
            start: p.byte_offset,
            end: p.end(),
        }
    }

    /// Signed sequence distance `b − self` (wrapping u32 arithmetic).
    fn seq_delta(&self, b: &Anchor) -> i64 {
        i64::from(b.seq.wrapping_sub(self.seq) as i32)
    }

    /// Whether `b` can belong to the same stream as `self`: between the two packets' starts
    /// lie `k` whole packets of 2..=1456 bytes, `k` being their sequence distance (the
    /// same sequence number: the same start). Only starts are compared, so one packet of a
    /// wrong length does not make the next real one look inconsistent.
    fn consistent(&self, b: &Anchor) -> bool {
        let d = self.seq_delta(b);
        let (early, late, k) = match d.cmp(&0) {
            std::cmp::Ordering::Equal => return b.start == self.start,
            std::cmp::Ordering::Greater => (self, b, d.unsigned_abs()),
            std::cmp::Ordering::Less => (b, self, d.unsigned_abs()),
        };
        late.start
            .checked_sub(early.start)
            .is_some_and(|gap| gap >= 2 * k && gap <= MAX_PAYLOAD_BYTES as u64 * k)
    }
}

/// A run of mutually consistent packets outside the stream.
#[derive(Debug, Clone, Copy)]
struct Chain {
    last: Anchor,
    len: u32,
    /// Non-continuing packets since the run last grew.
    stale: u32,
}

/// Largest sequence step between two packets of one resync run (tolerates some loss).
const CHAIN_MAX_STEP: i64 = 8;

impl Reassembler {
    /// Creates a reassembler; `cfg.frame_bytes` must be > 0 (it is the only allocation:
    /// `max_ready_frames + 3` frame buffers, so bound `frame_bytes` before calling).
    pub fn new(cfg: ReassemblerConfig) -> Self {
        let cfg = ReassemblerConfig {
            frame_bytes: cfg.frame_bytes.max(1),
            max_ready_frames: cfg.max_ready_frames.max(1),
            window_frames: cfg.window_frames.max(1),
            resync_packets: cfg.resync_packets.max(2),
            ..cfg
        };
        let pool = 2 + cfg.max_ready_frames + 1;
        Self {
            free: (0..pool).map(|_| Slot::new(cfg.frame_bytes)).collect(),
            active: VecDeque::with_capacity(pool),
            ready: VecDeque::with_capacity(pool),
            cfg,
            next_index: None,
            anchor: None,
            chain: None,
            pending_restart: None,
            pending_payload: Box::new([0; MAX_PAYLOAD_BYTES]),
            max_offset_end: 0,
            max_payload: 0,
            highest_seq: None,
            seq_gaps: 0,
            stats: ReassemblerStats::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ReassemblerConfig {
        &self.cfg
    }

    /// Totals so far.
    pub fn stats(&self) -> ReassemblerStats {
        ReassemblerStats {
            lost_packets: self.seq_gaps,
            ..self.stats
        }
    }

    /// Finished frames waiting to be popped.
    pub fn ready_frames(&self) -> usize {
        self.ready.len()
    }

    /// Counts a datagram the receiving side refused for its source address.
    pub fn count_foreign(&mut self) {
        self.stats.packets += 1;
        self.stats.rejected.foreign_source += 1;
    }

    /// Parses, checks and places one packet. `now_ns` stamps frames it completes. A malformed
    /// packet is an error (and counted); a well-formed one that does not fit the stream is
    /// `Ok(PushOutcome::Rejected(..))`.
    pub fn push(&mut self, packet: &[u8], now_ns: u64) -> Result<PushOutcome, PacketError> {
        let checked = parse_packet(packet).and_then(|p| p.check().map(|()| p));
        match checked {
            Ok(p) => Ok(self.push_parsed(p, now_ns)),
            Err(e) => {
                self.stats.packets += 1;
                self.stats.rejected.count(RejectReason::Malformed(e));
                Err(e)
            }
        }
    }

    /// Checks and places one parsed packet.
    pub fn push_parsed(&mut self, p: Packet<'_>, now_ns: u64) -> PushOutcome {
        self.stats.packets += 1;
        if let Err(e) = p.check() {
            return self.reject(RejectReason::Malformed(e));
        }
        let fb = self.cfg.frame_bytes as u64;
        let this = Anchor::of(&p);
        let (Some(anchor), Some(next)) = (self.anchor, self.next_index) else {
            // Not synchronised yet: a stream's first packet starts it at once; in the middle
            // of a stream, a run of consistent packets does.
            if p.seq == 1 && p.byte_offset == 0 {
                self.synchronise(this, 0, now_ns);
                return self.place(p, now_ns);
            }
            if self.extend_chain(this) {
                self.synchronise(this, this.start.div_ceil(fb), now_ns);
                return self.place(p, now_ns);
            }
            self.stats.sync_packets += 1;
            return PushOutcome::Syncing;
        };

        let window = u64::from(self.cfg.window_frames) * fb;
        let front = anchor.end.max(next * fb);
        let far_ahead = this.start > front + window;
        let far_behind = this.end + window < next * fb;
        let consistent = anchor.consistent(&this);
        let fits = consistent && !far_ahead && !far_behind;

        if !fits && p.seq == 1 && p.byte_offset == 0 {
            // A stream's first packet where the stream is far on: a DCA1000 restart, or a stray
            // copy. Hold it until the next packet of a new stream confirms it.
            let len = p.payload.len();
            self.pending_payload[..len].copy_from_slice(p.payload);
            self.pending_restart = Some(len);
            self.stats.sync_packets += 1;
            return PushOutcome::Syncing;
        }
        if !fits && let Some(len) = self.pending_restart {
            let first = Anchor {
                seq: 1,
                start: 0,
                end: len as u64,
            };
            let step = first.seq_delta(&this);
            if (1..=CHAIN_MAX_STEP).contains(&step) && first.consistent(&this) {
                return self.restart(p, len, now_ns);
            }
        }
        let reason = if !consistent {
            RejectReason::Inconsistent
        } else if far_ahead {
            RejectReason::FarAhead
        } else if far_behind {
            RejectReason::FarBehind
        } else {
            self.chain = None;
            return self.place(p, now_ns);
        };
        if self.extend_chain(this) {
            // A sustained stream elsewhere: the DCA1000 restarted (first packet lost) or we
            // were cut off for longer than the window.
            let joined = this.start.div_ceil(fb);
            tracing::info!(
                "DCA1000 stream re-synchronised at byte {} (frame {joined}, expected frame {next})",
                this.start
            );
            self.finish_all(now_ns);
            let finished = self.next_index.unwrap_or(next);
            if joined < finished {
                self.stats.stream_restarts += 1;
            } else {
                self.stats.missing_frames += joined - finished;
            }
            self.stats.resyncs += 1;
            self.synchronise(this, joined, now_ns);
            return self.place(p, now_ns);
        }
        self.reject(reason)
    }

    fn reject(&mut self, reason: RejectReason) -> PushOutcome {
        self.stats.rejected.count(reason);
        tracing::trace!(?reason, "DCA1000 packet rejected");
        PushOutcome::Rejected(reason)
    }

    /// Grows the resync run with `a` or starts a new one; true when it is long enough.
    fn extend_chain(&mut self, a: Anchor) -> bool {
        let need = self.cfg.resync_packets;
        match &mut self.chain {
            Some(c)
                if (1..=CHAIN_MAX_STEP).contains(&c.last.seq_delta(&a))
                    && c.last.consistent(&a) =>
            {
                c.last = a;
                c.len += 1;
                c.stale = 0;
            }
            // A grown run survives stray packets for a while.
            Some(c) if c.len > 1 && c.stale < 4 * need => c.stale += 1,
            _ => {
                self.chain = Some(Chain {
                    last: a,
                    len: 1,
                    stale: 0,
                })
            }
        }
        if self.chain.is_some_and(|c| c.len >= need) {
            self.chain = None;
            return true;
        }
        false
    }

    /// Starts following the stream of `a` from frame `first_frame`.
    fn synchronise(&mut self, a: Anchor, first_frame: u64, now_ns: u64) {
        self.finish_all(now_ns);
        self.anchor = Some(a);
        self.next_index = Some(first_frame);
        self.chain = None;
        self.pending_restart = None;
        self.highest_seq = None;
        self.max_offset_end = 0;
    }

    /// A confirmed DCA1000 restart: finish the old stream, place the held first packet
    /// (`len` bytes) and `p`.
    fn restart(&mut self, p: Packet<'_>, len: usize, now_ns: u64) -> PushOutcome {
        tracing::info!("DCA1000 stream restarted (sequence 1 at byte 0)");
        self.stats.stream_restarts += 1;
        // The held first packet is used after all.
        self.stats.sync_packets = self.stats.sync_packets.saturating_sub(1);
        self.synchronise(
            Anchor {
                seq: 1,
                start: 0,
                end: len as u64,
            },
            0,
            now_ns,
        );
        let mut first = [0u8; MAX_PAYLOAD_BYTES];
        first[..len].copy_from_slice(&self.pending_payload[..len]);
        self.place(
            Packet {
                seq: 1,
                byte_offset: 0,
                payload: &first[..len],
            },
            now_ns,
        );
        self.place(p, now_ns)
    }

    /// Places a packet that fits the stream.
    fn place(&mut self, p: Packet<'_>, now_ns: u64) -> PushOutcome {
        let fb = self.cfg.frame_bytes as u64;
        let start = p.byte_offset;
        let end = p.end();
        if let Some(a) = self.anchor
            && a.seq_delta(&Anchor::of(&p)) > 0
        {
            self.anchor = Some(Anchor::of(&p));
        }
        self.track_seq(p.seq);
        self.max_payload = self.max_payload.max(p.payload.len());
        if start < self.max_offset_end {
            self.stats.reordered_packets += 1;
        }
        self.max_offset_end = self.max_offset_end.max(end);

        // Give up frames that ended a reorder window before this packet.
        let window = self.cfg.reorder_window_bytes as u64;
        while let Some(front) = self.active.front() {
            if (front.index + 1) * fb + window <= start {
                self.finish_front(now_ns);
            } else {
                break;
            }
        }

        let Some(next) = self.next_index else {
            return PushOutcome::Late;
        };
        let mut new_bytes = 0usize;
        let mut placed_any = false;
        let mut off = start;
        while off < end {
            let f = off / fb;
            let f_end = ((f + 1) * fb).min(end);
            let part = &p.payload[(off - start) as usize..(f_end - start) as usize];
            if f >= next
                && !self.is_finished(f)
                && let Some(i) = self.slot_for(f, now_ns)
            {
                let a = (off - f * fb) as usize;
                let b = a + part.len();
                let slot = &mut self.active[i];
                slot.data[a..b].copy_from_slice(part);
                let n = slot.mark(a, b);
                slot.received += n;
                new_bytes += n;
                placed_any = true;
            }
            off = f_end;
        }
        // Emit frames completed by this packet (in order).
        while self
            .active
            .front()
            .is_some_and(|s| s.received == self.cfg.frame_bytes)
        {
            self.finish_front(now_ns);
        }
        if !placed_any {
            self.stats.late_packets += 1;
            PushOutcome::Late
        } else if new_bytes == 0 {
            self.stats.duplicate_packets += 1;
            PushOutcome::Duplicate
        } else {
            PushOutcome::Accepted
        }
    }

    /// Finishes every partly received frame now (zero-filling its gaps), e.g. after a receive
    /// timeout; returns how many frames became ready.
    pub fn flush(&mut self, now_ns: u64) -> usize {
        let before = self.ready.len();
        self.finish_all(now_ns);
        self.ready.len() - before
    }

    /// Decodes the oldest finished frame into `out` (`frame_bytes / 4` samples).
    pub fn pop_frame(&mut self, out: &mut [CI16]) -> Option<Result<FrameInfo, CodecError>> {
        let (slot, info) = self.ready.pop_front()?;
        let r = dca1000::decode_frame(&slot.data, out).map(|()| info);
        self.free.push(slot);
        Some(r)
    }

    /// Copies the oldest finished frame's raw bytes into `out` (`frame_bytes` long).
    pub fn pop_raw(&mut self, out: &mut [u8]) -> Option<FrameInfo> {
        let (slot, info) = self.ready.pop_front()?;
        let n = out.len().min(slot.data.len());
        out[..n].copy_from_slice(&slot.data[..n]);
        self.free.push(slot);
        Some(info)
    }

    fn track_seq(&mut self, seq: u32) {
        match self.highest_seq {
            None => self.highest_seq = Some(seq),
            Some(h) => {
                let d = seq.wrapping_sub(h);
                if d == 0 {
                } else if d < 1 << 31 {
                    self.seq_gaps += u64::from(d - 1);
                    self.highest_seq = Some(seq);
                } else if self.seq_gaps > 0 {
                    // Older than the highest: a reordered packet filling a counted gap, or a
                    // duplicate (not distinguishable here; duplicates are rare).
                    self.seq_gaps -= 1;
                }
            }
        }
    }

    fn is_finished(&self, f: u64) -> bool {
        self.next_index.is_some_and(|n| f < n)
    }

    fn slot_for(&mut self, f: u64, now_ns: u64) -> Option<usize> {
        if let Some(i) = self.active.iter().position(|s| s.index == f) {
            return Some(i);
        }
        // Frames before f that never started are missing; older active frames that would
        // leave more than two active are given up.
        while self.active.len() >= 2 {
            self.finish_front(now_ns);
        }
        let last = self
            .active
            .back()
            .map(|s| s.index + 1)
            .or(self.next_index)
            .unwrap_or(f);
        if f > last {
            // Frames strictly between the last started one and f had no byte.
            self.stats.missing_frames += f - last;
            if self.active.is_empty() {
                self.next_index = Some(f);
            }
        } else if f < last {
            // A frame counted missing got a (reordered) byte after all.
            self.stats.missing_frames = self.stats.missing_frames.saturating_sub(1);
        }
        let mut slot = match self.free.pop() {
            Some(s) => s,
            None => {
                // Reclaim the oldest ready frame.
                let (s, _) = self.ready.pop_front()?;
                self.stats.overflowed_frames += 1;
                s
            }
        };
        slot.reset(f, self.stats.stream_restarts);
        let pos = self
            .active
            .iter()
            .position(|s| s.index > f)
            .unwrap_or(self.active.len());
        self.active.insert(pos, slot);
        Some(pos)
    }

    fn finish_front(&mut self, now_ns: u64) {
        let Some(slot) = self.active.pop_front() else {
            return;
        };
        let fb = self.cfg.frame_bytes;
        let missing = fb - slot.received;
        let info = FrameInfo {
            index: slot.index,
            zero_filled_bytes: missing as u64,
            lost_packets: if missing == 0 {
                0
            } else {
                slot.lost_packets(fb, self.max_payload.max(1))
            },
            t_complete_ns: now_ns,
            epoch: slot.epoch,
        };
        if missing > 0 {
            self.stats.incomplete_frames += 1;
            self.stats.missing_bytes += missing as u64;
            tracing::trace!(
                "frame {} finished with {missing} bytes missing ({} packets)",
                info.index,
                info.lost_packets
            );
        }
        self.stats.frames += 1;
        self.next_index = Some(slot.index + 1);
        if self.ready.len() >= self.cfg.max_ready_frames
            && let Some((old, _)) = self.ready.pop_front()
        {
            self.stats.overflowed_frames += 1;
            self.free.push(old);
        }
        self.ready.push_back((slot, info));
    }

    fn finish_all(&mut self, now_ns: u64) {
        while !self.active.is_empty() {
            self.finish_front(now_ns);
        }
    }
}

/// Errors of [`UdpReceiver`].
#[derive(Debug, thiserror::Error)]
pub enum ReceiverError {
    /// Binding the socket failed.
    #[error("cannot bind UDP {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// A socket option could not be set.
    #[error("UDP {addr}: cannot set {option}: {source}")]
    SocketOption {
        /// The address.
        addr: SocketAddr,
        /// Which option.
        option: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// Receiving failed (other than a timeout).
    #[error("UDP {addr}: receive failed: {source}")]
    Receive {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
}

/// A UDP socket for DCA1000 data packets with a large receive buffer and a receive timeout.
#[derive(Debug)]
pub struct UdpReceiver {
    socket: UdpSocket,
    addr: SocketAddr,
    buf: Box<[u8; 2048]>,
    rcvbuf_bytes: usize,
}

impl UdpReceiver {
    /// Binds `addr`, asks for `rcvbuf_bytes` of kernel receive buffer (warns when the kernel
    /// grants less, e.g. clamped by `net.core.rmem_max`) and sets the receive timeout.
    pub fn bind(
        addr: SocketAddr,
        rcvbuf_bytes: usize,
        timeout: Duration,
    ) -> Result<Self, ReceiverError> {
        let socket =
            UdpSocket::bind(addr).map_err(|source| ReceiverError::Bind { addr, source })?;
        let addr = socket.local_addr().unwrap_or(addr);
        let granted =
            set_rcvbuf(&socket, rcvbuf_bytes).map_err(|source| ReceiverError::SocketOption {
                addr,
                option: "SO_RCVBUF",
                source,
            })?;
        if granted < rcvbuf_bytes {
            tracing::warn!(
                "UDP {addr}: asked for a {rcvbuf_bytes}-byte receive buffer, kernel granted {granted} \
                 (raise net.core.rmem_max to avoid packet loss)"
            );
        }
        socket
            .set_read_timeout(Some(timeout.max(Duration::from_micros(1))))
            .map_err(|source| ReceiverError::SocketOption {
                addr,
                option: "SO_RCVTIMEO",
                source,
            })?;
        Ok(Self {
            socket,
            addr,
            buf: Box::new([0; 2048]),
            rcvbuf_bytes: granted,
        })
    }

    /// The bound address (with the actual port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Receive buffer granted by the kernel (usable bytes).
    pub fn rcvbuf_bytes(&self) -> usize {
        self.rcvbuf_bytes
    }

    /// Waits for one datagram; `Ok(None)` on timeout.
    pub fn recv(&mut self) -> Result<Option<&[u8]>, ReceiverError> {
        Ok(self.recv_from()?.map(|(d, _)| d))
    }

    /// Waits for one datagram and returns it with its source address; `Ok(None)` on timeout.
    /// A datagram longer than the largest DCA1000 packet is returned cut to 2048 bytes (still
    /// too long for the packet checks).
    pub fn recv_from(&mut self) -> Result<Option<(&[u8], SocketAddr)>, ReceiverError> {
        match self.socket.recv_from(&mut self.buf[..]) {
            Ok((n, from)) => Ok(self.buf.get(..n).map(|d| (d, from))),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(source) => Err(ReceiverError::Receive {
                addr: self.addr,
                source,
            }),
        }
    }
}

/// Sets SO_RCVBUF (trying SO_RCVBUFFORCE first, which needs CAP_NET_ADMIN) and returns the
/// usable size the kernel granted (Linux reports twice the usable size).
fn set_rcvbuf(socket: &UdpSocket, bytes: usize) -> std::io::Result<usize> {
    use std::os::fd::AsRawFd;
    let fd = socket.as_raw_fd();
    let want: libc::c_int = bytes.min(libc::c_int::MAX as usize / 2) as libc::c_int;
    let len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    #[cfg(target_os = "linux")]
    {
        // SAFETY: fd is a valid socket owned by `socket`; the option value points at a c_int
        // that lives across the call, with its size passed.
        let forced = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RCVBUFFORCE,
                (&want as *const libc::c_int).cast(),
                len,
            )
        };
        if forced != 0 {
            // SAFETY: as above.
            let r = unsafe {
                libc::setsockopt(
                    fd,
                    libc::SOL_SOCKET,
                    libc::SO_RCVBUF,
                    (&want as *const libc::c_int).cast(),
                    len,
                )
            };
            if r != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        // SAFETY: as above.
        let r = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&want as *const libc::c_int).cast(),
                len,
            )
        };
        if r != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    let mut got: libc::c_int = 0;
    let mut got_len = len;
    // SAFETY: fd is valid; `got`/`got_len` are writable and sized for a c_int.
    let r = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&mut got as *mut libc::c_int).cast(),
            &mut got_len,
        )
    };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let got = got.max(0) as usize;
    Ok(if cfg!(target_os = "linux") {
        got / 2
    } else {
        got
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(frames: usize, fb: usize) -> Vec<u8> {
        (0..frames * fb)
            .map(|i| (i * 7 + i / 251) as u8 | 1)
            .collect()
    }

    fn packets(data: &[u8], payload: usize) -> Vec<Vec<u8>> {
        let mut p = Packetizer::new(payload);
        let mut buf = [0u8; MAX_PACKET_BYTES];
        p.packets(data)
            .map(|(s, o, c)| {
                let n = encode_packet(s, o, c, &mut buf).unwrap();
                buf[..n].to_vec()
            })
            .collect()
    }

    fn drain(r: &mut Reassembler, fb: usize) -> Vec<(FrameInfo, Vec<u8>)> {
        let mut out = Vec::new();
        let mut buf = vec![0u8; fb];
        while let Some(info) = r.pop_raw(&mut buf) {
            out.push((info, buf.clone()));
        }
        out
    }

    #[test]
    fn header_round_trip() {
        let mut b = [0u8; 20];
        let n = encode_packet(0xdead_beef, 0x1234_5678_9abc, &[1, 2, 3], &mut b).unwrap();
        let p = parse_packet(&b[..n]).unwrap();
        assert_eq!(
            (p.seq, p.byte_offset, p.payload),
            (0xdead_beef, 0x1234_5678_9abc, &[1u8, 2, 3][..])
        );
        assert_eq!(parse_packet(&b[..5]), Err(PacketError::TooShort { len: 5 }));
        assert!(encode_packet(1, 1 << 48, &[], &mut b).is_err());
        assert!(encode_packet(1, 0, &[0; 20], &mut b).is_err());
    }

    #[test]
    fn in_order_frames_straddling_packets() {
        let fb = 1000;
        let data = stream(4, fb);
        let mut r = Reassembler::new(ReassemblerConfig {
            frame_bytes: fb,
            ..Default::default()
        });
        // A continuous stream with packets straddling frame boundaries (333 ∤ 1000).
        let mut p = Packetizer::new(333);
        let mut buf = [0u8; MAX_PACKET_BYTES];
        let mut got = Vec::new();
        let mut out = vec![0u8; fb];
        for (s, o, c) in p.packets(&data) {
            let n = encode_packet(s, o, c, &mut buf).unwrap();
            assert_eq!(r.push(&buf[..n], 5).unwrap(), PushOutcome::Accepted);
            while let Some(i) = r.pop_raw(&mut out) {
                got.push((i, out.clone()));
            }
        }
        assert_eq!(got.len(), 4);
        for (k, (i, f)) in got.iter().enumerate() {
            assert_eq!(i.index, k as u64);
            assert_eq!(i.zero_filled_bytes, 0);
            assert_eq!(&f[..], &data[k * fb..(k + 1) * fb]);
        }
        assert_eq!(r.stats().lost_packets, 0);
    }

    #[test]
    fn loss_reorder_duplicate() {
        let fb = 1000;
        let data = stream(3, fb);
        let pk = packets(&data, 100); // 30 packets, 10 per frame
        let mut order: Vec<usize> = (0..30).collect();
        order.retain(|&i| i != 4 && i != 5 && i != 17); // lose two adjacent in frame 0, one in frame 1
        order.swap(10, 11); // reorder inside frame 1
        order.insert(3, 2); // duplicate
        let mut r = Reassembler::new(ReassemblerConfig {
            frame_bytes: fb,
            reorder_window_bytes: 150,
            max_ready_frames: 4,
            ..Default::default()
        });
        let mut outcomes = Vec::new();
        for &i in &order {
            outcomes.push(r.push(&pk[i], 0).unwrap());
        }
        r.flush(0);
        assert!(outcomes.contains(&PushOutcome::Duplicate));
        let got = drain(&mut r, fb);
        assert_eq!(got.len(), 3);
        let (i0, f0) = &got[0];
        assert_eq!(
            (i0.index, i0.zero_filled_bytes, i0.lost_packets),
            (0, 200, 2)
        );
        assert!(f0[400..600].iter().all(|&b| b == 0));
        assert_eq!(&f0[..400], &data[..400]);
        assert_eq!(&f0[600..], &data[600..1000]); // later data not shifted
        let (i1, f1) = &got[1];
        assert_eq!(
            (i1.index, i1.zero_filled_bytes, i1.lost_packets),
            (1, 100, 1)
        );
        assert_eq!(&f1[..700], &data[1000..1700]);
        assert_eq!(&f1[800..], &data[1800..2000]);
        assert_eq!(&got[2].1[..], &data[2000..3000]);
        let s = r.stats();
        assert_eq!(s.duplicate_packets, 1);
        assert_eq!(s.incomplete_frames, 2);
        assert_eq!(s.lost_packets, 3);
        assert!(s.reordered_packets >= 1);
    }

    #[test]
    fn joins_running_stream_and_skips_missing_frames() {
        let fb = 400;
        let data = stream(8, fb);
        let pk = packets(&data, 100);
        let mut r = Reassembler::new(ReassemblerConfig {
            frame_bytes: fb,
            reorder_window_bytes: 0,
            max_ready_frames: 8,
            resync_packets: 4,
            ..Default::default()
        });
        // Start mid frame 1 (joined after 4 consistent packets, at the next frame boundary), lose frames 3 and 4 entirely.
        for (i, p) in pk.iter().enumerate().skip(5) {
            if !(12..20).contains(&i) {
                r.push(p, 0).unwrap();
            }
        }
        let got = drain(&mut r, fb);
        let idx: Vec<u64> = got.iter().map(|g| g.0.index).collect();
        assert_eq!(idx, vec![2, 5, 6, 7]);
        assert!(got.iter().all(|g| g.0.zero_filled_bytes == 0));
        assert_eq!(r.stats().missing_frames, 2);
    }

    #[test]
    fn restart_and_late_packets() {
        let fb = 200;
        let data = stream(6, fb);
        let pk = packets(&data, 100);
        let mut r = Reassembler::new(ReassemblerConfig {
            frame_bytes: fb,
            reorder_window_bytes: 0,
            max_ready_frames: 8,
            window_frames: 1,
            ..Default::default()
        });
        for p in &pk[..8] {
            r.push(p, 0).unwrap();
        }
        assert_eq!(r.push(&pk[5], 0).unwrap(), PushOutcome::Late);
        // The stream restarts from byte 0.
        for p in &pk[..4] {
            r.push(p, 0).unwrap();
        }
        let got = drain(&mut r, fb);
        let idx: Vec<u64> = got.iter().map(|g| g.0.index).collect();
        assert_eq!(idx, vec![0, 1, 2, 3, 0, 1]);
        assert_eq!(r.stats().stream_restarts, 1);
        assert_eq!(r.stats().late_packets, 1);
    }

    #[test]
    fn receiver_times_out_and_receives() {
        let mut rx = UdpReceiver::bind(
            "127.0.0.1:0".parse().unwrap(),
            1 << 20,
            Duration::from_millis(20),
        )
        .unwrap();
        assert!(rx.rcvbuf_bytes() > 0);
        assert!(rx.recv().unwrap().is_none());
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(&[1, 2, 3], rx.local_addr()).unwrap();
        let mut got = None;
        for _ in 0..50 {
            if let Some(p) = rx.recv().unwrap() {
                got = Some(p.to_vec());
                break;
            }
        }
        assert_eq!(got, Some(vec![1, 2, 3]));
    }

    /// 640-byte frames in 128-byte packets (5 per frame).
    const FB: usize = 640;

    fn small() -> Reassembler {
        Reassembler::new(ReassemblerConfig {
            frame_bytes: FB,
            reorder_window_bytes: 256,
            max_ready_frames: 64,
            ..Default::default()
        })
    }

    /// Pushes every packet, draining after each; returns the frames in emission order.
    fn run(r: &mut Reassembler, pk: &[Vec<u8>]) -> Vec<(FrameInfo, Vec<u8>)> {
        let mut out = Vec::new();
        for p in pk {
            let _ = r.push(p, 0);
            out.extend(drain(r, FB));
        }
        r.flush(0);
        out.extend(drain(r, FB));
        out
    }

    fn packet(seq: u32, offset: u64, payload: &[u8]) -> Vec<u8> {
        let mut b = [0u8; MAX_PACKET_BYTES];
        let n = encode_packet(seq, offset, payload, &mut b).unwrap();
        b[..n].to_vec()
    }

    /// Deterministic xorshift, so the mixes are reproducible.
    fn xorshift(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    fn assert_exact(got: &[(FrameInfo, Vec<u8>)], data: &[u8], frames: std::ops::Range<u64>) {
        let idx: Vec<u64> = got.iter().map(|g| g.0.index).collect();
        assert_eq!(idx, frames.clone().collect::<Vec<_>>());
        for (info, f) in got {
            let k = info.index as usize;
            assert_eq!(info.zero_filled_bytes, 0, "frame {k}");
            assert_eq!(&f[..], &data[k * FB..(k + 1) * FB], "frame {k}");
        }
    }

    #[test]
    fn random_datagrams_are_rejected_not_frames() {
        let data = stream(45, FB);
        let mut pk = packets(&data, 128);
        let real = pk.len();
        // Every tenth datagram is random bytes of random length (0..1500).
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut mixed = Vec::new();
        let mut n_random = 0u64;
        for p in pk.drain(..) {
            mixed.push(p);
            if xorshift(&mut rng).is_multiple_of(10) {
                let len = (xorshift(&mut rng) % 1500) as usize;
                mixed.push((0..len).map(|_| xorshift(&mut rng) as u8).collect());
                n_random += 1;
            }
        }
        assert!(n_random > 10, "{n_random}");
        let mut r = small();
        let got = run(&mut r, &mixed);
        assert_exact(&got, &data, 0..45);
        let s = r.stats();
        assert_eq!(s.packets, real as u64 + n_random);
        assert_eq!(s.unused_packets(), n_random, "{s:?}");
        assert_eq!(
            (s.missing_frames, s.stream_restarts, s.lost_packets),
            (0, 0, 0)
        );
    }

    #[test]
    fn far_ahead_byte_count_is_rejected_not_a_phantom_frame() {
        let data = stream(30, FB);
        let pk = packets(&data, 128);
        let mut mixed = pk.clone();
        // After frame 20's packets: one packet 1000 frames ahead with the next sequence
        // number (inconsistent), and one 1000 frames ahead with a matching sequence number.
        mixed.insert(105, packet(106, 1000 * FB as u64, &[7u8; 128]));
        mixed.insert(106, packet(106 + 5000, (1020 * FB) as u64, &[7u8; 128]));
        let mut r = small();
        let got = run(&mut r, &mixed);
        assert_exact(&got, &data, 0..30);
        let s = r.stats();
        assert_eq!((s.rejected.inconsistent, s.rejected.far_ahead), (1, 1));
        assert_eq!(
            (s.missing_frames, s.lost_packets, s.incomplete_frames),
            (0, 0, 0)
        );
    }

    #[test]
    fn packet_three_frames_late_is_dropped_not_a_restart() {
        let data = stream(45, FB);
        let pk = packets(&data, 128);
        let mut mixed = pk.clone();
        // After frame 40 is complete, a copy of a frame-37 packet arrives; with a one-frame
        // window it is also outside the window.
        mixed.insert(205, pk[37 * 5 + 2].clone());
        for window_frames in [4, 1] {
            let mut r = Reassembler::new(ReassemblerConfig {
                window_frames,
                ..*small().config()
            });
            let got = run(&mut r, &mixed);
            assert_exact(&got, &data, 0..45);
            let s = r.stats();
            assert_eq!(s.stream_restarts, 0);
            assert_eq!(s.unused_packets(), 1, "{s:?}");
            if window_frames == 1 {
                assert_eq!(s.rejected.far_behind, 1);
            } else {
                assert_eq!(s.late_packets, 1);
            }
        }
    }

    #[test]
    fn real_restart_is_accepted_and_a_stray_first_packet_is_not() {
        let data = stream(20, FB);
        let second = stream(6, FB).iter().map(|b| b ^ 0x5a).collect::<Vec<u8>>();
        let pk = packets(&data, 128);
        let again = packets(&second, 128);
        // A lone copy of the stream's first packet after frame 12, then the real restart.
        let mut mixed = pk[..65].to_vec();
        mixed.push(pk[0].clone());
        mixed.extend_from_slice(&pk[65..]);
        mixed.extend(again.iter().cloned());
        let mut r = small();
        let got = run(&mut r, &mixed);
        assert_exact(&got[..20], &data, 0..20);
        assert_exact(&got[20..], &second, 0..6);
        let s = r.stats();
        assert_eq!((s.stream_restarts, s.resyncs), (1, 0));
        // The stray copy was held as a possible restart and replaced by the real first packet,
        // which was placed: only the stray remains unused.
        assert_eq!(s.sync_packets, 1);
        assert_eq!(s.unused_packets(), 1);
        assert_eq!(s.rejected.total(), 0);
    }

    #[test]
    fn restart_with_lost_first_packet_and_long_outage_resynchronise() {
        let data = stream(40, FB);
        let pk = packets(&data, 128);
        let mut r = small();
        // Frames 0..10, then an outage of 20 frames (longer than the window), then 10 more.
        let mut mixed = pk[..50].to_vec();
        mixed.extend_from_slice(&pk[150..]);
        // Then the DCA1000 restarts and its first packet is lost.
        let second = stream(8, FB).iter().map(|b| b ^ 0x33).collect::<Vec<u8>>();
        mixed.extend_from_slice(&packets(&second, 128)[1..]);
        let got = run(&mut r, &mixed);
        let idx: Vec<u64> = got.iter().map(|g| g.0.index).collect();
        // Resync needs 16 packets (3.2 frames): joined at the boundary after them.
        let want: Vec<u64> = (0..10).chain(33..40).chain(4..8).collect();
        assert_eq!(idx, want);
        assert!(got.iter().all(|g| g.0.zero_filled_bytes == 0));
        let s = r.stats();
        assert_eq!((s.resyncs, s.stream_restarts), (2, 1));
        assert_eq!(s.missing_frames, 23, "frames 10..33 never emitted");
    }

    #[test]
    fn malformed_packets_are_errors_counted_by_reason() {
        let mut r = small();
        let good = packet(1, 0, &[1u8; 128]);
        assert_eq!(r.push(&good, 0), Ok(PushOutcome::Accepted));
        let cases: [(Vec<u8>, PacketError); 5] = [
            (good[..7].to_vec(), PacketError::TooShort { len: 7 }),
            (
                vec![0u8; MAX_PACKET_BYTES + 2],
                PacketError::TooLong { len: 1458 },
            ),
            (packet(2, 128, &[]), PacketError::Empty),
            (
                packet(2, 128, &[1, 2, 3]),
                PacketError::OddPayload { len: 3 },
            ),
            (packet(2, 129, &[1, 2]), PacketError::OddByteCount(129)),
        ];
        for (bytes, err) in cases {
            assert_eq!(r.push(&bytes, 0), Err(err));
        }
        assert_eq!(
            r.push(&packet(2, MAX_BYTE_COUNT - 1, &[1, 2, 3, 4]), 0),
            Err(PacketError::ByteCountOverflow(MAX_BYTE_COUNT - 1))
        );
        r.count_foreign();
        let c = r.stats().rejected;
        assert_eq!(
            (
                c.too_short,
                c.too_long,
                c.empty,
                c.odd_length,
                c.odd_byte_count
            ),
            (1, 1, 1, 1, 1)
        );
        assert_eq!(
            (c.byte_count_overflow, c.foreign_source, c.total()),
            (1, 1, 7)
        );
        assert_eq!(r.stats().packets, 8);
    }

    #[test]
    fn consistency_of_sequence_and_byte_count() {
        let at = |seq, start: u64, len| Anchor {
            seq,
            start,
            end: start + len,
        };
        let a = at(10, 10_000, 100);
        assert!(a.consistent(&at(11, 10_100, 50)));
        assert!(a.consistent(&at(11, 11_456, 50)), "the anchor may be short");
        assert!(
            !a.consistent(&at(11, 11_458, 50)),
            "more than one packet between"
        );
        assert!(
            !a.consistent(&at(11, 10_000, 50)),
            "no byte between 10 and 11"
        );
        assert!(a.consistent(&at(13, 10_000 + 3 * 1456, 8)));
        assert!(!a.consistent(&at(13, 10_002 + 3 * 1456, 8)));
        assert!(a.consistent(&at(9, 9_900, 100)));
        assert!(!a.consistent(&at(9, 10_000 - 1458, 100)));
        assert!(
            a.consistent(&at(10, 10_000, 98)),
            "same packet, other length"
        );
        assert!(!a.consistent(&at(10, 10_002, 100)));
        assert!(
            !a.consistent(&at(11, 9_900, 100)),
            "seq ahead, bytes behind"
        );
        assert!(
            !a.consistent(&at(11_000, 10_100, 100)),
            "seq far ahead, bytes not"
        );
        // Sequence numbers wrap.
        let w = at(u32::MAX, 5000, 100);
        assert!(w.consistent(&at(0, 5100, 100)));
    }

    /// What the property tests do to one packet of a real stream.
    #[derive(Debug, Clone, Copy)]
    enum Mutation {
        /// Sent as is (several ops on one packet: duplicates; op order: reordering).
        AsIs,
        /// Never sent (its op is skipped).
        Lost,
        /// Payload cut to `n` bytes (even, ≥ 2).
        Truncated(usize),
        /// Random bytes of this length instead.
        Random(usize),
        /// One bit of the sequence number (≥ bit 8) flipped.
        SeqBit(u32),
        /// One bit of the byte count (≥ bit 16) flipped.
        ByteCountBit(u32),
    }

    fn mutation() -> impl proptest::strategy::Strategy<Value = Mutation> {
        use proptest::prelude::*;
        prop_oneof![
            4 => Just(Mutation::AsIs),
            1 => Just(Mutation::Lost),
            1 => (1usize..64).prop_map(|n| Mutation::Truncated(2 * n)),
            1 => (0usize..1500).prop_map(Mutation::Random),
            1 => (8u32..32).prop_map(Mutation::SeqBit),
            1 => (16u32..48).prop_map(Mutation::ByteCountBit),
        ]
    }

    proptest::proptest! {
        #![proptest_config(crate::fuzz::config(3000))]

        /// Arbitrary bytes: a clear error or a packet that satisfies every check.
        #[test]
        fn packet_parser_on_arbitrary_bytes(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..1600)) {
            match parse_packet(&bytes).and_then(|p| p.check().map(|()| p)) {
                Ok(p) => {
                    proptest::prop_assert!(!p.payload.is_empty() && p.payload.len() <= MAX_PAYLOAD_BYTES);
                    proptest::prop_assert!(p.payload.len() % 2 == 0 && p.byte_offset % 2 == 0);
                    proptest::prop_assert!(p.end() <= MAX_BYTE_COUNT + 1);
                }
                Err(e) => proptest::prop_assert!(!e.to_string().is_empty()),
            }
        }

        /// A real stream with lost, duplicated, reordered, truncated, replaced and bit-flipped
        /// packets: every emitted byte is the stream's byte at its place or a zero fill, frame
        /// indices stay inside the stream and only grow (but across a counted restart), every
        /// packet and frame is counted once.
        #[test]
        fn mutated_stream_never_corrupts_or_invents_frames(
            ops in proptest::collection::vec((0usize..40, mutation()), 0..160),
        ) {
            let data = stream(8, FB);
            let pk = packets(&data, 128);
            let mut r = small();
            let mut buf = vec![0u8; FB];
            let mut last = None;
            let mut emitted = 0u64;
            let mut sent = 0u64;
            let mut rng = 0x1234_5678_9abc_def1u64 ^ ops.len() as u64;
            let mut check = |r: &mut Reassembler, last: &mut Option<(u64, u64)>, emitted: &mut u64| -> Result<(), proptest::test_runner::TestCaseError> {
                while let Some(info) = r.pop_raw(&mut buf) {
                    *emitted += 1;
                    proptest::prop_assert!(info.index < 8, "phantom frame {}", info.index);
                    // Indices grow within an epoch (a long run of old packets after the stream
                    // moved on looks like a DCA1000 restart: a new, counted epoch).
                    if let Some((l, epoch)) = *last {
                        proptest::prop_assert!(info.epoch >= epoch);
                        proptest::prop_assert!(info.index > l || info.epoch > epoch, "frame {} after {l}", info.index);
                    }
                    *last = Some((info.index, info.epoch));
                    let base = info.index as usize * FB;
                    for (j, &b) in buf.iter().enumerate() {
                        proptest::prop_assert!(b == data[base + j] || b == 0, "frame {} byte {j}", info.index);
                    }
                }
                Ok(())
            };
            for (i, m) in ops {
                let p = &pk[i];
                let bytes: Vec<u8> = match m {
                    Mutation::AsIs => p.clone(),
                    Mutation::Lost => continue,
                    Mutation::Truncated(n) => p[..(HEADER_BYTES + n).min(p.len())].to_vec(),
                    Mutation::Random(n) => (0..n).map(|_| xorshift(&mut rng) as u8).collect(),
                    Mutation::SeqBit(b) => {
                        let mut q = p.clone();
                        q[(b / 8) as usize] ^= 1 << (b % 8);
                        q
                    }
                    Mutation::ByteCountBit(b) => {
                        let mut q = p.clone();
                        q[4 + (b / 8) as usize] ^= 1 << (b % 8);
                        q
                    }
                };
                sent += 1;
                let _ = r.push(&bytes, 0);
                check(&mut r, &mut last, &mut emitted)?;
            }
            r.flush(0);
            check(&mut r, &mut last, &mut emitted)?;
            let s = r.stats();
            proptest::prop_assert_eq!(s.packets, sent);
            proptest::prop_assert_eq!(s.frames, emitted);
        }

        /// Arbitrary datagrams, including plausible headers with small offsets: no panic, the
        /// counters add up, frames are whole and never more than the packets could fill.
        #[test]
        fn reassembler_on_arbitrary_datagrams(
            datagrams in proptest::collection::vec(
                (proptest::num::u32::ANY, 0u64..4096, proptest::collection::vec(proptest::num::u8::ANY, 0..300), proptest::bool::ANY),
                0..200,
            ),
        ) {
            let mut r = Reassembler::new(ReassemblerConfig {
                frame_bytes: 512,
                resync_packets: 2,
                ..Default::default()
            });
            let mut buf = vec![0u8; 512];
            let mut pkt = [0u8; MAX_PACKET_BYTES + 400];
            for (seq, off, payload, raw) in &datagrams {
                let bytes: &[u8] = if *raw {
                    payload
                } else {
                    let n = encode_packet(seq % 64, off & !1, &payload[..payload.len().min(MAX_PAYLOAD_BYTES)], &mut pkt)
                        .unwrap_or(0);
                    &pkt[..n]
                };
                let _ = r.push(bytes, 0);
                while r.pop_raw(&mut buf).is_some() {}
            }
            r.flush(0);
            while r.pop_raw(&mut buf).is_some() {}
            let s = r.stats();
            proptest::prop_assert_eq!(s.packets, datagrams.len() as u64);
            proptest::prop_assert!(s.incomplete_frames <= s.frames);
            proptest::prop_assert!(s.missing_bytes <= s.frames * 512);
        }
    }

    proptest::proptest! {
        #[test]
        fn never_panics_and_never_shifts(
            ops in proptest::collection::vec((0usize..40, 0u8..4), 0..80),
            payload in 1usize..300,
        ) {
            let fb = 640;
            let data = stream(4, fb);
            let pk = packets(&data, payload);
            let mut r = Reassembler::new(ReassemblerConfig { frame_bytes: fb, reorder_window_bytes: 100, max_ready_frames: 8, ..Default::default() });
            let mut buf = vec![0u8; fb];
            for (i, kind) in ops {
                let Some(p) = pk.get(i % pk.len().max(1)) else { continue };
                if kind == 3 {
                    let _ = r.push(&p[..p.len() / 2], 0); // corrupt short packet
                } else {
                    let _ = r.push(p, 0);
                }
                while let Some(info) = r.pop_raw(&mut buf) {
                    let base = info.index as usize * fb;
                    for (j, &b) in buf.iter().enumerate() {
                        // Every byte is either the stream's byte at its place or a zero fill.
                        if let Some(&d) = data.get(base + j) {
                            proptest::prop_assert!(b == d || b == 0);
                        }
                    }
                }
            }
        }
    }
}
