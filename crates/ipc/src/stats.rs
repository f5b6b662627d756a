//! Frame accounting: what every stage counts so that nothing is dropped silently.
//!
//! [`InputPort`] is the per-input bookkeeping every consuming process does on each received
//! sample (count it, count the sequence gap before it, record its hop latency):
//!
//! ```
//! use rcmot_ipc::{InputPort, LatencySet, StageCounters};
//! use shm_types::{FrameHeader, Stage};
//!
//! let (mut counters, mut latency) = (StageCounters::default(), LatencySet::new());
//! let mut adc_in = InputPort::register(&mut latency, "hop.adc", Stage::RadarIngest).unwrap();
//! let mut frame = FrameHeader { seq: 7, ..Default::default() };
//! frame.stamp(Stage::RadarIngest, 1_000);
//! adc_in.record(&mut counters, &mut latency, &frame, 1_250);
//! assert_eq!(counters.received, 1);
//! assert_eq!(latency.get(adc_in.hop()).unwrap().max(), 250);
//! ```

use shm_types::{FrameHeader, Stage};

use crate::latency::{LatencyId, LatencySet, RegisterError};
use crate::telemetry::TelemetryPublisher;

/// Cumulative frame counters of one process since it started (sent in every telemetry header).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageCounters {
    /// Input samples received (all inputs together).
    pub received: u64,
    /// Input samples fully processed (their output, if any, published).
    pub processed: u64,
    /// Input frames that never arrived: gaps in the per-source `FrameHeader::seq` (iceoryx2 safe
    /// overflow of this process's queue, *or* frames missing upstream; a report gets the
    /// per-hop loss as this count minus the upstream stage's).
    pub dropped_overflow: u64,
    /// Input frames received but discarded as too old.
    pub dropped_late: u64,
    /// Input frames whose processing failed (bad data); counted, not published.
    pub errors: u64,
    /// Frames produced by a source stage (ingest, camera); 0 elsewhere.
    pub produced: u64,
    /// Frames published with part of their data missing (zero-filled), e.g. lost UDP packets.
    pub incomplete: u64,
    /// Bytes of sensor data missing from published frames (zero-filled), cumulative.
    pub missing_bytes: u64,
    /// Input units rejected before they became frames (forged or stray packets, bad rows).
    pub rejected: u64,
}

/// Detects gaps in the sequence numbers of one input stream.
///
/// A sequence number that goes backwards (or repeats) means the upstream source restarted; the
/// tracker re-synchronises without counting a gap.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<u64>,
    restarts: u64,
}

impl SeqTracker {
    /// A tracker that has seen nothing yet.
    pub const fn new() -> Self {
        Self {
            last: None,
            restarts: 0,
        }
    }

    /// Records `seq` and returns how many sequence numbers were skipped since the previous one.
    pub fn observe(&mut self, seq: u64) -> u64 {
        let gap = match self.last {
            Some(last) if seq > last => seq - last - 1,
            Some(_) => {
                self.restarts += 1;
                0
            }
            None => 0,
        };
        self.last = Some(seq);
        gap
    }

    /// The last sequence number seen.
    pub fn last(&self) -> Option<u64> {
        self.last
    }

    /// How often the sequence went backwards (upstream restarts).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

/// The bookkeeping of one input stream of a process: its [`SeqTracker`], the histogram of its
/// hop latency (upstream stage's publish stamp → received here) and that upstream stage.
///
/// [`InputPort::on_receive`] is what a process main calls for every sample it takes from the
/// input: `received += 1`, `dropped_overflow += gap in seq`, and `t_rx − frame.stamp_of(upstream)`
/// into the hop histogram when the frame carries that stamp. Plain integer work and a histogram
/// record: it never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputPort {
    seq: SeqTracker,
    hop: LatencyId,
    upstream: Stage,
}

impl InputPort {
    /// An input whose hop latency goes into the (already registered) histogram `hop`.
    pub const fn new(hop: LatencyId, upstream: Stage) -> Self {
        Self {
            seq: SeqTracker::new(),
            hop,
            upstream,
        }
    }

    /// Registers the hop histogram `hop_name` (e.g. `"hop.adc"`) in `latency` and returns the
    /// input (allocates: do it at start-up, in the order the histograms should be reported).
    pub fn register(
        latency: &mut LatencySet,
        hop_name: &'static str,
        upstream: Stage,
    ) -> Result<Self, RegisterError> {
        Ok(Self::new(latency.register(hop_name)?, upstream))
    }

    /// Accounts for one sample with header `frame` received at `t_rx` (monotonic ns) in the
    /// process's telemetry counters and histograms.
    pub fn on_receive(&mut self, tel: &mut TelemetryPublisher, frame: &FrameHeader, t_rx: u64) {
        self.record(&mut tel.counters, &mut tel.latency, frame, t_rx);
    }

    /// [`InputPort::on_receive`] on explicit counters and histograms.
    pub fn record(
        &mut self,
        counters: &mut StageCounters,
        latency: &mut LatencySet,
        frame: &FrameHeader,
        t_rx: u64,
    ) {
        counters.received += 1;
        counters.dropped_overflow += self.seq.observe(frame.seq);
        if let Some(t) = frame.stamp_of(self.upstream) {
            latency.record(self.hop, t_rx.saturating_sub(t));
        }
    }

    /// The sequence tracker of this input (last seq, upstream restarts).
    pub fn seq(&self) -> &SeqTracker {
        &self.seq
    }

    /// The hop histogram's id.
    pub fn hop(&self) -> LatencyId {
        self.hop
    }

    /// The stage whose publish stamp starts the hop.
    pub fn upstream(&self) -> Stage {
        self.upstream
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64, stamps: &[(Stage, u64)]) -> FrameHeader {
        let mut f = FrameHeader {
            seq,
            ..Default::default()
        };
        for &(stage, t) in stamps {
            f.stamp(stage, t);
        }
        f
    }

    #[test]
    fn input_port_counts_gaps_and_records_hops() {
        let mut counters = StageCounters::default();
        let mut latency = LatencySet::new();
        let other = latency.register("proc").unwrap();
        let mut port = InputPort::register(&mut latency, "hop.rad", Stage::RadarFft).unwrap();
        assert_eq!(port.upstream(), Stage::RadarFft);
        assert_eq!(
            latency.iter().map(|(n, _)| n).collect::<Vec<_>>(),
            ["proc", "hop.rad"]
        );

        port.record(
            &mut counters,
            &mut latency,
            &frame(3, &[(Stage::RadarFft, 1_000)]),
            1_400,
        );
        // Two frames lost (4, 5); only the upstream stage's stamp counts, not earlier ones.
        let f = frame(6, &[(Stage::RadarIngest, 10), (Stage::RadarFft, 2_000)]);
        port.record(&mut counters, &mut latency, &f, 2_600);
        // No stamp of the upstream stage: counted, no hop recorded.
        port.record(
            &mut counters,
            &mut latency,
            &frame(7, &[(Stage::RadarIngest, 10)]),
            9_999,
        );
        // A stamp later than the receive time (clock of another host): saturates, recorded as 1.
        port.record(
            &mut counters,
            &mut latency,
            &frame(8, &[(Stage::RadarFft, 5_000)]),
            4_000,
        );
        // Upstream restart: no gap counted.
        port.record(&mut counters, &mut latency, &frame(0, &[]), 5_000);

        assert_eq!(counters.received, 5);
        assert_eq!(counters.dropped_overflow, 2);
        assert_eq!(
            counters,
            StageCounters {
                received: 5,
                dropped_overflow: 2,
                ..Default::default()
            }
        );
        assert_eq!(port.seq().last(), Some(0));
        assert_eq!(port.seq().restarts(), 1);
        let hop = latency.get(port.hop()).unwrap();
        assert_eq!(hop.len(), 3);
        assert_eq!(hop.min(), 1);
        assert_eq!(hop.max(), 600);
        assert_eq!(latency.get(other).unwrap().len(), 0);
    }

    #[test]
    fn input_port_names_are_checked_at_registration() {
        let mut latency = LatencySet::new();
        InputPort::register(&mut latency, "hop.radar", Stage::RadarDetect).unwrap();
        assert!(InputPort::register(&mut latency, "hop.radar", Stage::RadarDetect).is_err());
    }

    #[test]
    fn gaps_and_restarts() {
        let mut t = SeqTracker::new();
        assert_eq!(t.observe(5), 0);
        assert_eq!(t.observe(6), 0);
        assert_eq!(t.observe(9), 2);
        assert_eq!(t.observe(0), 0);
        assert_eq!(t.restarts(), 1);
        assert_eq!(t.observe(1), 0);
        assert_eq!(t.observe(1), 0);
        assert_eq!(t.restarts(), 2);
        assert_eq!(t.last(), Some(1));
    }
}
