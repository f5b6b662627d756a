//! Radar ingest sources: ADC frames from a DCA1000 `.bin` capture ([`FileSource`]), the live
//! DCA1000 UDP stream ([`UdpSource`]) or the simulator ([`SimSource`]), each decoding straight
//! into a caller slice (the loaned shared-memory sample) through one trait, [`AdcSource`].
//!
//! Pacing uses absolute due times on `CLOCK_MONOTONIC` (`start + i·period`), so sleeping never
//! accumulates drift. With [`Pacing::Sleep`] a source sleeps until the frame is due and stamps
//! `t_capture_ns` then; with [`Pacing::Ahead`] it returns at once with `due_ns` set, so the
//! caller can prepare the sample ahead and publish it at `due_ns` itself; [`Pacing::Fast`]
//! ignores time (offline, benchmarks).
//!
//! **Time of a frame.** Frame `i` of a paced file or simulated source is due at
//! `start + i·period`, the same instant the recording's `gt.csv` / the simulator give frame `i`
//! (`t = i·period`) and the offline runner stamps it with, so radar and camera stamps mean the
//! same scenario time live and offline. `t_capture_ns` is when the frame is complete at the host
//! (DESIGN.md): for the UDP source the arrival of its last byte; for a paced source the due time,
//! or — when producing the frame (reading, or the simulator's synthesis, which is the simulated
//! sensor's own work) finished only after it was due — the moment it was ready. So end-to-end
//! latency never includes the synthesis of a frame that was ready in time, and a late simulator
//! shows up in the `late` histogram, not as pipeline latency.
//!
//! ```no_run
//! use rcmot_radar_ingest::{AdcSource, FileSource, Pacing};
//! let cfg = rcmot_radar::RadarConfig::from_file("configs/radar/awr1843_rad256.cfg").unwrap();
//! let mut src = FileSource::open("capture.bin", &cfg, Pacing::Sleep, false).unwrap();
//! let mut frame = vec![shm_types::CI16::default(); cfg.adc_frame_len()];
//! while let Some(f) = src.next_frame(&mut frame).unwrap() {
//!     println!("frame {} complete at {} ns", f.seq, f.t_capture_ns);
//! }
//! ```

#![warn(missing_docs)]

pub mod node;

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReadError, BinReader, FrameRead};
use rcmot_radar::udp::{
    DCA1000_FPGA_IP, DCA1000_HOST_IP, DEFAULT_DATA_PORT, Reassembler, ReassemblerConfig,
    ReassemblerStats, ReceiverError, UdpReceiver,
};
use shm_types::{CI16, FrameHeader, monotonic_ns, wall_ns};

/// Errors of the sources.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// Reading the capture file failed.
    #[error(transparent)]
    File(#[from] BinReadError),
    /// The capture holds no data.
    #[error("{path}: capture holds no frame")]
    EmptyCapture {
        /// The capture.
        path: PathBuf,
    },
    /// The UDP socket failed.
    #[error(transparent)]
    Udp(#[from] ReceiverError),
    /// A reassembled frame could not be decoded.
    #[error("decoding a reassembled DCA1000 frame: {0}")]
    Decode(#[from] rcmot_radar::dca1000::CodecError),
    /// The simulator failed.
    #[error("simulated radar: {0}")]
    Sim(String),
    /// The caller's buffer is not one ADC frame.
    #[error("output buffer has {got} samples, an ADC frame has {expected}")]
    BufferSize {
        /// Samples given.
        got: usize,
        /// Samples per frame.
        expected: usize,
    },
}

/// What a source reports about the frame it wrote into the caller's buffer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SourceFrame {
    /// Frame sequence number (file frame index, UDP stream frame index, simulator frame index).
    pub seq: u64,
    /// Monotonic time the frame was complete (with [`Pacing::Ahead`]: the due time).
    pub t_capture_ns: u64,
    /// Wall clock of the frame.
    pub t_wall_ns: u64,
    /// UDP packets lost inside this frame.
    pub lost_packets: u32,
    /// Bytes of this frame that are missing and zero-filled (lost packets, truncated capture):
    /// a frame with any is incomplete (`StageCounters::incomplete`, `missing_bytes`).
    pub zero_filled_bytes: u64,
    /// `FrameHeader::FLAG_*` bits (incomplete, simulated, replayed).
    pub flags: u32,
    /// When the frame is due (monotonic); 0 = not paced.
    pub due_ns: u64,
    /// Frames skipped before this one (outage, lost in the network).
    pub skipped_frames: u64,
    /// Frames skipped before this one because the source fell more than a frame period behind
    /// its schedule (the simulator on an overloaded CPU): not produced at all, counted as late.
    pub late_frames: u64,
}

impl SourceFrame {
    /// Part of the frame's data is missing (zero-filled).
    pub fn is_incomplete(&self) -> bool {
        self.zero_filled_bytes > 0
    }
}

/// How a source relates frames to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// Sleep until each frame is due, then return it.
    #[default]
    Sleep,
    /// Return at once with `due_ns` set; the caller waits and publishes.
    Ahead,
    /// As fast as possible, no time stamps from a schedule (`t_capture_ns` = read time).
    Fast,
}

/// A source of ADC frames decoding into caller memory.
pub trait AdcSource {
    /// Writes the next frame into `out` (`adc_frame_len()` samples). `Ok(None)`: nothing now
    /// (receive timeout, outage) or end of input — see [`finished`](Self::finished).
    fn next_frame(&mut self, out: &mut [CI16]) -> Result<Option<SourceFrame>, IngestError>;
    /// The nominal frame period.
    fn period_ns(&self) -> u64;
    /// Monotonic time before which the caller need not start producing the next frame (0 = at
    /// once). The simulator renders as late as its recent render times allow, so its synthesis
    /// does not compete for the CPU with the previous frame's way through the pipeline.
    fn next_start_ns(&self) -> u64 {
        0
    }
    /// True when no frame will ever come again.
    fn finished(&self) -> bool {
        false
    }
    /// Input units (UDP packets) rejected or unusable so far, cumulative: what the stage
    /// reports as `StageCounters::rejected`. Counted also while no frame comes.
    fn rejected(&self) -> u64 {
        0
    }
    /// Logs the source's own totals (a UDP source: packets, loss, rejects by reason) once,
    /// when the stage stops.
    fn log_summary(&self) {}
}

/// The runtime's blocking sleep (sources paced by themselves, [`Pacing::Sleep`]); the process
/// itself paces through its runner (`rcmot_ipc::runtime::sleep_until`).
pub use rcmot_ipc::runtime::sleep_until_ns;

/// Frames of a DCA1000 `.bin` capture, paced at the frame period or as fast as possible.
#[derive(Debug)]
pub struct FileSource {
    reader: BinReader,
    pacing: Pacing,
    looping: bool,
    period_ns: u64,
    start_ns: u64,
    seq: u64,
    done: bool,
    wall_start_ns: u64,
    outage_frames: u64,
}

impl FileSource {
    /// Opens `path` for frames of `cfg`; `looping` restarts at the end of the file.
    pub fn open(
        path: impl AsRef<Path>,
        cfg: &RadarConfig,
        pacing: Pacing,
        looping: bool,
    ) -> Result<Self, IngestError> {
        let reader = BinReader::open(path.as_ref(), cfg.adc_frame_bytes)?;
        if reader.file_bytes() == 0 {
            return Err(IngestError::EmptyCapture {
                path: path.as_ref().to_path_buf(),
            });
        }
        Ok(Self {
            reader,
            pacing,
            looping,
            period_ns: cfg.frame_period_ns().max(1),
            start_ns: monotonic_ns(),
            seq: 0,
            done: false,
            wall_start_ns: wall_ns(),
            outage_frames: 0,
        })
    }

    /// Schedules frame `i` at `start_ns + i·period` instead of from the open time.
    pub fn with_start_ns(mut self, start_ns: u64) -> Self {
        self.start_ns = start_ns;
        self
    }

    /// Moves to frame `index` of the file.
    pub fn seek_frame(&mut self, index: u64) -> Result<(), IngestError> {
        self.reader.seek_frame(index)?;
        Ok(())
    }

    /// Complete frames in the file.
    pub fn complete_frames(&self) -> u64 {
        self.reader.complete_frames()
    }

    /// All-zero frames passed over so far (a simulated radar outage: the sensor sent nothing).
    pub fn outage_frames(&self) -> u64 {
        self.outage_frames
    }

    /// Reads the next frame of the file (from the start again when looping) into `out`.
    fn read(&mut self, out: &mut [CI16]) -> Result<FrameRead, IngestError> {
        let mut read = self.reader.read_frame(out)?;
        if read == FrameRead::End && self.looping && self.seq > 0 {
            self.reader.seek_frame(0)?;
            read = self.reader.read_frame(out)?;
        }
        Ok(read)
    }
}

impl AdcSource for FileSource {
    fn next_frame(&mut self, out: &mut [CI16]) -> Result<Option<SourceFrame>, IngestError> {
        if self.done {
            return Ok(None);
        }
        // An all-zero frame is a recorded outage (`rcmot sim` writes one where the sensor sent
        // nothing): passed over, like the live simulator's outage and `rcmot replay`, and
        // reported as skipped before the next frame. At most one file's worth in a row, so an
        // all-zero looping capture still yields frames.
        let mut skipped = 0;
        let read = loop {
            let read = self.read(out)?;
            let outage = read != FrameRead::End
                && skipped <= self.reader.complete_frames()
                && out.iter().all(|s| s.re == 0 && s.im == 0);
            if !outage {
                break read;
            }
            skipped += 1;
            self.seq += 1;
            self.outage_frames += 1;
        };
        let (mut flags, zero_filled) = match read {
            FrameRead::End => {
                self.done = true;
                return Ok(None);
            }
            FrameRead::Truncated { bytes_missing, .. } => {
                (FrameHeader::FLAG_INCOMPLETE, bytes_missing as u64)
            }
            FrameRead::Complete { .. } => (0, 0),
        };
        flags |= FrameHeader::FLAG_REPLAYED;
        let seq = self.seq;
        self.seq += 1;
        let due = self.start_ns + seq * self.period_ns;
        let t_capture_ns = match self.pacing {
            Pacing::Sleep => {
                sleep_until_ns(due);
                monotonic_ns()
            }
            // Read ahead: complete at the due time, or when the read finished if that was later.
            Pacing::Ahead => due.max(monotonic_ns()),
            Pacing::Fast => monotonic_ns(),
        };
        tracing::trace!(seq, "file frame");
        Ok(Some(SourceFrame {
            seq,
            t_capture_ns,
            t_wall_ns: self.wall_start_ns + seq * self.period_ns,
            zero_filled_bytes: zero_filled,
            flags,
            due_ns: if self.pacing == Pacing::Fast { 0 } else { due },
            skipped_frames: skipped,
            ..SourceFrame::default()
        }))
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    fn finished(&self) -> bool {
        self.done
    }
}

/// Which datagrams a [`UdpSource`] takes: those from this IP address (and port, when given).
/// Parsed from `IP` or `IP:PORT` (`192.168.33.180`, `127.0.0.1:4098`, `[::1]:4098`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceFilter {
    /// The DCA1000's address.
    pub ip: IpAddr,
    /// Its source port; `None`: any.
    pub port: Option<u16>,
}

impl SourceFilter {
    /// Datagrams from `ip`, any port.
    pub fn ip(ip: impl Into<IpAddr>) -> Self {
        Self {
            ip: ip.into(),
            port: None,
        }
    }

    /// Whether a datagram from `from` passes (IPv4-mapped IPv6 addresses compare as IPv4).
    pub fn accepts(&self, from: SocketAddr) -> bool {
        from.ip().to_canonical() == self.ip.to_canonical()
            && self.port.is_none_or(|p| p == from.port())
    }
}

impl Default for SourceFilter {
    /// TI's DCA1000 FPGA address, 192.168.33.180, any port.
    fn default() -> Self {
        Self::ip(DCA1000_FPGA_IP)
    }
}

impl FromStr for SourceFilter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Ok(a) = s.parse::<SocketAddr>() {
            return Ok(Self {
                ip: a.ip(),
                port: Some(a.port()),
            });
        }
        s.parse::<IpAddr>()
            .map(Self::ip)
            .map_err(|_| format!("{s:?} is not an IP address or IP:PORT (e.g. 192.168.33.180)"))
    }
}

impl std::fmt::Display for SourceFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.port {
            Some(p) => write!(f, "{}", SocketAddr::new(self.ip, p)),
            None => write!(f, "{}", self.ip),
        }
    }
}

/// Settings of a [`UdpSource`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpSourceConfig {
    /// Where to listen: the host interface the DCA1000 sends to, data port 4098.
    pub bind: SocketAddr,
    /// The only sender accepted (the DCA1000); datagrams from elsewhere are rejected, counted.
    pub source: SourceFilter,
    /// Kernel receive buffer to ask for.
    pub rcvbuf_bytes: usize,
    /// Receive timeout; after a silent timeout partial frames are flushed (zero-filled).
    pub timeout: Duration,
    /// Tolerated reordering distance in bytes.
    pub reorder_window_bytes: usize,
    /// Plausibility window in frames (`ReassemblerConfig::window_frames`).
    pub window_frames: u32,
}

impl Default for UdpSourceConfig {
    /// TI's DCA1000 setup: bind 192.168.33.30:4098, accept 192.168.33.180.
    fn default() -> Self {
        Self {
            bind: SocketAddr::from((DCA1000_HOST_IP, DEFAULT_DATA_PORT)),
            source: SourceFilter::default(),
            rcvbuf_bytes: 8 << 20,
            timeout: Duration::from_millis(50),
            reorder_window_bytes: 64 * 1024,
            window_frames: ReassemblerConfig::default().window_frames,
        }
    }
}

/// Live DCA1000 frames from UDP, reassembled by byte count. Only datagrams from the configured
/// source are pushed; every packet is checked by the [`Reassembler`] (rejects counted by
/// reason in [`UdpSource::stats`]).
#[derive(Debug)]
pub struct UdpSource {
    receiver: UdpReceiver,
    reassembler: Reassembler,
    source: SourceFilter,
    period_ns: u64,
    seen_missing: u64,
}

impl UdpSource {
    /// Binds the socket for frames of `cfg`.
    pub fn bind(cfg: &RadarConfig, udp: UdpSourceConfig) -> Result<Self, IngestError> {
        let receiver = UdpReceiver::bind(udp.bind, udp.rcvbuf_bytes, udp.timeout)?;
        Ok(Self {
            receiver,
            reassembler: Reassembler::new(ReassemblerConfig {
                frame_bytes: cfg.adc_frame_bytes,
                reorder_window_bytes: udp.reorder_window_bytes,
                max_ready_frames: 2,
                window_frames: udp.window_frames,
                ..ReassemblerConfig::default()
            }),
            source: udp.source,
            period_ns: cfg.frame_period_ns().max(1),
            seen_missing: 0,
        })
    }

    /// The bound address (actual port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.receiver.local_addr()
    }

    /// Reassembly totals (packets, lost, duplicates, frames, rejects by reason ...).
    pub fn stats(&self) -> ReassemblerStats {
        self.reassembler.stats()
    }
}

impl AdcSource for UdpSource {
    fn next_frame(&mut self, out: &mut [CI16]) -> Result<Option<SourceFrame>, IngestError> {
        let expected = self.reassembler.config().frame_bytes / 4;
        if out.len() != expected {
            return Err(IngestError::BufferSize {
                got: out.len(),
                expected,
            });
        }
        loop {
            if let Some(r) = self.reassembler.pop_frame(out) {
                let info = r?;
                let missing = self.reassembler.stats().missing_frames;
                let skipped_frames = missing.saturating_sub(self.seen_missing);
                self.seen_missing = missing;
                return Ok(Some(SourceFrame {
                    seq: info.index,
                    t_capture_ns: info.t_complete_ns,
                    t_wall_ns: wall_ns(),
                    lost_packets: info.lost_packets,
                    zero_filled_bytes: info.zero_filled_bytes,
                    flags: if info.zero_filled_bytes > 0 {
                        FrameHeader::FLAG_INCOMPLETE
                    } else {
                        0
                    },
                    due_ns: 0,
                    skipped_frames,
                    late_frames: 0,
                }));
            }
            match self.receiver.recv_from()? {
                Some((packet, from)) => {
                    if !self.source.accepts(from) {
                        self.reassembler.count_foreign();
                        tracing::trace!(%from, "datagram from a foreign source rejected");
                    } else if let Err(e) = self.reassembler.push(packet, monotonic_ns()) {
                        tracing::trace!("malformed DCA1000 packet rejected: {e}");
                    }
                }
                None => {
                    if self.reassembler.flush(monotonic_ns()) == 0 {
                        return Ok(None);
                    }
                }
            }
        }
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    fn rejected(&self) -> u64 {
        self.reassembler.stats().unused_packets()
    }

    fn log_summary(&self) {
        let s = self.stats();
        let r = s.rejected;
        tracing::info!(
            source = %self.source,
            packets = s.packets,
            frames = s.frames,
            incomplete_frames = s.incomplete_frames,
            missing_bytes = s.missing_bytes,
            missing_frames = s.missing_frames,
            lost_packets = s.lost_packets,
            duplicate_packets = s.duplicate_packets,
            late_packets = s.late_packets,
            sync_packets = s.sync_packets,
            restarts = s.stream_restarts,
            resyncs = s.resyncs,
            rejected = r.total(),
            rejected_foreign_source = r.foreign_source,
            rejected_too_short = r.too_short,
            rejected_too_long = r.too_long,
            rejected_empty = r.empty,
            rejected_odd_length = r.odd_length,
            rejected_odd_byte_count = r.odd_byte_count,
            rejected_byte_count_overflow = r.byte_count_overflow,
            rejected_inconsistent = r.inconsistent,
            rejected_far_ahead = r.far_ahead,
            rejected_far_behind = r.far_behind,
            "udp source stopped"
        );
    }
}

/// Simulated frames (feature `sim`) from `rcmot_sim::live::LiveRadar`, on the shared simulation clock: frame `i`
/// shows the scenario at time `i·period` and is due at `epoch + i·period` (see the module docs
/// for `t_capture_ns`); during a radar outage it is skipped (counted in `skipped_frames` of the
/// next frame, nothing returned). A source more than one period behind its schedule skips
/// ahead to the current frame (counted in `late_frames`) instead of falling further behind.
#[cfg(feature = "sim")]
#[derive(Debug)]
pub struct SimSource {
    radar: rcmot_sim::live::LiveRadar,
    epoch_ns: u64,
    period_ns: u64,
    next_index: u64,
    pacing: Pacing,
    skipped: u64,
    late: u64,
    /// Recent maximum render time (decays by 1/16 per frame).
    render_hi_ns: u64,
    /// Render each frame as soon as the previous one is out ([`SimSource::render_asap`]).
    render_asap: bool,
}

/// Safety margin of [`SimSource::next_start_ns`] on top of 1.5 × the recent render time.
#[cfg(feature = "sim")]
const RENDER_MARGIN_NS: u64 = 2_000_000;

#[cfg(feature = "sim")]
impl SimSource {
    /// `scenario` = preset name or TOML path; `epoch_ns` = the run's simulation epoch
    /// (monotonic; the camera gets the same). Starts at the first frame not yet due
    /// (`epoch + i·period ≥ now`).
    pub fn new(
        scenario: &str,
        cfg: &RadarConfig,
        seed: u64,
        epoch_ns: u64,
    ) -> Result<Self, IngestError> {
        let radar = rcmot_sim::live::LiveRadar::new(scenario, cfg, seed)
            .map_err(|e| IngestError::Sim(format!("scenario {scenario:?}: {e}")))?;
        let period_ns = radar.period_ns().max(1);
        let now = monotonic_ns();
        let next_index = now.saturating_sub(epoch_ns).div_ceil(period_ns);
        Ok(Self {
            radar,
            epoch_ns,
            period_ns,
            next_index,
            pacing: Pacing::Sleep,
            skipped: 0,
            late: 0,
            // Until measured, assume a render takes most of a period: start early.
            render_hi_ns: period_ns / 2,
            render_asap: false,
        })
    }

    /// Chooses the pacing (default [`Pacing::Sleep`]).
    pub fn with_pacing(mut self, pacing: Pacing) -> Self {
        self.pacing = pacing;
        self
    }

    /// With `true`, [`AdcSource::next_start_ns`] is 0: each frame is rendered right after the
    /// previous one was returned, overlapping the previous frame's processing (for comparison).
    pub fn render_asap(mut self, asap: bool) -> Self {
        self.render_asap = asap;
        self
    }

    /// Starts at frame `index` instead of the current one.
    pub fn with_first_frame(mut self, index: u64) -> Self {
        self.next_index = index;
        self
    }
}

#[cfg(feature = "sim")]
impl AdcSource for SimSource {
    fn next_frame(&mut self, out: &mut [CI16]) -> Result<Option<SourceFrame>, IngestError> {
        if self.pacing != Pacing::Fast {
            // More than a period behind (frame `i` was due before `now − period`): skip to the
            // oldest frame less than a period overdue.
            let now = monotonic_ns();
            let current = now.saturating_sub(self.epoch_ns) / self.period_ns;
            if self.next_index < current {
                let n = current - self.next_index;
                tracing::debug!(
                    from = self.next_index,
                    frames = n,
                    "behind schedule: skipping"
                );
                self.late += n;
                self.next_index = current;
            }
        }
        let i = self.next_index;
        self.next_index += 1;
        let due = self.epoch_ns + i * self.period_ns;
        if self.pacing == Pacing::Sleep {
            sleep_until_ns(due);
        }
        let t0 = monotonic_ns();
        let up = self
            .radar
            .try_frame(i, out)
            .map_err(|e| IngestError::Sim(e.to_string()))?;
        let ready = monotonic_ns();
        let took = ready.saturating_sub(t0);
        self.render_hi_ns = took.max(self.render_hi_ns - self.render_hi_ns / 16);
        if !up {
            self.skipped += 1;
            tracing::trace!(frame = i, "radar outage: frame skipped");
            return Ok(None);
        }
        let t_capture_ns = match self.pacing {
            Pacing::Sleep | Pacing::Fast => ready,
            // Rendered ahead: complete at the due time, or when it was ready if that was later.
            Pacing::Ahead => due.max(ready),
        };
        Ok(Some(SourceFrame {
            seq: i,
            t_capture_ns,
            t_wall_ns: wall_ns(),
            flags: FrameHeader::FLAG_SIMULATED,
            due_ns: due,
            skipped_frames: std::mem::take(&mut self.skipped),
            late_frames: std::mem::take(&mut self.late),
            ..SourceFrame::default()
        }))
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// With [`Pacing::Ahead`]: the next frame's due time minus 1.5 × the recent maximum render
    /// time minus a 2 ms margin (at least one period ahead at most).
    fn next_start_ns(&self) -> u64 {
        if self.pacing != Pacing::Ahead || self.render_asap {
            return 0;
        }
        let due = self.epoch_ns + self.next_index * self.period_ns;
        let lead =
            (self.render_hi_ns + self.render_hi_ns / 2 + RENDER_MARGIN_NS).min(self.period_ns);
        due.saturating_sub(lead)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rcmot_radar::dca1000::BinWriter;

    const TINY: &str = "channelCfg 15 5 0\nadcCfg 2 1\nprofileCfg 0 77 7 6 35 0 0 30 1 16 10000 0 0 30\n\
         chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nframeCfg 0 1 4 0 5 1 0\n";

    #[test]
    fn file_source_paces_without_drift_and_loops() {
        let cfg = RadarConfig::parse(TINY, "tiny.cfg").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("adc.bin");
        let mut w = BinWriter::create(&p, cfg.adc_frame_len()).unwrap();
        // Content k + 1: an all-zero frame would be a recorded outage (passed over).
        for k in 1..4i16 {
            w.write_frame(&vec![CI16 { re: k, im: -k }; cfg.adc_frame_len()])
                .unwrap();
        }
        w.finish().unwrap();
        let start = monotonic_ns();
        let mut src = FileSource::open(&p, &cfg, Pacing::Sleep, true)
            .unwrap()
            .with_start_ns(start);
        let mut buf = vec![CI16::default(); cfg.adc_frame_len()];
        let period = src.period_ns();
        assert_eq!(period, 5_000_000);
        for i in 0..5u64 {
            let f = src.next_frame(&mut buf).unwrap().unwrap();
            assert_eq!(f.seq, i);
            assert_eq!(f.due_ns, start + i * period);
            assert!(f.t_capture_ns >= f.due_ns, "never early");
            assert_eq!(buf[0].re, (i % 3) as i16 + 1, "looped content");
            assert!(f.flags & FrameHeader::FLAG_REPLAYED != 0);
        }
        let mut once = FileSource::open(&p, &cfg, Pacing::Fast, false).unwrap();
        let mut n = 0;
        while once.next_frame(&mut buf).unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, 3);
        assert!(once.finished());
    }

    #[test]
    fn all_zero_frames_are_outages_passed_over_and_counted() {
        let cfg = RadarConfig::parse(TINY, "tiny.cfg").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("adc.bin");
        let mut w = BinWriter::create(&p, cfg.adc_frame_len()).unwrap();
        for k in [1i16, 0, 0, 2] {
            w.write_frame(&vec![CI16 { re: k, im: k }; cfg.adc_frame_len()])
                .unwrap();
        }
        w.finish().unwrap();
        let mut src = FileSource::open(&p, &cfg, Pacing::Fast, false).unwrap();
        let mut buf = vec![CI16::default(); cfg.adc_frame_len()];
        let a = src.next_frame(&mut buf).unwrap().unwrap();
        assert_eq!((a.seq, a.skipped_frames, buf[0].re), (0, 0, 1));
        let b = src.next_frame(&mut buf).unwrap().unwrap();
        // The frame after the outage keeps its own index: frame times stay the recording's.
        assert_eq!((b.seq, b.skipped_frames, buf[0].re), (3, 2, 2));
        assert!(src.next_frame(&mut buf).unwrap().is_none());
        assert_eq!(src.outage_frames(), 2);
        // A capture that is all zeros still yields frames (at most one file's worth skipped).
        let z = dir.path().join("zero.bin");
        let mut w = BinWriter::create(&z, cfg.adc_frame_len()).unwrap();
        for _ in 0..2 {
            w.write_frame(&vec![CI16::default(); cfg.adc_frame_len()])
                .unwrap();
        }
        w.finish().unwrap();
        let mut src = FileSource::open(&z, &cfg, Pacing::Fast, true).unwrap();
        assert!(src.next_frame(&mut buf).unwrap().is_some());
    }

    #[cfg(feature = "sim")]
    #[test]
    fn sim_source_follows_the_shared_epoch() {
        let cfg = RadarConfig::parse(
            include_str!("../../../configs/radar/awr1843_rad256.cfg"),
            "default",
        )
        .unwrap();
        let period = cfg.frame_period_ns();
        let epoch = monotonic_ns().saturating_sub(20 * period) + period / 2;
        let src = SimSource::new("controlled-1", &cfg, 7, epoch).unwrap();
        assert_eq!(src.next_index, 20, "starts at the first frame not yet due");
        // Epoch in the future: frames start at 0 and are rendered ahead, stamped at their due
        // time `epoch + i·period` (the scenario time of the frame's content).
        let epoch = monotonic_ns() + 2 * period;
        let mut src = SimSource::new("controlled-1", &cfg, 7, epoch)
            .unwrap()
            .with_pacing(Pacing::Ahead);
        assert_eq!(src.next_index, 0);
        let mut buf = vec![CI16::default(); cfg.adc_frame_len()];
        let mut seqs = Vec::new();
        while seqs.len() < 2 {
            if let Some(f) = src.next_frame(&mut buf).unwrap() {
                assert_eq!(f.due_ns, epoch + f.seq * period);
                assert!(f.t_capture_ns >= f.due_ns);
                assert!(f.flags & FrameHeader::FLAG_SIMULATED != 0);
                assert_eq!(f.late_frames, 0);
                seqs.push(f.seq);
            }
            assert!(src.next_index < 1000, "no frames at all");
        }
        assert!(buf.iter().any(|s| s.re != 0), "rendered something");
        let start = src.next_start_ns();
        let due = epoch + src.next_index * period;
        assert!(start < due && start + period >= due, "{start} vs due {due}");
        // Far behind its schedule, the source skips ahead and counts the skipped frames.
        let mut behind = SimSource::new("controlled-1", &cfg, 7, monotonic_ns() - 40 * period)
            .unwrap()
            .with_pacing(Pacing::Ahead)
            .with_first_frame(0);
        let f = loop {
            if let Some(f) = behind.next_frame(&mut buf).unwrap() {
                break f;
            }
        };
        assert!(f.late_frames >= 39 && f.seq >= 39, "{f:?}");
        assert!(f.t_capture_ns >= f.due_ns);
        assert!(SimSource::new("no-such-preset", &cfg, 7, epoch).is_err());
    }

    #[test]
    fn empty_capture_is_an_error() {
        let cfg = RadarConfig::parse(TINY, "tiny.cfg").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("empty.bin");
        std::fs::write(&p, b"").unwrap();
        let e = FileSource::open(&p, &cfg, Pacing::Fast, false).unwrap_err();
        assert!(e.to_string().contains("empty.bin"), "{e}");
    }
}
