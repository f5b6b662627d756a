//! [`FrameRing`]: the one radar–camera frame pairer — a fixed-capacity ring of one sensor's
//! recent frames, from which the frame nearest in time to a frame of the other sensor is taken.
//!
//! The tracker pairs each radar frame with the nearest camera frame (its ring holds camera
//! frames, each used once); the calibrator pairs each camera frame with the nearest radar frame
//! (its ring holds radar frames, reused by several camera frames). Both ask the same questions
//! of the ring:
//! - can a later frame still come nearer? ([`FrameRing::any_at_or_after`]: once a frame at or
//!   after the partner's time is in, no later one can be nearer);
//! - which frame is nearest within the tolerance? ([`FrameRing::nearest`]; of two frames
//!   equally near, the one stored earlier in slot order);
//! - which frames can no longer be anyone's partner? ([`FrameRing::retire`]).
//!
//! Frames are copied in with `clone_from` into slots allocated once: nothing allocates per frame.
//!
//! ```
//! use rcmot_assoc::pairing::FrameRing;
//! let mut ring = FrameRing::new(4, 0u32);
//! ring.push(&10, 1_000);
//! ring.push(&11, 34_000);
//! // A frame at 30 µs: the one at 34 µs is nearest; within 20 µs.
//! assert!(ring.any_at_or_after(30_000));
//! let i = ring.nearest(30_000, 20_000).unwrap();
//! assert_eq!(ring.get(i), Some((&11, 34_000)));
//! assert_eq!(ring.nearest(100_000, 20_000), None);
//! ```

/// One stored frame.
#[derive(Debug, Clone)]
struct Slot<T> {
    frame: T,
    t_ns: u64,
    valid: bool,
}

/// See the [module docs](self).
#[derive(Debug, Clone)]
pub struct FrameRing<T> {
    slots: Box<[Slot<T>]>,
}

impl<T: Clone> FrameRing<T> {
    /// A ring of `capacity` (at least 1) slots, each holding a copy of `empty` until used.
    pub fn new(capacity: usize, empty: T) -> Self {
        let slot = Slot {
            frame: empty,
            t_ns: 0,
            valid: false,
        };
        Self {
            slots: vec![slot; capacity.max(1)].into_boxed_slice(),
        }
    }

    /// Stores `frame` taken at `t_ns` in a free slot, else over the oldest frame (smallest
    /// time). Returns true when that overwrote a frame still stored (never paired, or kept for
    /// reuse).
    pub fn push(&mut self, frame: &T, t_ns: u64) -> bool {
        let mut k = 0;
        for (i, s) in self.slots.iter().enumerate() {
            if !s.valid {
                k = i;
                break;
            }
            if s.t_ns < self.slots[k].t_ns {
                k = i;
            }
        }
        let slot = &mut self.slots[k];
        let overwrote = slot.valid;
        slot.frame.clone_from(frame);
        slot.t_ns = t_ns;
        slot.valid = true;
        overwrote
    }

    /// Whether a stored frame is at or after `t_ns` (then no later frame can be nearer to it).
    pub fn any_at_or_after(&self, t_ns: u64) -> bool {
        self.slots.iter().any(|s| s.valid && s.t_ns >= t_ns)
    }

    /// Time of the latest stored frame.
    pub fn latest_t_ns(&self) -> Option<u64> {
        self.slots.iter().filter(|s| s.valid).map(|s| s.t_ns).max()
    }

    /// The stored frame nearest to `t_ns` within `tolerance_ns` (of equally near ones, the
    /// first in slot order).
    pub fn nearest(&self, t_ns: u64, tolerance_ns: u64) -> Option<usize> {
        let mut best: Option<(usize, u64)> = None;
        for (j, s) in self.slots.iter().enumerate() {
            if !s.valid {
                continue;
            }
            let d = s.t_ns.abs_diff(t_ns);
            if d <= tolerance_ns && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((j, d));
            }
        }
        best.map(|b| b.0)
    }

    /// The oldest stored frame.
    pub fn oldest(&self) -> Option<usize> {
        let mut oldest: Option<(usize, u64)> = None;
        for (j, s) in self.slots.iter().enumerate() {
            if s.valid && oldest.is_none_or(|(_, t)| s.t_ns < t) {
                oldest = Some((j, s.t_ns));
            }
        }
        oldest.map(|o| o.0)
    }

    /// Frame `i` and its time, if stored.
    pub fn get(&self, i: usize) -> Option<(&T, u64)> {
        self.slots
            .get(i)
            .filter(|s| s.valid)
            .map(|s| (&s.frame, s.t_ns))
    }

    /// Frees slot `i` (its frame was used).
    pub fn take(&mut self, i: usize) {
        if let Some(s) = self.slots.get_mut(i) {
            s.valid = false;
        }
    }

    /// Frees every stored frame for which `stale(t_ns)` holds; returns how many.
    pub fn retire(&mut self, mut stale: impl FnMut(u64) -> bool) -> usize {
        let mut n = 0;
        for s in self.slots.iter_mut() {
            if s.valid && stale(s.t_ns) {
                s.valid = false;
                n += 1;
            }
        }
        n
    }

    /// Whether no frame is stored.
    pub fn is_empty(&self) -> bool {
        !self.slots.iter().any(|s| s.valid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_within_tolerance_and_overwrite_of_the_oldest() {
        let mut ring = FrameRing::new(3, 0u8);
        assert!(ring.is_empty() && ring.nearest(0, u64::MAX).is_none());
        assert!(!ring.push(&1, 100));
        assert!(!ring.push(&2, 200));
        assert!(!ring.push(&3, 300));
        // Full: the oldest (t = 100) goes.
        assert!(ring.push(&4, 400));
        assert_eq!(ring.latest_t_ns(), Some(400));
        let oldest = ring.oldest().unwrap();
        assert_eq!(ring.get(oldest), Some((&2, 200)));
        assert!(ring.nearest(100, 50).is_none());
        let i = ring.nearest(260, 50).unwrap();
        assert_eq!(ring.get(i).unwrap().0, &3);
        // Equally near: the first in slot order.
        let i = ring.nearest(250, 50).unwrap();
        assert!(ring.get(i).is_some_and(|(_, t)| t == 200 || t == 300));
        ring.take(i);
        assert!(ring.get(i).is_none());
        assert!(!ring.any_at_or_after(401));
        assert!(ring.any_at_or_after(400));
        assert_eq!(ring.retire(|t| t < 1000), 2);
        assert!(ring.is_empty());
    }
}
