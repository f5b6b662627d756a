//! Latency histograms (HdrHistogram), recorded without allocation on the frame path.
//!
//! ```
//! use rcmot_ipc::LatencySet;
//! let mut set = LatencySet::new();
//! let proc_id = set.register("proc").unwrap();
//! set.record(proc_id, 1_500_000); // 1.5 ms in ns
//! assert_eq!(set.get(proc_id).unwrap().len(), 1);
//! ```

use hdrhistogram::Histogram;

/// Highest trackable value: 10 s in nanoseconds (larger values saturate to it).
pub const HIST_MAX_NS: u64 = 10_000_000_000;
/// Significant decimal digits of every histogram.
pub const HIST_SIGFIG: u8 = 3;

/// Index of a histogram in a [`LatencySet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencyId(usize);

/// Errors of [`LatencySet::register`].
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// The name is registered already.
    #[error("latency histogram {0:?} registered twice")]
    Duplicate(String),
    /// The name is empty or longer than 64 bytes.
    #[error("latency histogram name {0:?} must be 1..=64 bytes")]
    BadName(String),
    /// hdrhistogram refused the bounds (cannot happen with the constants above).
    #[error("creating histogram {name:?}: {reason}")]
    Create {
        /// Histogram name.
        name: String,
        /// hdrhistogram's reason.
        reason: String,
    },
}

/// Named nanosecond histograms of one process (names such as `proc`, `age`, `hop.adc`,
/// `e2e.radar`; see docs/ipc.md for the ones each process records).
#[derive(Debug, Default)]
pub struct LatencySet {
    names: Vec<&'static str>,
    hists: Vec<Histogram<u64>>,
}

impl LatencySet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Creates the histogram `name` (allocates; do it at start-up).
    pub fn register(&mut self, name: &'static str) -> Result<LatencyId, RegisterError> {
        if name.is_empty() || name.len() > 64 {
            return Err(RegisterError::BadName(name.to_owned()));
        }
        if self.names.contains(&name) {
            return Err(RegisterError::Duplicate(name.to_owned()));
        }
        let h = Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG).map_err(|e| {
            RegisterError::Create {
                name: name.to_owned(),
                reason: format!("{e:?}"),
            }
        })?;
        self.names.push(name);
        self.hists.push(h);
        Ok(LatencyId(self.hists.len() - 1))
    }

    /// Records `ns` (0 is recorded as 1 ns; values above [`HIST_MAX_NS`] saturate). Never
    /// allocates.
    pub fn record(&mut self, id: LatencyId, ns: u64) {
        if let Some(h) = self.hists.get_mut(id.0) {
            h.saturating_record(ns.max(1));
        }
    }

    /// The histogram `id`.
    pub fn get(&self, id: LatencyId) -> Option<&Histogram<u64>> {
        self.hists.get(id.0)
    }

    /// `(name, histogram)` pairs in registration order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &Histogram<u64>)> {
        self.names.iter().copied().zip(self.hists.iter())
    }

    /// Number of histograms.
    pub fn len(&self) -> usize {
        self.hists.len()
    }

    /// True without histograms.
    pub fn is_empty(&self) -> bool {
        self.hists.is_empty()
    }

    /// Clears every histogram (start of a new telemetry interval); keeps the memory.
    pub fn reset(&mut self) {
        for h in &mut self.hists {
            h.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn register_record_reset() {
        let mut s = LatencySet::new();
        let a = s.register("proc").expect("a");
        let b = s.register("age").expect("b");
        assert!(s.register("proc").is_err());
        assert!(s.register("").is_err());
        s.record(a, 0);
        s.record(a, 2_000);
        s.record(b, u64::MAX);
        assert_eq!(s.get(a).map(|h| h.len()), Some(2));
        let max = s.get(b).map(|h| h.max()).unwrap_or(0);
        assert!(max >= HIST_MAX_NS / 2, "{max}");
        s.reset();
        assert_eq!(s.get(a).map(|h| h.len()), Some(0));
        assert_eq!(
            s.iter().map(|(n, _)| n).collect::<Vec<_>>(),
            ["proc", "age"]
        );
    }
}
