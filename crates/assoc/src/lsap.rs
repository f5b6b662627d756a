//! Optimal linear sum assignment (LSAP) for rectangular `f32` cost matrices.
//!
//! Shortest-augmenting-path algorithm of Jonker–Volgenant in the rectangular form of Crouse
//! (2016), the one SciPy's `linear_sum_assignment` uses. All buffers are allocated once by
//! [`Lsap::with_capacity`]; [`Lsap::solve`] allocates nothing.
//!
//! The evaluator (`rcmot_eval`, re-exported as `rcmot_eval::lsap`) and the tracker both use it.
//!
//! ```
//! use rcmot_assoc::lsap::{Lsap, UNASSIGNED};
//! let mut lsap = Lsap::with_capacity(4, 4);
//! // 2 rows × 3 columns, row-major.
//! let cost = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0];
//! let rows = lsap.solve(2, 3, &cost).unwrap();
//! assert_eq!(rows, &[1, 0]); // row 0 → col 1, row 1 → col 0: total 3
//! assert_ne!(rows[0], UNASSIGNED);
//! ```

/// Marker of a row that received no column (only when rows > columns).
pub const UNASSIGNED: usize = usize::MAX;

/// Errors of [`Lsap::solve`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LsapError {
    /// The matrix is larger than the capacity given to [`Lsap::with_capacity`].
    #[error("cost matrix {rows}x{cols} exceeds the solver capacity {cap_rows}x{cap_cols}")]
    TooLarge {
        /// Rows requested.
        rows: usize,
        /// Columns requested.
        cols: usize,
        /// Row capacity.
        cap_rows: usize,
        /// Column capacity.
        cap_cols: usize,
    },
    /// `cost.len()` is not `rows * cols`.
    #[error("cost slice has {len} entries, expected {rows}x{cols}")]
    BadLength {
        /// Length of the slice given.
        len: usize,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// A cost entry is NaN or infinite (use a large finite cost for forbidden pairs).
    #[error("cost entry ({row}, {col}) is not finite")]
    NotFinite {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
    },
}

/// Preallocated LSAP solver.
#[derive(Debug, Clone)]
pub struct Lsap {
    cap_rows: usize,
    cap_cols: usize,
    u: Vec<f64>,
    v: Vec<f64>,
    shortest: Vec<f64>,
    path: Vec<usize>,
    col4row: Vec<usize>,
    row4col: Vec<usize>,
    sr: Vec<bool>,
    sc: Vec<bool>,
    remaining: Vec<usize>,
    result: Vec<usize>,
}

impl Lsap {
    /// A solver for matrices up to `max_rows × max_cols` (either orientation fits if both are
    /// within `max(max_rows, max_cols)`).
    pub fn with_capacity(max_rows: usize, max_cols: usize) -> Self {
        let n = max_rows.max(max_cols).max(1);
        Self {
            cap_rows: max_rows,
            cap_cols: max_cols,
            u: vec![0.0; n],
            v: vec![0.0; n],
            shortest: vec![0.0; n],
            path: vec![UNASSIGNED; n],
            col4row: vec![UNASSIGNED; n],
            row4col: vec![UNASSIGNED; n],
            sr: vec![false; n],
            sc: vec![false; n],
            remaining: vec![0; n],
            result: vec![UNASSIGNED; n],
        }
    }

    /// Row capacity.
    pub fn cap_rows(&self) -> usize {
        self.cap_rows
    }

    /// Column capacity.
    pub fn cap_cols(&self) -> usize {
        self.cap_cols
    }

    /// Minimum-cost assignment of the `rows × cols` row-major matrix `cost`: returns, for each
    /// row, its column or [`UNASSIGNED`]. Exactly `min(rows, cols)` rows are assigned.
    pub fn solve(&mut self, rows: usize, cols: usize, cost: &[f32]) -> Result<&[usize], LsapError> {
        if rows > self.cap_rows || cols > self.cap_cols {
            return Err(LsapError::TooLarge {
                rows,
                cols,
                cap_rows: self.cap_rows,
                cap_cols: self.cap_cols,
            });
        }
        if cost.len() != rows * cols {
            return Err(LsapError::BadLength {
                len: cost.len(),
                rows,
                cols,
            });
        }
        if let Some(k) = cost.iter().position(|c| !c.is_finite()) {
            return Err(LsapError::NotFinite {
                row: k / cols.max(1),
                col: k % cols.max(1),
            });
        }
        for r in &mut self.result[..rows] {
            *r = UNASSIGNED;
        }
        if rows == 0 || cols == 0 {
            return Ok(&self.result[..rows]);
        }
        if rows <= cols {
            self.solve_wide(rows, cols, |i, j| cost[i * cols + j]);
            for i in 0..rows {
                self.result[i] = self.col4row[i];
            }
        } else {
            // Solve the transpose (cols × rows), then invert.
            self.solve_wide(cols, rows, |i, j| cost[j * cols + i]);
            for i in 0..cols {
                let r = self.col4row[i];
                if r < rows {
                    self.result[r] = i;
                }
            }
        }
        Ok(&self.result[..rows])
    }

    /// Core for `nr ≤ nc`; `c(i, j)` is the cost of row i, column j. Every row gets a column.
    fn solve_wide(&mut self, nr: usize, nc: usize, c: impl Fn(usize, usize) -> f32) {
        self.u[..nr].fill(0.0);
        self.v[..nc].fill(0.0);
        self.path[..nc].fill(UNASSIGNED);
        self.col4row[..nr].fill(UNASSIGNED);
        self.row4col[..nc].fill(UNASSIGNED);

        for cur_row in 0..nr {
            let Some((sink, min_val)) = self.augmenting_path(nr, nc, cur_row, &c) else {
                // Cannot happen with finite costs and nr ≤ nc; leave the row unassigned.
                continue;
            };
            self.u[cur_row] += min_val;
            for i in 0..nr {
                if self.sr[i] && i != cur_row {
                    let j = self.col4row[i];
                    if j < nc {
                        self.u[i] += min_val - self.shortest[j];
                    }
                }
            }
            for j in 0..nc {
                if self.sc[j] {
                    self.v[j] -= min_val - self.shortest[j];
                }
            }
            // Augment along the path back to cur_row.
            let mut j = sink;
            loop {
                let i = self.path[j];
                self.row4col[j] = i;
                std::mem::swap(&mut self.col4row[i], &mut j);
                if i == cur_row {
                    break;
                }
            }
        }
    }

    fn augmenting_path(
        &mut self,
        nr: usize,
        nc: usize,
        cur_row: usize,
        c: &impl Fn(usize, usize) -> f32,
    ) -> Option<(usize, f64)> {
        let mut min_val = 0.0f64;
        let mut num_remaining = nc;
        for it in 0..nc {
            self.remaining[it] = nc - it - 1;
        }
        self.sr[..nr].fill(false);
        self.sc[..nc].fill(false);
        self.shortest[..nc].fill(f64::INFINITY);

        let mut i = cur_row;
        loop {
            let mut index = UNASSIGNED;
            let mut lowest = f64::INFINITY;
            self.sr[i] = true;
            for it in 0..num_remaining {
                let j = self.remaining[it];
                let r = min_val + c(i, j) as f64 - self.u[i] - self.v[j];
                if r < self.shortest[j] {
                    self.path[j] = i;
                    self.shortest[j] = r;
                }
                if self.shortest[j] < lowest
                    || (self.shortest[j] == lowest && self.row4col[j] == UNASSIGNED)
                {
                    lowest = self.shortest[j];
                    index = it;
                }
            }
            min_val = lowest;
            if !min_val.is_finite() || index == UNASSIGNED {
                return None;
            }
            let j = self.remaining[index];
            self.sc[j] = true;
            num_remaining -= 1;
            self.remaining[index] = self.remaining[num_remaining];
            if self.row4col[j] == UNASSIGNED {
                return Some((j, min_val));
            }
            i = self.row4col[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Minimum total over all assignments of min(rows, cols) pairs, by enumeration.
    fn brute_force(rows: usize, cols: usize, cost: &[f32]) -> f64 {
        #[allow(clippy::too_many_arguments)]
        fn rec(
            r: usize,
            rows: usize,
            cols: usize,
            cost: &[f32],
            used: &mut Vec<bool>,
            left: usize,
            acc: f64,
            best: &mut f64,
        ) {
            if left == 0 {
                *best = best.min(acc);
                return;
            }
            if r == rows || rows - r < left {
                return;
            }
            // Row r skipped (only possible when rows > cols).
            if rows - r > left {
                rec(r + 1, rows, cols, cost, used, left, acc, best);
            }
            for j in 0..cols {
                if !used[j] {
                    used[j] = true;
                    let a = acc + cost[r * cols + j] as f64;
                    rec(r + 1, rows, cols, cost, used, left - 1, a, best);
                    used[j] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        let mut used = vec![false; cols];
        rec(
            0,
            rows,
            cols,
            cost,
            &mut used,
            rows.min(cols),
            0.0,
            &mut best,
        );
        if rows.min(cols) == 0 { 0.0 } else { best }
    }

    #[test]
    fn equals_brute_force_on_random_matrices_up_to_8x8() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut lsap = Lsap::with_capacity(8, 8);
        for trial in 0..600 {
            let rows = rng.random_range(0..=8usize);
            let cols = rng.random_range(0..=8usize);
            // Mix of continuous costs, small integers (ties) and big "forbidden" entries.
            let mode = trial % 3;
            let cost: Vec<f32> = (0..rows * cols)
                .map(|_| match mode {
                    0 => rng.random_range(0.0..10.0f32),
                    1 => rng.random_range(0..4u32) as f32,
                    _ => {
                        if rng.random_bool(0.4) {
                            1.0e6
                        } else {
                            rng.random_range(0.0..3.0f32)
                        }
                    }
                })
                .collect();
            let want = brute_force(rows, cols, &cost);
            let got = lsap.solve(rows, cols, &cost).unwrap().to_vec();
            let mut used = vec![false; cols];
            let mut total = 0.0f64;
            let mut assigned = 0;
            for (i, &j) in got.iter().enumerate() {
                if j != UNASSIGNED {
                    assert!(j < cols, "column out of range");
                    assert!(!used[j], "column {j} used twice");
                    used[j] = true;
                    total += cost[i * cols + j] as f64;
                    assigned += 1;
                }
            }
            assert_eq!(assigned, rows.min(cols), "trial {trial}: {rows}x{cols}");
            assert!(
                (total - want).abs() <= 1e-3 * want.abs().max(1.0),
                "trial {trial} {rows}x{cols}: got {total}, brute force {want}"
            );
        }
    }

    #[test]
    fn rejects_bad_input() {
        let mut lsap = Lsap::with_capacity(2, 2);
        assert!(matches!(
            lsap.solve(3, 1, &[0.0; 3]),
            Err(LsapError::TooLarge { .. })
        ));
        assert!(matches!(
            lsap.solve(2, 2, &[0.0; 3]),
            Err(LsapError::BadLength { .. })
        ));
        assert_eq!(
            lsap.solve(2, 2, &[0.0, 1.0, f32::NAN, 0.0]),
            Err(LsapError::NotFinite { row: 1, col: 0 })
        );
        assert_eq!(lsap.solve(0, 2, &[]).unwrap(), &[] as &[usize]);
        assert_eq!(lsap.solve(2, 0, &[]).unwrap(), &[UNASSIGNED, UNASSIGNED]);
    }
}
