//! Block-based sampling of point pairs (the paper's spatial balancing) and the Up/Down split.
//!
//! The image is divided into `block_px × block_px` blocks; only every `stride`-th block in both
//! directions is kept (stride 2 = "every other block"), and in each kept block the pair whose
//! image point lies nearest the block centre is selected. This spreads the pairs evenly over the
//! image so that dense regions (a road lane, a queue of people) do not dominate the fit.
//!
//! ```
//! use rcmot_calibrate::sampling::{BlockSampler, SamplingConfig};
//! let mut s = BlockSampler::new(SamplingConfig { block_px: 5, stride: 2, ..Default::default() }, 20, 20);
//! let pts = [(1.0, 1.0), (2.0, 3.0), (7.0, 2.0), (12.0, 2.0), (14.0, 4.0), (2.0, 12.0)];
//! let mut out = Vec::new();
//! s.sample(pts.iter().copied().enumerate().map(|(i, (u, v))| (i, u, v)), &mut out);
//! assert_eq!(out, vec![1, 3, 5]);
//! ```

/// Sampling settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingConfig {
    /// Block edge in pixels (paper: 5).
    pub block_px: u32,
    /// Keep every `stride`-th block in u and v (paper: 2, every other block). 1 keeps all.
    pub stride: u32,
    /// Split the pairs at `v = split_ratio · H` into an upper and a lower homography.
    pub updown: bool,
    /// Split row as a fraction of the image height (paper: 2/3).
    pub split_ratio: f32,
}

impl Default for SamplingConfig {
    fn default() -> Self {
        Self {
            block_px: 5,
            stride: 2,
            updown: true,
            split_ratio: 2.0 / 3.0,
        }
    }
}

/// Which homography a pair belongs to under the Up/Down split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// `v < split_v` (far, upper image part).
    Upper,
    /// `v ≥ split_v` (near, lower image part).
    Lower,
}

/// The part of image row `v` for a split at `split_v_px` (same rule as
/// `shm_types::Calibration::matrix_for`).
pub fn part_of(v: f32, split_v_px: f32) -> Part {
    if v < split_v_px {
        Part::Upper
    } else {
        Part::Lower
    }
}

/// Block sampler with reusable buffers. Its memory grows with the number of points it is given,
/// never with the image size or the point coordinates (a pair at u = 1e7 costs what any other
/// pair costs): candidates are sorted by block instead of being binned into a per-block table.
#[derive(Debug, Clone)]
pub struct BlockSampler {
    cfg: SamplingConfig,
    width: u32,
    height: u32,
    /// Candidates of the current call: (block key, squared distance to the block centre,
    /// arrival order, index of the pair).
    cand: Vec<(u64, f32, u32, usize)>,
}

impl BlockSampler {
    /// A sampler for a `width × height` image.
    pub fn new(cfg: SamplingConfig, width: u32, height: u32) -> Self {
        Self {
            cfg,
            width,
            height,
            cand: Vec::new(),
        }
    }

    /// The same sampler with room for `points` points per call, so calls with up to that many
    /// points allocate nothing.
    pub fn with_capacity(mut self, points: usize) -> Self {
        self.cand.reserve(points);
        self
    }

    /// Adapts to a new image size (allocates nothing).
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
    }

    /// Number of kept blocks along u and v.
    fn kept_dims(&self) -> (u64, u64) {
        let b = self.cfg.block_px.max(1);
        let s = self.cfg.stride.max(1);
        let nu = self.width.div_ceil(b);
        let nv = self.height.div_ceil(b);
        (u64::from(nu.div_ceil(s)), u64::from(nv.div_ceil(s)))
    }

    /// Number of kept blocks (an upper bound of the sample size).
    pub fn capacity(&self) -> usize {
        let (ku, kv) = self.kept_dims();
        usize::try_from(ku.saturating_mul(kv)).unwrap_or(usize::MAX)
    }

    /// Selects from `points` (index, u, v) at most one per kept block: the one nearest the block
    /// centre (ties: the first). Writes the selected indices to `out` (cleared first), in block
    /// order (row-major). Points outside the image or with non-finite coordinates are skipped.
    pub fn sample(
        &mut self,
        points: impl Iterator<Item = (usize, f32, f32)>,
        out: &mut Vec<usize>,
    ) {
        out.clear();
        self.cand.clear();
        let b = self.cfg.block_px.max(1);
        let s = self.cfg.stride.max(1);
        let (ku, _) = self.kept_dims();
        for (order, (idx, u, v)) in points.enumerate() {
            if !(u.is_finite() && v.is_finite()) || u < 0.0 || v < 0.0 {
                continue;
            }
            if u >= self.width as f32 || v >= self.height as f32 {
                continue;
            }
            let bu = (u as u32) / b;
            let bv = (v as u32) / b;
            if !bu.is_multiple_of(s) || !bv.is_multiple_of(s) {
                continue;
            }
            let cu = (bu * b) as f32 + 0.5 * b as f32;
            let cv = (bv * b) as f32 + 0.5 * b as f32;
            let d2 = (u - cu).powi(2) + (v - cv).powi(2);
            let key = u64::from(bv / s) * ku + u64::from(bu / s);
            let order = u32::try_from(order).unwrap_or(u32::MAX);
            self.cand.push((key, d2, order, idx));
        }
        // Row-major block order; inside a block the nearest, the first on ties.
        self.cand
            .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut last = None;
        for &(key, _, _, idx) in &self.cand {
            if last != Some(key) {
                out.push(idx);
                last = Some(key);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_blocks() {
        // 5 px blocks, stride 2 → kept blocks start at u,v ∈ {0, 10, 20, ...}, centres 2.5, 12.5, ...
        let mut s = BlockSampler::new(SamplingConfig::default(), 30, 30);
        let pts = [
            (1.0, 1.0),   // 0: block (0,0), d² = 4.5
            (2.0, 3.0),   // 1: block (0,0), d² = 0.5  ← kept
            (7.0, 2.0),   // 2: block (1,0) dropped (odd)
            (12.0, 2.0),  // 3: block (2,0), d² = 0.5  ← kept
            (14.9, 4.9),  // 4: block (2,0), d² = 11.5
            (2.0, 12.0),  // 5: block (0,2) ← kept
            (2.0, 7.0),   // 6: block (0,1) dropped
            (29.0, 29.0), // 7: block (5,5) dropped
            (22.6, 22.4), // 8: block (4,4) ← kept
            (35.0, 1.0),  // 9: outside the image
        ];
        let mut out = Vec::new();
        s.sample(
            pts.iter().copied().enumerate().map(|(i, (u, v))| (i, u, v)),
            &mut out,
        );
        assert_eq!(out, vec![1, 3, 5, 8]);
        // Reusable: the table is reset after each call.
        s.sample([(0usize, 1.0f32, 1.0f32)].into_iter(), &mut out);
        assert_eq!(out, vec![0]);
        assert_eq!(s.capacity(), 9);
    }

    #[test]
    fn memory_does_not_follow_the_image_size_or_the_coordinates() {
        // A 10^7 × 10^7 px "image" (one pair at u = v = 1e7 used to size it) used to need a
        // 10^12-entry block table: an abort on allocation. Now it costs one entry per point.
        let mut s = BlockSampler::new(SamplingConfig::default(), 10_000_001, 10_000_001);
        let mut out = Vec::new();
        s.sample(
            [(0, 1.0, 1.0), (1, 1e7, 1e7), (2, 12.0, 2.0)].into_iter(),
            &mut out,
        );
        assert_eq!(out, vec![0, 2, 1]);
        assert!(s.capacity() > 1 << 30);
    }

    #[test]
    fn stride_one_keeps_every_block() {
        let cfg = SamplingConfig {
            stride: 1,
            ..Default::default()
        };
        let mut s = BlockSampler::new(cfg, 10, 5);
        let mut out = Vec::new();
        s.sample([(0, 1.0, 1.0), (1, 7.0, 2.0)].into_iter(), &mut out);
        assert_eq!(out, vec![0, 1]);
    }

    #[test]
    fn updown_split() {
        let split = 2.0 / 3.0 * 480.0;
        assert_eq!(part_of(319.9, split), Part::Upper);
        assert_eq!(part_of(320.0, split), Part::Lower);
        assert_eq!(part_of(10.0, split), Part::Upper);
        assert_eq!(part_of(470.0, split), Part::Lower);
    }
}
