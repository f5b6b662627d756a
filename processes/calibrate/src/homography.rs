//! Planar homography estimation: normalised DLT (Hartley), RANSAC and Levenberg–Marquardt.
//!
//! A [`Homography`] maps `src` points to `dst` points, `dst ~ H · (src, 1)`. Errors are always
//! measured in `dst` units (the calibrator fits radar-plane → image, so errors are pixels).
//!
//! ```
//! use rcmot_calibrate::homography::{fit_dlt, Homography};
//! let truth = Homography::from_array([2.0, 0.1, 5.0, -0.2, 1.5, 3.0, 0.001, 0.002, 1.0]);
//! let src = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [5.0, 3.0]];
//! let dst: Vec<[f64; 2]> = src.iter().map(|p| truth.apply(*p).unwrap()).collect();
//! let h = fit_dlt(&src, &dst).unwrap();
//! let q = h.apply([7.0, 2.0]).unwrap();
//! let t = truth.apply([7.0, 2.0]).unwrap();
//! assert!((q[0] - t[0]).abs() < 1e-9 && (q[1] - t[1]).abs() < 1e-9);
//! ```

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Relative threshold under which a point set counts as collinear (smallest / largest principal
/// spread after normalisation).
const COLLINEAR_RATIO: f64 = 1e-6;

/// A 3×3 projective transform from `src` to `dst` coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography {
    /// The matrix, normalised so that `m[(2,2)] == 1` when possible, else unit Frobenius norm.
    pub m: Matrix3<f64>,
}

/// Why a homography could not be estimated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomographyError {
    /// Fewer correspondences than the 4 a homography needs.
    #[error("need at least 4 point pairs, got {0}")]
    TooFewPoints(usize),
    /// `src` and `dst` have different lengths.
    #[error("src has {src} points but dst has {dst}")]
    LengthMismatch {
        /// Length of `src`.
        src: usize,
        /// Length of `dst`.
        dst: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// All points (of `src` or `dst`) lie on one line (or coincide): the homography is not defined.
    #[error("the {0} points are collinear or coincident")]
    Collinear(&'static str),
    /// The linear system has no unique solution or the result is singular / non-finite.
    #[error("degenerate configuration: {0}")]
    Degenerate(&'static str),
    /// RANSAC found no model with at least `min_inliers` inliers.
    #[error("RANSAC found only {found} inliers, need {needed}")]
    NotEnoughInliers {
        /// Best inlier count found.
        found: usize,
        /// Configured minimum.
        needed: usize,
    },
}

impl Homography {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            m: Matrix3::identity(),
        }
    }

    /// From a row-major array.
    pub fn from_array(a: [f64; 9]) -> Self {
        Self {
            m: Matrix3::from_row_slice(&a),
        }
    }

    /// Row-major array.
    pub fn to_array(&self) -> [f64; 9] {
        let m = &self.m;
        [
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 0)],
            m[(2, 1)],
            m[(2, 2)],
        ]
    }

    /// Maps a point; `None` when it maps to infinity or the result is not finite.
    pub fn apply(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        apply_m(&self.m, p)
    }

    /// The inverse transform, `None` when singular.
    pub fn inverse(&self) -> Option<Self> {
        let inv = self.m.try_inverse()?;
        Self::normalised(inv)
    }

    /// Scales `m` so that `m[(2,2)] == 1` (or unit norm when that entry is ~0); `None` if the
    /// matrix is zero or non-finite.
    pub fn normalised(m: Matrix3<f64>) -> Option<Self> {
        if !m.iter().all(|x| x.is_finite()) {
            return None;
        }
        let n = m.norm();
        if n < 1e-300 {
            return None;
        }
        let m = m / n;
        let m = if m[(2, 2)].abs() > 1e-9 {
            m / m[(2, 2)]
        } else {
            m
        };
        m.iter().all(|x| x.is_finite()).then_some(Self { m })
    }
}

fn apply_m(m: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let w = m[(2, 0)] * p[0] + m[(2, 1)] * p[1] + m[(2, 2)];
    if !w.is_finite() || w.abs() < 1e-12 {
        return None;
    }
    let x = (m[(0, 0)] * p[0] + m[(0, 1)] * p[1] + m[(0, 2)]) / w;
    let y = (m[(1, 0)] * p[0] + m[(1, 1)] * p[1] + m[(1, 2)]) / w;
    (x.is_finite() && y.is_finite()).then_some([x, y])
}

/// Euclidean transfer error `|H·src − dst|` in `dst` units (`f64::INFINITY` when unmappable).
pub fn transfer_error(h: &Homography, src: [f64; 2], dst: [f64; 2]) -> f64 {
    match h.apply(src) {
        Some(q) => ((q[0] - dst[0]).powi(2) + (q[1] - dst[1]).powi(2)).sqrt(),
        None => f64::INFINITY,
    }
}

/// Per-axis similarity normalisation (Hartley, anisotropic so that mixed units like range/azimuth
/// are conditioned too): `n = (p − mean) · scale`.
#[derive(Debug, Clone, Copy)]
struct Norm {
    mean: [f64; 2],
    scale: [f64; 2],
}

impl Norm {
    /// Computes the normalisation of `pts` selected by `mask` (all when `None`) and checks that
    /// the selected points are not collinear.
    fn of(
        pts: &[[f64; 2]],
        mask: Option<&[bool]>,
        what: &'static str,
    ) -> Result<Self, HomographyError> {
        let sel = |i: usize| mask.is_none_or(|m| m.get(i).copied().unwrap_or(false));
        let mut n = 0.0;
        let mut mean = [0.0; 2];
        for (i, p) in pts.iter().enumerate() {
            if sel(i) {
                mean[0] += p[0];
                mean[1] += p[1];
                n += 1.0;
            }
        }
        if n < 4.0 {
            return Err(HomographyError::TooFewPoints(n as usize));
        }
        mean[0] /= n;
        mean[1] /= n;
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for (i, p) in pts.iter().enumerate() {
            if sel(i) {
                let dx = p[0] - mean[0];
                let dy = p[1] - mean[1];
                sxx += dx * dx;
                syy += dy * dy;
                sxy += dx * dy;
            }
        }
        sxx /= n;
        syy /= n;
        sxy /= n;
        let sx = sxx.sqrt();
        let sy = syy.sqrt();
        if !(sx > 0.0 && sy > 0.0 && sx.is_finite() && sy.is_finite()) {
            return Err(HomographyError::Collinear(what));
        }
        // Collinearity: smallest eigenvalue of the correlation matrix relative to the largest.
        let r = (sxy / (sx * sy)).clamp(-1.0, 1.0);
        let lo = 1.0 - r.abs();
        if lo / (1.0 + r.abs()) < COLLINEAR_RATIO {
            return Err(HomographyError::Collinear(what));
        }
        Ok(Self {
            mean,
            scale: [1.0 / sx, 1.0 / sy],
        })
    }

    fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] - self.mean[0]) * self.scale[0],
            (p[1] - self.mean[1]) * self.scale[1],
        ]
    }

    fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.scale[0],
            0.0,
            -self.mean[0] * self.scale[0],
            0.0,
            self.scale[1],
            -self.mean[1] * self.scale[1],
            0.0,
            0.0,
            1.0,
        )
    }

    fn inverse_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0 / self.scale[0],
            0.0,
            self.mean[0],
            0.0,
            1.0 / self.scale[1],
            self.mean[1],
            0.0,
            0.0,
            1.0,
        )
    }
}

/// The two DLT rows of one correspondence (normalised coordinates).
fn dlt_rows(s: [f64; 2], d: [f64; 2]) -> [[f64; 9]; 2] {
    let (x, y) = (s[0], s[1]);
    let (u, v) = (d[0], d[1]);
    [
        [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
        [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
    ]
}

fn check_input(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<(), HomographyError> {
    if src.len() != dst.len() {
        return Err(HomographyError::LengthMismatch {
            src: src.len(),
            dst: dst.len(),
        });
    }
    if src.len() < 4 {
        return Err(HomographyError::TooFewPoints(src.len()));
    }
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        if !(s[0].is_finite() && s[1].is_finite() && d[0].is_finite() && d[1].is_finite()) {
            return Err(HomographyError::NonFinite(i));
        }
    }
    Ok(())
}

/// Null vector of the stacked DLT matrix of the selected points via the SVD of `A` (2N × 9).
fn solve_dlt_svd(
    src: &[[f64; 2]],
    dst: &[[f64; 2]],
    mask: Option<&[bool]>,
    ns: &Norm,
    nd: &Norm,
) -> Result<Homography, HomographyError> {
    let sel = |i: usize| mask.is_none_or(|m| m.get(i).copied().unwrap_or(false));
    let n = (0..src.len()).filter(|&i| sel(i)).count();
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    let mut r = 0;
    for i in (0..src.len()).filter(|&i| sel(i)) {
        for row in dlt_rows(ns.apply(src[i]), nd.apply(dst[i])) {
            for (c, val) in row.iter().enumerate() {
                a[(r, c)] = *val;
            }
            r += 1;
        }
    }
    let svd = a.svd(false, true);
    let vt = svd
        .v_t
        .ok_or(HomographyError::Degenerate("SVD did not converge"))?;
    let sv = &svd.singular_values;
    // Index of the smallest and second smallest singular value.
    let mut idx: [usize; 9] = [0, 1, 2, 3, 4, 5, 6, 7, 8];
    idx.sort_by(|&x, &y| sv[x].total_cmp(&sv[y]));
    let (smin, s2, smax) = (sv[idx[0]], sv[idx[1]], sv[idx[8]]);
    if !(smax > 0.0) || s2 <= 1e-10 * smax || !smin.is_finite() {
        return Err(HomographyError::Degenerate(
            "DLT null space is not one-dimensional",
        ));
    }
    let h = vt.row(idx[0]);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    denormalise(&hn, ns, nd)
}

fn denormalise(hn: &Matrix3<f64>, ns: &Norm, nd: &Norm) -> Result<Homography, HomographyError> {
    let m = nd.inverse_matrix() * hn * ns.matrix();
    if m.determinant().abs() < 1e-300 || !m.determinant().is_finite() {
        return Err(HomographyError::Degenerate("singular homography"));
    }
    Homography::normalised(m).ok_or(HomographyError::Degenerate("non-finite homography"))
}

/// Normalised DLT (Hartley) on all pairs: least-squares algebraic fit via SVD.
///
/// Errors on fewer than 4 pairs, non-finite input, collinear points or a degenerate system;
/// never returns a NaN matrix.
pub fn fit_dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Homography, HomographyError> {
    check_input(src, dst)?;
    let ns = Norm::of(src, None, "source")?;
    let nd = Norm::of(dst, None, "destination")?;
    solve_dlt_svd(src, dst, None, &ns, &nd)
}

/// Homography from exactly 4 normalised correspondences via the 9×9 normal matrix (allocation
/// free); `None` for a degenerate sample.
fn solve_minimal(s: &[[f64; 2]; 4], d: &[[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    // Reject samples with any three points (nearly) collinear on either side.
    for pts in [s, d] {
        for (a, b, c) in [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)] {
            let area = (pts[b][0] - pts[a][0]) * (pts[c][1] - pts[a][1])
                - (pts[b][1] - pts[a][1]) * (pts[c][0] - pts[a][0]);
            if area.abs() < 1e-6 {
                return None;
            }
        }
    }
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for k in 0..4 {
        for row in dlt_rows(s[k], d[k]) {
            let r = SVector::<f64, 9>::from_row_slice(&row);
            ata += r * r.transpose();
        }
    }
    let eig = ata.symmetric_eigen();
    let (mut imin, mut vmin) = (0, f64::INFINITY);
    for (i, v) in eig.eigenvalues.iter().enumerate() {
        if *v < vmin {
            vmin = *v;
            imin = i;
        }
    }
    let h = eig.eigenvectors.column(imin);
    let m = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    m.iter().all(|x| x.is_finite()).then_some(m)
}

/// RANSAC settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RansacConfig {
    /// Inlier threshold on the transfer error, in `dst` units (pixels for the calibrator).
    pub threshold: f64,
    /// Upper bound on the number of hypotheses.
    pub max_iterations: u32,
    /// Required probability of drawing at least one all-inlier sample (adaptive stop).
    pub confidence: f64,
    /// RNG seed (ChaCha8): same input + seed → same result.
    pub seed: u64,
    /// Minimum number of inliers for a valid model.
    pub min_inliers: u32,
    /// Refine the final model with Levenberg–Marquardt on the geometric (transfer) error.
    pub refine_lm: bool,
}

impl Default for RansacConfig {
    fn default() -> Self {
        Self {
            threshold: 8.0,
            max_iterations: 2000,
            confidence: 0.999,
            seed: 0x5EED_CA1B,
            min_inliers: 8,
            refine_lm: true,
        }
    }
}

/// Result of [`Ransac::estimate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacFit {
    /// The model (refit on the inliers, LM-refined if configured).
    pub h: Homography,
    /// Number of inliers of the final model.
    pub inliers: usize,
    /// Number of input pairs.
    pub total: usize,
    /// Median transfer error over the inliers (dst units).
    pub median_error: f64,
    /// RMS transfer error over the inliers (dst units).
    pub rms_error: f64,
    /// Hypotheses evaluated.
    pub iterations: u32,
}

/// RANSAC homography estimator with reusable buffers (allocates only when the input grows).
#[derive(Debug)]
pub struct Ransac {
    cfg: RansacConfig,
    rng: ChaCha8Rng,
    src_n: Vec<[f64; 2]>,
    dst_n: Vec<[f64; 2]>,
    mask: Vec<bool>,
    best_mask: Vec<bool>,
    errors: Vec<f64>,
}

impl Ransac {
    /// A new estimator.
    pub fn new(cfg: RansacConfig) -> Self {
        Self {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            src_n: Vec::new(),
            dst_n: Vec::new(),
            mask: Vec::new(),
            best_mask: Vec::new(),
            errors: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &RansacConfig {
        &self.cfg
    }

    /// Inlier mask of the last successful [`Ransac::estimate`] (one entry per input pair).
    pub fn inliers(&self) -> &[bool] {
        &self.best_mask
    }

    /// Robustly fits `dst ~ H·src`. The RNG is reseeded from the config on every call, so the
    /// result depends only on the input and the config.
    pub fn estimate(
        &mut self,
        src: &[[f64; 2]],
        dst: &[[f64; 2]],
    ) -> Result<RansacFit, HomographyError> {
        check_input(src, dst)?;
        let n = src.len();
        self.rng = ChaCha8Rng::seed_from_u64(self.cfg.seed);
        let ns = Norm::of(src, None, "source")?;
        let nd = Norm::of(dst, None, "destination")?;
        self.src_n.clear();
        self.dst_n.clear();
        self.src_n.extend(src.iter().map(|p| ns.apply(*p)));
        self.dst_n.extend(dst.iter().map(|p| nd.apply(*p)));
        self.mask.clear();
        self.mask.resize(n, false);
        self.best_mask.clear();
        self.best_mask.resize(n, false);
        self.errors.clear();
        self.errors.resize(n, f64::INFINITY);

        let t = self.cfg.threshold.max(1e-12);
        let t2 = t * t;
        let needed = (self.cfg.min_inliers as usize).max(4);
        let mut best_cost = f64::INFINITY;
        let mut best_count = 0usize;
        let mut max_iter = self.cfg.max_iterations.max(1) as u64;
        let mut it: u64 = 0;
        let conf = self.cfg.confidence.clamp(0.0, 1.0 - 1e-12);
        while it < max_iter {
            it += 1;
            let mut idx = [0usize; 4];
            for k in 0..4 {
                loop {
                    let c = self.rng.random_range(0..n);
                    if !idx[..k].contains(&c) {
                        idx[k] = c;
                        break;
                    }
                }
            }
            let s = idx.map(|i| self.src_n[i]);
            let d = idx.map(|i| self.dst_n[i]);
            let Some(hn) = solve_minimal(&s, &d) else {
                continue;
            };
            let Ok(h) = denormalise(&hn, &ns, &nd) else {
                continue;
            };
            let mut cost = 0.0;
            let mut count = 0;
            for i in 0..n {
                let e = transfer_error(&h, src[i], dst[i]);
                let e2 = e * e;
                let inl = e2 < t2;
                self.mask[i] = inl;
                if inl {
                    count += 1;
                    cost += e2;
                } else {
                    cost += t2;
                }
            }
            if cost < best_cost {
                best_cost = cost;
                best_count = count;
                std::mem::swap(&mut self.mask, &mut self.best_mask);
                let w = count as f64 / n as f64;
                let p_good = w.powi(4);
                if p_good >= 1.0 - 1e-12 {
                    max_iter = it;
                } else if p_good > 0.0 {
                    let k = ((1.0 - conf).ln() / (1.0 - p_good).ln()).ceil();
                    if k.is_finite() && k >= 0.0 {
                        max_iter = max_iter.min((k as u64).max(1));
                    }
                }
            }
        }
        if best_count < needed {
            return Err(HomographyError::NotEnoughInliers {
                found: best_count,
                needed,
            });
        }
        // Refit on inliers until the inlier set is stable (at most a few rounds).
        let mut h = solve_dlt_svd(src, dst, Some(&self.best_mask), &ns, &nd)?;
        for _ in 0..5 {
            let mut changed = false;
            let mut count = 0;
            for i in 0..n {
                let inl = transfer_error(&h, src[i], dst[i]) < t;
                changed |= inl != self.best_mask[i];
                self.best_mask[i] = inl;
                count += inl as usize;
            }
            if count < needed {
                return Err(HomographyError::NotEnoughInliers {
                    found: count,
                    needed,
                });
            }
            if !changed {
                break;
            }
            h = solve_dlt_svd(src, dst, Some(&self.best_mask), &ns, &nd)?;
        }
        if self.cfg.refine_lm {
            if let Some(r) = refine_lm(&h, src, dst, &self.best_mask, 30) {
                h = r;
            }
            for i in 0..n {
                self.best_mask[i] = transfer_error(&h, src[i], dst[i]) < t;
            }
        }
        let mut count = 0;
        let mut sum2 = 0.0;
        self.errors.clear();
        for i in 0..n {
            if self.best_mask[i] {
                let e = transfer_error(&h, src[i], dst[i]);
                self.errors.push(e);
                sum2 += e * e;
                count += 1;
            }
        }
        if count < needed {
            return Err(HomographyError::NotEnoughInliers {
                found: count,
                needed,
            });
        }
        let median_error = median_in_place(&mut self.errors).unwrap_or(f64::INFINITY);
        Ok(RansacFit {
            h,
            inliers: count,
            total: n,
            median_error,
            rms_error: (sum2 / count as f64).sqrt(),
            iterations: it as u32,
        })
    }
}

/// Median of a slice (reorders it); `None` when empty.
pub fn median_in_place(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(*m)
}

/// Levenberg–Marquardt refinement of the sum of squared transfer errors `|H·src − dst|²` over the
/// pairs selected by `mask`, with `H[2][2]` fixed to 1. Returns `None` when the refinement is
/// not applicable (too few points, `H[2][2]` ≈ 0) or did not improve the cost.
pub fn refine_lm(
    h0: &Homography,
    src: &[[f64; 2]],
    dst: &[[f64; 2]],
    mask: &[bool],
    max_iterations: u32,
) -> Option<Homography> {
    let sel = |i: usize| mask.get(i).copied().unwrap_or(false);
    if (0..src.len().min(dst.len())).filter(|&i| sel(i)).count() < 5 {
        return None;
    }
    // Work in normalised coordinates for conditioning.
    let ns = Norm::of(src, Some(mask), "source").ok()?;
    let nd = Norm::of(dst, Some(mask), "destination").ok()?;
    let hn = nd.matrix() * h0.m * ns.inverse_matrix();
    if hn[(2, 2)].abs() < 1e-9 {
        return None;
    }
    let hn = hn / hn[(2, 2)];
    let mut p = SVector::<f64, 8>::from_column_slice(&[
        hn[(0, 0)],
        hn[(0, 1)],
        hn[(0, 2)],
        hn[(1, 0)],
        hn[(1, 1)],
        hn[(1, 2)],
        hn[(2, 0)],
        hn[(2, 1)],
    ]);
    let inv_s = [1.0 / nd.scale[0], 1.0 / nd.scale[1]];
    // Cost in original dst units.
    let cost = |p: &SVector<f64, 8>| -> f64 {
        let mut c = 0.0;
        for i in (0..src.len().min(dst.len())).filter(|&i| sel(i)) {
            let s = ns.apply(src[i]);
            let d = nd.apply(dst[i]);
            let w = p[6] * s[0] + p[7] * s[1] + 1.0;
            if w.abs() < 1e-12 {
                return f64::INFINITY;
            }
            let x = (p[0] * s[0] + p[1] * s[1] + p[2]) / w;
            let y = (p[3] * s[0] + p[4] * s[1] + p[5]) / w;
            c += ((x - d[0]) * inv_s[0]).powi(2) + ((y - d[1]) * inv_s[1]).powi(2);
        }
        c
    };
    let c_start = cost(&p);
    if !c_start.is_finite() {
        return None;
    }
    let mut c_now = c_start;
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        let mut jtj = SMatrix::<f64, 8, 8>::zeros();
        let mut jtr = SVector::<f64, 8>::zeros();
        for i in (0..src.len().min(dst.len())).filter(|&i| sel(i)) {
            let s = ns.apply(src[i]);
            let d = nd.apply(dst[i]);
            let w = p[6] * s[0] + p[7] * s[1] + 1.0;
            if w.abs() < 1e-12 {
                return None;
            }
            let x = (p[0] * s[0] + p[1] * s[1] + p[2]) / w;
            let y = (p[3] * s[0] + p[4] * s[1] + p[5]) / w;
            let jx = SVector::<f64, 8>::from_column_slice(&[
                s[0] / w * inv_s[0],
                s[1] / w * inv_s[0],
                1.0 / w * inv_s[0],
                0.0,
                0.0,
                0.0,
                -x * s[0] / w * inv_s[0],
                -x * s[1] / w * inv_s[0],
            ]);
            let jy = SVector::<f64, 8>::from_column_slice(&[
                0.0,
                0.0,
                0.0,
                s[0] / w * inv_s[1],
                s[1] / w * inv_s[1],
                1.0 / w * inv_s[1],
                -y * s[0] / w * inv_s[1],
                -y * s[1] / w * inv_s[1],
            ]);
            let rx = (x - d[0]) * inv_s[0];
            let ry = (y - d[1]) * inv_s[1];
            jtj += jx * jx.transpose() + jy * jy.transpose();
            jtr += jx * rx + jy * ry;
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for k in 0..8 {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-jtr));
            let cand = p + step;
            let c = cost(&cand);
            if c.is_finite() && c < c_now {
                let rel = (c_now - c) / c_now.max(1e-300);
                p = cand;
                c_now = c;
                lambda = (lambda * 0.3).max(1e-12);
                improved = rel > 1e-12;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    if c_now >= c_start {
        return None;
    }
    let hn = Matrix3::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], 1.0);
    denormalise(&hn, &ns, &nd).ok()
}

/// Maps `p` with a row-major matrix (helper for callers holding `[f64; 9]`).
pub fn apply_array(m: &[f64; 9], p: [f64; 2]) -> Option<[f64; 2]> {
    let v = Vector3::new(p[0], p[1], 1.0);
    let r = Matrix3::from_row_slice(m) * v;
    if !r[2].is_finite() || r[2].abs() < 1e-12 {
        return None;
    }
    let q = [r[0] / r[2], r[1] / r[2]];
    (q[0].is_finite() && q[1].is_finite()).then_some(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    fn truth() -> Homography {
        // A plausible radar ground (x, y m) → image (px) homography.
        Homography::from_array([40.0, 310.0, 3.0, 0.5, -14.0, 2400.0, 0.0, 1.0, 0.9])
    }

    fn grid_src() -> Vec<[f64; 2]> {
        let mut v = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                v.push([-8.0 + 1.7 * i as f64, 4.0 + 2.5 * j as f64]);
            }
        }
        v
    }

    #[test]
    fn exact_recovery_from_noiseless_pairs() {
        let h = truth();
        let src = grid_src();
        let dst: Vec<_> = src.iter().map(|p| h.apply(*p).unwrap()).collect();
        let est = fit_dlt(&src, &dst).unwrap();
        let a = Homography::normalised(h.m).unwrap().to_array();
        let b = est.to_array();
        for k in 0..9 {
            assert!(
                (a[k] - b[k]).abs() <= 1e-8 * a[k].abs().max(1.0),
                "{k}: {} vs {}",
                a[k],
                b[k]
            );
        }
        let mut r = Ransac::new(RansacConfig::default());
        let fit = r.estimate(&src, &dst).unwrap();
        assert_eq!(fit.inliers, src.len());
        assert!(fit.median_error < 1e-6);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let src = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]];
        let dst = [[0.0, 0.0], [1.0, 0.0], [2.0, 5.0], [3.0, 1.0], [7.0, 4.0]];
        assert_eq!(
            fit_dlt(&src, &dst),
            Err(HomographyError::Collinear("source"))
        );
        assert_eq!(
            fit_dlt(&src[..3], &dst[..3]),
            Err(HomographyError::TooFewPoints(3))
        );
        let same = [[1.0, 1.0]; 6];
        assert!(fit_dlt(&same, &same).is_err());
        let mut bad = dst;
        bad[2][0] = f64::NAN;
        assert_eq!(fit_dlt(&dst, &bad), Err(HomographyError::NonFinite(2)));
        assert!(
            Ransac::new(RansacConfig::default())
                .estimate(&src, &dst)
                .is_err()
        );
        assert!(matches!(
            fit_dlt(&src, &dst[..4]),
            Err(HomographyError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn ransac_rejects_outliers_and_reaches_noise_level() {
        let h = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let src = grid_src();
        let mut dst = Vec::new();
        let mut is_outlier = Vec::new();
        for (i, p) in src.iter().enumerate() {
            let q = h.apply(*p).unwrap();
            if i % 10 < 3 {
                dst.push([rng.random_range(0.0..1280.0), rng.random_range(0.0..720.0)]);
                is_outlier.push(true);
            } else {
                dst.push([q[0] + noise.sample(&mut rng), q[1] + noise.sample(&mut rng)]);
                is_outlier.push(false);
            }
        }
        let mut r = Ransac::new(RansacConfig {
            threshold: 4.0,
            ..Default::default()
        });
        let fit = r.estimate(&src, &dst).unwrap();
        // Median of |N(0,1)²| ≈ 1.18 px; allow estimation error.
        assert!(fit.median_error < 1.6, "median {}", fit.median_error);
        let mask = r.inliers();
        let wrong_in = mask
            .iter()
            .zip(&is_outlier)
            .filter(|(m, o)| **m && **o)
            .count();
        let good_in = mask
            .iter()
            .zip(&is_outlier)
            .filter(|(m, o)| **m && !**o)
            .count();
        assert!(wrong_in <= 1, "{wrong_in} outliers accepted");
        assert!(good_in >= 65, "only {good_in} of 70 inliers kept");
        // Deterministic: same seed → same model.
        let fit2 = r.estimate(&src, &dst).unwrap();
        assert_eq!(fit.h, fit2.h);
    }

    #[test]
    fn lm_reduces_geometric_error() {
        let h = truth();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 2.0).unwrap();
        let src = grid_src();
        let dst: Vec<_> = src
            .iter()
            .map(|p| {
                let q = h.apply(*p).unwrap();
                [q[0] + noise.sample(&mut rng), q[1] + noise.sample(&mut rng)]
            })
            .collect();
        let dlt = fit_dlt(&src, &dst).unwrap();
        let mask = vec![true; src.len()];
        let lm = refine_lm(&dlt, &src, &dst, &mask, 50);
        let sse = |h: &Homography| -> f64 {
            src.iter()
                .zip(&dst)
                .map(|(s, d)| transfer_error(h, *s, *d).powi(2))
                .sum()
        };
        if let Some(lm) = lm {
            assert!(sse(&lm) <= sse(&dlt));
        }
    }
}
