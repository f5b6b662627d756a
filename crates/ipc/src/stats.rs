//! Frame accounting: what every stage counts so that nothing is dropped silently.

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

#[cfg(test)]
mod tests {
    use super::*;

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
