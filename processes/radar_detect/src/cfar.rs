//! 2-D CFAR on the linear RA power map.
//!
//! The window around the cell under test is `(2·(G_r+T_r)+1) × (2·(G_a+T_a)+1)` cells minus the
//! `(2·G_r+1) × (2·G_a+1)` guard block. Azimuth wraps around (the azimuth FFT is periodic); range
//! does not: the window is clipped to the valid rows `[row_lo, row_hi)` (near-range/DC rows below
//! `min_range_m` are neither tested nor used as training cells), and the threshold factor is
//! recomputed for every distinct training-cell count, so the false-alarm probability holds at the
//! edges too. Window sums come from a summed-area table (integral image) in f64 over the
//! azimuth-extended map, built once per frame: 4 lookups per rectangle, a vectorised pass per row.

use crate::stats;

/// CFAR variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CfarKind {
    /// Cell averaging: threshold = α · mean(training cells).
    Ca,
    /// Ordered statistic: threshold = α · k-th smallest training cell (k = rank_fraction · N).
    Os,
}

/// Window geometry and threshold factors, fixed for a map size.
#[derive(Debug)]
pub struct Cfar {
    kind: CfarKind,
    cols: usize,
    row_lo: usize,
    row_hi: usize,
    gr: usize,
    ga: usize,
    tr: usize,
    /// Per row: α (CA: on the mean; OS: on the k-th order statistic), training count, OS rank.
    row_alpha: Vec<f64>,
    row_n: Vec<usize>,
    row_k: Vec<usize>,
    /// CA pre-screen factor per row for OS (looser Pfa).
    row_prescreen: Vec<f64>,
    /// Summed-area table of the valid rows over the azimuth-extended columns,
    /// `(row_hi − row_lo + 1) × sat_w` (row 0 and column 0 zero).
    sat: Vec<f64>,
    sat_w: usize,
    /// Noise estimate (training mean) of the cells of the current row.
    row_mean: Vec<f64>,
    wrap: usize,
    /// OS gather buffer.
    gather: Vec<f32>,
}

/// Parameters for [`Cfar::new`].
#[derive(Debug, Clone, Copy)]
pub struct CfarParams {
    /// Variant.
    pub kind: CfarKind,
    /// False-alarm probability per cell.
    pub pfa: f64,
    /// Guard half-widths (range, azimuth).
    pub guard: (usize, usize),
    /// Training depth beyond the guard (range, azimuth).
    pub training: (usize, usize),
    /// OS rank as a fraction of the training count.
    pub os_rank_fraction: f64,
    /// Gamma shape of a noise cell.
    pub looks: f64,
    /// First and one-past-last valid row.
    pub rows_valid: (usize, usize),
}

impl Cfar {
    /// Builds the window and solves the threshold factors for every row.
    pub fn new(rows: usize, cols: usize, p: CfarParams) -> Self {
        let (gr, ga) = p.guard;
        let (tr, ta) = p.training;
        let (row_lo, row_hi) = (p.rows_valid.0.min(rows), p.rows_valid.1.min(rows));
        // The azimuth window never wraps onto itself.
        let wrap = (ga + ta).min(cols.saturating_sub(1) / 2);
        let ga = ga.min(wrap);
        let mut row_alpha = vec![0.0; rows];
        let mut row_n = vec![0usize; rows];
        let mut row_k = vec![0usize; rows];
        let mut row_prescreen = vec![0.0; rows];
        let mut memo: Vec<(usize, f64, usize, f64)> = Vec::new();
        let win_a = 2 * wrap + 1;
        let guard_a = 2 * ga + 1;
        for r in row_lo..row_hi {
            let outer = r.saturating_sub(gr + tr).max(row_lo)..(r + gr + tr + 1).min(row_hi);
            let inner = r.saturating_sub(gr).max(row_lo)..(r + gr + 1).min(row_hi);
            let n = outer.len() * win_a - inner.len() * guard_a;
            let entry = if let Some(e) = memo.iter().find(|e| e.0 == n) {
                *e
            } else {
                let e = if n == 0 {
                    (0, f64::INFINITY, 0, f64::INFINITY)
                } else {
                    match p.kind {
                        CfarKind::Ca => (n, stats::ca_alpha(p.pfa, n, p.looks), 0, 0.0),
                        CfarKind::Os => {
                            let k = ((p.os_rank_fraction * n as f64).round() as usize).clamp(1, n);
                            let pre = stats::ca_alpha((p.pfa * 1e3).min(0.5), n, p.looks);
                            (n, stats::os_alpha(p.pfa, n, k, p.looks), k, pre)
                        }
                    }
                };
                memo.push(e);
                e
            };
            row_n[r] = entry.0;
            row_alpha[r] = entry.1;
            row_k[r] = entry.2;
            row_prescreen[r] = entry.3;
        }
        let max_n = row_n.iter().copied().max().unwrap_or(0);
        Self {
            kind: p.kind,
            cols,
            row_lo,
            row_hi,
            gr,
            ga,
            tr,
            row_alpha,
            row_n,
            row_k,
            row_prescreen,
            sat: vec![0.0; (row_hi.saturating_sub(row_lo) + 1) * (cols + 2 * wrap + 1)],
            sat_w: cols + 2 * wrap + 1,
            row_mean: vec![0.0; cols],
            wrap,
            gather: Vec::with_capacity(max_n),
        }
    }

    /// Valid row range.
    pub fn rows_valid(&self) -> (usize, usize) {
        (self.row_lo, self.row_hi)
    }

    /// Threshold factor of row `r` (for docs and tests).
    pub fn alpha(&self, r: usize) -> f64 {
        self.row_alpha.get(r).copied().unwrap_or(f64::INFINITY)
    }

    /// Fills the summed-area table of the valid rows over the azimuth-extended columns
    /// (`wrap` columns wrapped in on both sides): `sat[i][j] = Σ_{row_lo ≤ r < row_lo+i} Σ_{e < j}
    /// ext(r, e)`, `ext(r, e) = P[r][(e + A − wrap) mod A]`, in f64. Four rows per pass: their
    /// running row sums are independent chains, so the add latencies overlap.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // four source rows indexed in lockstep
    fn build_sat(&mut self, power: &[f32]) {
        let (cols, wrap, w) = (self.cols, self.wrap, self.sat_w);
        let nrows = self.row_hi - self.row_lo;
        let segments = [(cols - wrap, cols), (0, cols), (0, wrap)];
        let mut i = 0;
        while i < nrows {
            let k = (nrows - i).min(4);
            // SAT rows i (done, or the zero row) and i+1 ..= i+k (written here).
            let (done, todo) = self.sat.split_at_mut((i + 1) * w);
            let prev = &done[i * w..];
            let src: [&[f32]; 4] = std::array::from_fn(|q| {
                let r = self.row_lo + i + q.min(k - 1);
                &power[r * cols..(r + 1) * cols]
            });
            let (c0, rest) = todo.split_at_mut(w);
            let (c1, rest) = rest.split_at_mut(w.min(rest.len()));
            let (c2, rest) = rest.split_at_mut(w.min(rest.len()));
            let l3 = w.min(rest.len());
            let c3 = &mut rest[..l3];
            let mut run = [0f64; 4];
            let mut j = 1;
            for (lo, hi) in segments {
                for e in lo..hi {
                    for q in 0..4 {
                        run[q] += src[q][e] as f64;
                    }
                    let v0 = prev[j] + run[0];
                    c0[j] = v0;
                    if k > 1 {
                        let v1 = v0 + run[1];
                        c1[j] = v1;
                        if k > 2 {
                            let v2 = v1 + run[2];
                            c2[j] = v2;
                            if k > 3 {
                                c3[j] = v2 + run[3];
                            }
                        }
                    }
                    j += 1;
                }
            }
            i += k;
        }
    }

    /// Runs CFAR over `power` (R·A, row-major). For every detected cell, `on_hit(index, noise)`
    /// is called with the cell index and the noise level estimate. Returns the number of hits.
    /// Compiled for AVX2 + FMA too, used when the CPU has them.
    pub fn run(&mut self, power: &[f32], on_hit: impl FnMut(usize, f32)) -> usize {
        #[cfg(target_arch = "x86_64")]
        if crate::heatmap::has_avx2() {
            // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2`).
            return unsafe { self.run_avx2(power, on_hit) };
        }
        self.run_impl(power, on_hit)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn run_avx2(&mut self, power: &[f32], on_hit: impl FnMut(usize, f32)) -> usize {
        self.run_impl(power, on_hit)
    }

    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // OS: `os_level` needs `&mut self` inside the loop
    fn run_impl(&mut self, power: &[f32], mut on_hit: impl FnMut(usize, f32)) -> usize {
        let cols = self.cols;
        let (gr, tr, ga, wrap, w) = (self.gr, self.tr, self.ga, self.wrap, self.sat_w);
        if self.row_hi <= self.row_lo || power.len() < self.row_hi * cols {
            return 0;
        }
        self.build_sat(power);
        let mut hits = 0;
        for r in self.row_lo..self.row_hi {
            let n = self.row_n[r];
            if n == 0 {
                continue;
            }
            let or0 = r.saturating_sub(gr + tr).max(self.row_lo);
            let or1 = (r + gr + tr + 1).min(self.row_hi);
            let ir0 = r.saturating_sub(gr).max(self.row_lo);
            let ir1 = (r + gr + 1).min(self.row_hi);
            let inv_n = 1.0 / n as f64;
            // Noise estimate of every cell of the row (vectorised): the training sum is the
            // outer window minus the guard block, 4 table lookups each; extended column of map
            // column a is a + wrap.
            {
                let row_of =
                    |rr: usize| &self.sat[(rr - self.row_lo) * w..(rr - self.row_lo + 1) * w];
                let (so0, so1, si0, si1) = (row_of(or0), row_of(or1), row_of(ir0), row_of(ir1));
                let (oh, ol) = (2 * wrap + 1, 0);
                let (ih, il) = (wrap + ga + 1, wrap - ga);
                let (a1, a0) = (&so1[oh..oh + cols], &so1[ol..ol + cols]);
                let (b1, b0) = (&so0[oh..oh + cols], &so0[ol..ol + cols]);
                let (c1, c0) = (&si1[ih..ih + cols], &si1[il..il + cols]);
                let (d1, d0) = (&si0[ih..ih + cols], &si0[il..il + cols]);
                let m = &mut self.row_mean[..cols];
                for x in 0..cols {
                    let outer = (a1[x] - a0[x]) - (b1[x] - b0[x]);
                    let inner = (c1[x] - c0[x]) - (d1[x] - d0[x]);
                    m[x] = (outer - inner).max(0.0) * inv_n;
                }
            }
            let alpha = self.row_alpha[r];
            let pre = self.row_prescreen[r];
            let row = &power[r * cols..(r + 1) * cols];
            match self.kind {
                CfarKind::Ca => {
                    // Blocks of 8 tested branch-free first: hits are rare and clustered.
                    let mut a0 = 0;
                    for (xs, ms) in row.chunks(8).zip(self.row_mean.chunks(8)) {
                        let mut any = false;
                        for (&x, &mean) in xs.iter().zip(ms) {
                            any |= x as f64 > alpha * mean;
                        }
                        if any {
                            for (k, (&x, &mean)) in xs.iter().zip(ms).enumerate() {
                                if x as f64 > alpha * mean {
                                    hits += 1;
                                    on_hit(r * cols + a0 + k, mean as f32);
                                }
                            }
                        }
                        a0 += xs.len();
                    }
                }
                CfarKind::Os => {
                    for a in 0..cols {
                        let (x, mean) = (row[a] as f64, self.row_mean[a]);
                        if x > pre * mean {
                            let level = self.os_level(power, r, a, (or0, or1), (ir0, ir1));
                            if x > alpha * level as f64 {
                                hits += 1;
                                on_hit(r * cols + a, level);
                            }
                        }
                    }
                }
            }
        }
        hits
    }

    fn os_level(
        &mut self,
        power: &[f32],
        r: usize,
        a: usize,
        outer: (usize, usize),
        inner: (usize, usize),
    ) -> f32 {
        let cols = self.cols as isize;
        let ga = self.ga as isize;
        let wa = self.wrap as isize;
        self.gather.clear();
        for rr in outer.0..outer.1 {
            let in_guard_row = rr >= inner.0 && rr < inner.1;
            for da in -wa..=wa {
                if in_guard_row && da.abs() <= ga {
                    continue;
                }
                let c = (a as isize + da).rem_euclid(cols) as usize;
                self.gather.push(power[rr * self.cols + c]);
            }
        }
        let k = self.row_k[r].clamp(1, self.gather.len().max(1));
        if self.gather.is_empty() {
            return f32::INFINITY;
        }
        let (_, kth, _) = self.gather.select_nth_unstable_by(k - 1, f32::total_cmp);
        *kth
    }
}
