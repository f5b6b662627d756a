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
/// Largest byte count the 48-bit field holds.
pub const MAX_BYTE_COUNT: u64 = (1 << 48) - 1;

/// Errors of [`encode_packet`] / [`parse_packet`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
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
    /// The byte count does not fit in 48 bits.
    #[error("byte count {0} does not fit in 48 bits")]
    ByteCountOverflow(u64),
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
    /// Packets of at most `payload_bytes` (clamped to 1..=1456); sequence numbers start at 1.
    pub fn new(payload_bytes: usize) -> Self {
        Self {
            payload_bytes: payload_bytes.clamp(1, MAX_PAYLOAD_BYTES),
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
}

impl Default for ReassemblerConfig {
    fn default() -> Self {
        Self {
            frame_bytes: 0,
            reorder_window_bytes: 64 * 1024,
            max_ready_frames: 2,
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
    /// It belongs to frames already given up or emitted.
    Late,
}

/// Totals since creation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReassemblerStats {
    /// Packets pushed (valid ones).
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
    /// Frames of which no byte arrived (not emitted).
    pub missing_frames: u64,
    /// Completed frames dropped because the caller did not pop them in time.
    pub overflowed_frames: u64,
    /// Times the byte counter went backwards by more than a frame (DCA1000 restarted).
    pub stream_restarts: u64,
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
}

#[derive(Debug)]
struct Slot {
    index: u64,
    data: Vec<u8>,
    /// One bit per byte of the frame: received.
    have: Vec<u64>,
    received: usize,
}

impl Slot {
    fn new(frame_bytes: usize) -> Self {
        Self {
            index: 0,
            data: vec![0; frame_bytes],
            have: vec![0; frame_bytes.div_ceil(64)],
            received: 0,
        }
    }

    fn reset(&mut self, index: u64) {
        self.index = index;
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
    /// Frames below this index are finished (emitted or given up).
    next_index: Option<u64>,
    max_offset_end: u64,
    max_payload: usize,
    highest_seq: Option<u32>,
    seq_gaps: u64,
    stats: ReassemblerStats,
}

impl Reassembler {
    /// Creates a reassembler; `cfg.frame_bytes` must be > 0.
    pub fn new(cfg: ReassemblerConfig) -> Self {
        let cfg = ReassemblerConfig {
            frame_bytes: cfg.frame_bytes.max(1),
            max_ready_frames: cfg.max_ready_frames.max(1),
            ..cfg
        };
        let pool = 2 + cfg.max_ready_frames + 1;
        Self {
            free: (0..pool).map(|_| Slot::new(cfg.frame_bytes)).collect(),
            active: VecDeque::with_capacity(pool),
            ready: VecDeque::with_capacity(pool),
            cfg,
            next_index: None,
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

    /// Parses and places one packet. `now_ns` stamps frames it completes.
    pub fn push(&mut self, packet: &[u8], now_ns: u64) -> Result<PushOutcome, PacketError> {
        let p = parse_packet(packet)?;
        Ok(self.push_parsed(p, now_ns))
    }

    /// Places one parsed packet.
    pub fn push_parsed(&mut self, p: Packet<'_>, now_ns: u64) -> PushOutcome {
        self.stats.packets += 1;
        let fb = self.cfg.frame_bytes as u64;
        let start = p.byte_offset;
        let end = start + p.payload.len() as u64;
        self.track_seq(p.seq);
        self.max_payload = self.max_payload.max(p.payload.len());

        let first_frame = start / fb;
        match self.next_index {
            None => {
                // Join a running stream at the first frame boundary, unless we are in frame 0.
                let joined = if start.is_multiple_of(fb) || first_frame == 0 {
                    first_frame
                } else {
                    first_frame + 1
                };
                self.next_index = Some(joined);
            }
            Some(next) if end + 2 * fb < next * fb => {
                // The byte counter went back by more than a frame: the source restarted.
                tracing::info!(
                    "DCA1000 byte counter restarted at {start} (expected ≥ {})",
                    next * fb
                );
                self.finish_all(now_ns);
                self.stats.stream_restarts += 1;
                self.next_index = Some(first_frame);
                self.max_offset_end = 0;
            }
            _ => {}
        }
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
        slot.reset(f);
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
        };
        if missing > 0 {
            self.stats.incomplete_frames += 1;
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
        match self.socket.recv(&mut self.buf[..]) {
            Ok(n) => Ok(self.buf.get(..n)),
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
        });
        // Start mid frame 1, lose frames 3 and 4 entirely.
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

    proptest::proptest! {
        #[test]
        fn never_panics_and_never_shifts(
            ops in proptest::collection::vec((0usize..40, 0u8..4), 0..80),
            payload in 1usize..300,
        ) {
            let fb = 640;
            let data = stream(4, fb);
            let pk = packets(&data, payload);
            let mut r = Reassembler::new(ReassemblerConfig { frame_bytes: fb, reorder_window_bytes: 100, max_ready_frames: 8 });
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
