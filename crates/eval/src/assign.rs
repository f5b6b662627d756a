//! Optimal assignment with `f64` costs for the identity metrics (HOTA, IDF1).
//!
//! The same shortest-augmenting-path algorithm (Crouse 2016) as [`crate::lsap`] and SciPy's
//! `linear_sum_assignment`, step for step (the same scan order, so the same choice among
//! equally good assignments), but in `f64`: TrackEval solves these problems in double precision
//! and the scores (products of alignment and similarity, counts in the thousands) need it to pick
//! the same matches. Evaluation is offline, so this allocates per call.

/// Minimum-cost assignment of the `rows × cols` matrix `cost(i, j)` (finite values): for each
/// row, `Some(column)` or `None`. Exactly `min(rows, cols)` rows are assigned.
pub fn min_cost(
    rows: usize,
    cols: usize,
    cost: impl Fn(usize, usize) -> f64,
) -> Vec<Option<usize>> {
    let mut out = vec![None; rows];
    if rows == 0 || cols == 0 {
        return out;
    }
    if rows <= cols {
        for (i, c) in solve_wide(rows, cols, &cost).into_iter().enumerate() {
            out[i] = c;
        }
    } else {
        // Solve the transpose, then invert (as SciPy does).
        for (j, r) in solve_wide(cols, rows, &|i, j| cost(j, i))
            .into_iter()
            .enumerate()
        {
            if let Some(r) = r {
                out[r] = Some(j);
            }
        }
    }
    out
}

/// Core for `nr ≤ nc`: the column of every row.
fn solve_wide(nr: usize, nc: usize, c: &impl Fn(usize, usize) -> f64) -> Vec<Option<usize>> {
    let mut u = vec![0.0f64; nr];
    let mut v = vec![0.0f64; nc];
    let mut path = vec![usize::MAX; nc];
    let mut col4row = vec![usize::MAX; nr];
    let mut row4col = vec![usize::MAX; nc];
    let mut shortest = vec![f64::INFINITY; nc];
    let mut remaining = vec![0usize; nc];
    let mut sr = vec![false; nr];
    let mut sc = vec![false; nc];

    for cur_row in 0..nr {
        // Shortest augmenting path from cur_row.
        let mut min_val = 0.0f64;
        let mut num_remaining = nc;
        for (it, r) in remaining.iter_mut().enumerate() {
            *r = nc - it - 1;
        }
        sr.fill(false);
        sc.fill(false);
        shortest.fill(f64::INFINITY);
        let mut i = cur_row;
        let sink = loop {
            let mut index = usize::MAX;
            let mut lowest = f64::INFINITY;
            sr[i] = true;
            for (it, &j) in remaining[..num_remaining].iter().enumerate() {
                let r = min_val + c(i, j) - u[i] - v[j];
                if r < shortest[j] {
                    path[j] = i;
                    shortest[j] = r;
                }
                if shortest[j] < lowest || (shortest[j] == lowest && row4col[j] == usize::MAX) {
                    lowest = shortest[j];
                    index = it;
                }
            }
            min_val = lowest;
            if !min_val.is_finite() || index == usize::MAX {
                break None;
            }
            let j = remaining[index];
            sc[j] = true;
            num_remaining -= 1;
            remaining[index] = remaining[num_remaining];
            if row4col[j] == usize::MAX {
                break Some(j);
            }
            i = row4col[j];
        };
        // Finite costs and nr ≤ nc always give a path; without one the row stays unassigned.
        let Some(sink) = sink else { continue };
        u[cur_row] += min_val;
        for i in 0..nr {
            if sr[i] && i != cur_row && col4row[i] < nc {
                u[i] += min_val - shortest[col4row[i]];
            }
        }
        for j in 0..nc {
            if sc[j] {
                v[j] -= min_val - shortest[j];
            }
        }
        let mut j = sink;
        loop {
            let i = path[j];
            row4col[j] = i;
            std::mem::swap(&mut col4row[i], &mut j);
            if i == cur_row {
                break;
            }
        }
    }
    col4row.into_iter().map(|c| (c < nc).then_some(c)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optimal_on_small_matrices_both_orientations() {
        // 2 × 3: row 0 → 1, row 1 → 0 (total 3).
        let c = [[4.0, 1.0, 3.0], [2.0, 0.0, 5.0]];
        assert_eq!(min_cost(2, 3, |i, j| c[i][j]), vec![Some(1), Some(0)]);
        // 3 × 2 (the transpose): column 0 ← row 1, column 1 ← row 0.
        assert_eq!(min_cost(3, 2, |i, j| c[j][i]), vec![Some(1), Some(0), None]);
        assert!(min_cost(0, 4, |_, _| 0.0).is_empty());
        assert_eq!(min_cost(2, 0, |_, _| 0.0), vec![None, None]);
    }

    #[test]
    fn matches_brute_force_on_random_matrices() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let (r, c) = (rng.random_range(1..5usize), rng.random_range(1..5usize));
            let m: Vec<f64> = (0..r * c).map(|_| rng.random_range(-3.0..3.0)).collect();
            let got = min_cost(r, c, |i, j| m[i * c + j]);
            let total: f64 = got
                .iter()
                .enumerate()
                .filter_map(|(i, j)| j.map(|j| m[i * c + j]))
                .sum();
            assert_eq!(got.iter().filter(|j| j.is_some()).count(), r.min(c));
            // Brute force over injective maps of the smaller side.
            fn best(m: &[f64], c: usize, rows: &[usize], used: &mut Vec<bool>) -> f64 {
                let Some((&i, rest)) = rows.split_first() else {
                    return 0.0;
                };
                let mut b = f64::INFINITY;
                for j in 0..c {
                    if !used[j] {
                        used[j] = true;
                        b = b.min(m[i * c + j] + best(m, c, rest, used));
                        used[j] = false;
                    }
                }
                b
            }
            let want = if r <= c {
                best(&m, c, &(0..r).collect::<Vec<_>>(), &mut vec![false; c])
            } else {
                let t: Vec<f64> = (0..c * r).map(|k| m[(k % r) * c + k / r]).collect();
                best(&t, r, &(0..c).collect::<Vec<_>>(), &mut vec![false; r])
            };
            assert!((total - want).abs() < 1e-9, "{total} vs {want}");
        }
    }
}
