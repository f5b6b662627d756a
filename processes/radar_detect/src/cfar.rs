//! 2-D CFAR on the linear RA power map.
//!
//! The window around the cell under test is `(2·(G_r+T_r)+1) × (2·(G_a+T_a)+1)` cells minus the
//! `(2·G_r+1) × (2·G_a+1)` guard block. Azimuth wraps around (the azimuth FFT is periodic); range
//! does not: the window is clipped to the valid rows `[row_lo, row_hi)` (near-range/DC rows below
//! `min_range_m` are neither tested nor used as training cells), and the threshold factor is
//! recomputed for every distinct training-cell count, so the false-alarm probability holds at the
//! edges too. CA sums come from running per-row band sums and their prefix sums (4 lookups per cell).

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
    /// Per-row vertical band sums (outer and guard rows) and their azimuth-extended prefix sums.
    band_o: Vec<f64>,
    band_i: Vec<f64>,
    pre_o: Vec<f64>,
    pre_i: Vec<f64>,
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
            band_o: vec![0.0; cols],
            band_i: vec![0.0; cols],
            pre_o: vec![0.0; cols + 2 * wrap + 1],
            pre_i: vec![0.0; cols + 2 * wrap + 1],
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

    /// Moves the running vertical band sum `band` from rows `cur` to rows `to` (both ends
    /// non-decreasing), then writes the prefix sums of the band over the azimuth-extended
    /// columns (`wrap` columns wrapped in on both sides) into `pre`.
    #[allow(clippy::too_many_arguments)]
    fn band_prefix(
        power: &[f32],
        cols: usize,
        wrap: usize,
        cur: &mut (usize, usize),
        to: (usize, usize),
        band: &mut [f64],
        pre: &mut [f64],
    ) {
        if to.0 >= cur.1 {
            band.fill(0.0);
            *cur = (to.0, to.0);
        }
        for rr in cur.1..to.1 {
            for (b, &p) in band.iter_mut().zip(&power[rr * cols..(rr + 1) * cols]) {
                *b += p as f64;
            }
        }
        for rr in cur.0..to.0 {
            for (b, &p) in band.iter_mut().zip(&power[rr * cols..(rr + 1) * cols]) {
                *b -= p as f64;
            }
        }
        *cur = to;
        pre[0] = 0.0;
        let mut run = 0.0;
        for (slot, &v) in pre[1..].iter_mut().zip(
            band[cols - wrap..]
                .iter()
                .chain(band.iter())
                .chain(band[..wrap].iter()),
        ) {
            run += v;
            *slot = run;
        }
    }

    /// Runs CFAR over `power` (R·A, row-major). For every detected cell, `on_hit(index, noise)`
    /// is called with the cell index and the noise level estimate. Returns the number of hits.
    pub fn run(&mut self, power: &[f32], mut on_hit: impl FnMut(usize, f32)) -> usize {
        let cols = self.cols;
        let (gr, tr, ga, wrap) = (self.gr, self.tr, self.ga, self.wrap);
        let mut hits = 0;
        let (mut cur_o, mut cur_i) = ((self.row_lo, self.row_lo), (self.row_lo, self.row_lo));
        self.band_o.fill(0.0);
        self.band_i.fill(0.0);
        for r in self.row_lo..self.row_hi {
            let n = self.row_n[r];
            if n == 0 {
                continue;
            }
            let or0 = r.saturating_sub(gr + tr).max(self.row_lo);
            let or1 = (r + gr + tr + 1).min(self.row_hi);
            let ir0 = r.saturating_sub(gr).max(self.row_lo);
            let ir1 = (r + gr + 1).min(self.row_hi);
            Self::band_prefix(
                power,
                cols,
                wrap,
                &mut cur_o,
                (or0, or1),
                &mut self.band_o,
                &mut self.pre_o,
            );
            Self::band_prefix(
                power,
                cols,
                wrap,
                &mut cur_i,
                (ir0, ir1),
                &mut self.band_i,
                &mut self.pre_i,
            );
            let inv_n = 1.0 / n as f64;
            let alpha = self.row_alpha[r];
            let pre = self.row_prescreen[r];
            let row = &power[r * cols..(r + 1) * cols];
            for (a, &x) in row.iter().enumerate() {
                // Extended column of map column a is a + wrap.
                let outer = self.pre_o[a + 2 * wrap + 1] - self.pre_o[a];
                let inner = self.pre_i[a + wrap + ga + 1] - self.pre_i[a + wrap - ga];
                let mean = (outer - inner).max(0.0) * inv_n;
                let x = x as f64;
                match self.kind {
                    CfarKind::Ca => {
                        if x > alpha * mean {
                            hits += 1;
                            on_hit(r * cols + a, mean as f32);
                        }
                    }
                    CfarKind::Os => {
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
