//! CFAR threshold statistics.
//!
//! A cell of the linear RA power map is the sum over `L` Doppler bins of `|RAD|²`; for white
//! Gaussian noise it is Gamma distributed with shape `L` ("looks"). For `L = 1` (a single
//! square-law cell) the cell-averaging factor is the textbook `α = N(Pfa^{-1/N} − 1)`; for general
//! `L` the exact false-alarm probability of CA-CFAR is a regularised incomplete beta function and
//! that of OS-CFAR an integral over the order-statistic density. Both are solved for `α` by
//! bisection once, at detector construction.

/// `ln Γ(x)` for `x > 0` (Lanczos, |rel. error| < 2e-10).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 6] = [
        76.180_091_729_471_46,
        -86.505_320_329_416_77,
        24.014_098_240_830_91,
        -1.231_739_572_450_155,
        0.120_865_097_386_617_9e-2,
        -0.539_523_938_495_3e-5,
    ];
    let mut y = x;
    let tmp = x + 5.5;
    let tmp = tmp - (x + 0.5) * tmp.ln();
    let mut ser = 1.000_000_000_190_015;
    for g in G {
        y += 1.0;
        ser += g / y;
    }
    -tmp + (2.506_628_274_631_000_5 * ser / x).ln()
}

/// Regularised lower incomplete gamma `P(a, x)`.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x < a + 1.0 {
        // Series.
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - ln_gamma(a)).exp().min(1.0)
    } else {
        1.0 - gamma_q_cf(a, x)
    }
}

/// Regularised upper incomplete gamma `Q(a, x) = 1 − P(a, x)`, accurate in the far tail.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if x < a + 1.0 {
        1.0 - gamma_p(a, x)
    } else {
        gamma_q_cf(a, x)
    }
}

fn gamma_q_cf(a: f64, x: f64) -> f64 {
    // Lentz continued fraction.
    const TINY: f64 = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < TINY {
            d = TINY;
        }
        c = b + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ((-x + a * x.ln() - ln_gamma(a)).exp() * h).clamp(0.0, 1.0)
}

/// Regularised incomplete beta `I_x(a, b)`.
pub fn beta_i(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_bt = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        (ln_bt.exp() * beta_cf(a, b, x) / a).clamp(0.0, 1.0)
    } else {
        (1.0 - ln_bt.exp() * beta_cf(b, a, 1.0 - x) / b).clamp(0.0, 1.0)
    }
}

fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let qab = a + b;
    let qap = a + 1.0;
    let qam = a - 1.0;
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..100_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-14 {
            break;
        }
    }
    h
}

/// False-alarm probability of CA-CFAR with threshold `α · mean(training)`, `n` training cells,
/// every cell Gamma(`looks`): `P(X > (α/n)·S) = I_{1/(1+α/n)}(n·L, L)`.
pub fn ca_pfa(alpha: f64, n: usize, looks: f64) -> f64 {
    let c = alpha / n as f64;
    beta_i(n as f64 * looks, looks, 1.0 / (1.0 + c))
}

/// CA-CFAR factor `α` (on the mean of `n` training cells) that gives false-alarm probability `pfa`.
pub fn ca_alpha(pfa: f64, n: usize, looks: f64) -> f64 {
    solve_decreasing(|a| ca_pfa(a, n, looks), pfa)
}

/// The `L = 1` closed form `α = N(Pfa^{-1/N} − 1)`.
pub fn ca_alpha_single_look(pfa: f64, n: usize) -> f64 {
    let n = n as f64;
    n * (pfa.powf(-1.0 / n) - 1.0)
}

/// False-alarm probability of OS-CFAR with threshold `α · Y_(k)` (the `k`-th smallest of `n`
/// training cells, 1-based), every cell Gamma(`looks`): `∫ f_(k)(t) Q(L, α t) dt`, evaluated by
/// the trapezoid rule on the support of the order-statistic density.
pub fn os_pfa(alpha: f64, n: usize, k: usize, looks: f64) -> f64 {
    let grid = OsGrid::new(n, k, looks);
    grid.pfa(alpha)
}

/// OS-CFAR factor for `pfa`.
pub fn os_alpha(pfa: f64, n: usize, k: usize, looks: f64) -> f64 {
    let grid = OsGrid::new(n, k, looks);
    solve_decreasing(|a| grid.pfa(a), pfa)
}

/// Order-statistic density sampled on a grid (computed once, reused by the bisection).
struct OsGrid {
    t: Vec<f64>,
    w: Vec<f64>,
    looks: f64,
}

impl OsGrid {
    fn new(n: usize, k: usize, looks: f64) -> Self {
        let n_f = n as f64;
        let k = k.clamp(1, n.max(1)) as f64;
        let ln_c = ln_gamma(n_f + 1.0) - ln_gamma(k) - ln_gamma(n_f - k + 1.0);
        let hi = looks + 40.0 * looks.sqrt() + 40.0;
        let steps = 20_000usize;
        let dt = hi / steps as f64;
        let mut t = Vec::with_capacity(steps);
        let mut w = Vec::with_capacity(steps);
        for i in 1..steps {
            let x = i as f64 * dt;
            let p = gamma_p(looks, x);
            let q = gamma_q(looks, x);
            if p <= 0.0 || q <= 0.0 {
                continue;
            }
            let ln_f = (looks - 1.0) * x.ln() - x - ln_gamma(looks);
            let ln_d = ln_c + (k - 1.0) * p.ln() + (n_f - k) * q.ln() + ln_f;
            let d = ln_d.exp();
            if d > 1e-300 {
                t.push(x);
                w.push(d * dt);
            }
        }
        // Normalise away quadrature error.
        let total: f64 = w.iter().sum();
        if total > 0.0 {
            for v in &mut w {
                *v /= total;
            }
        }
        Self { t, w, looks }
    }

    fn pfa(&self, alpha: f64) -> f64 {
        self.t
            .iter()
            .zip(&self.w)
            .map(|(&t, &w)| w * gamma_q(self.looks, alpha * t))
            .sum()
    }
}

/// Solves `f(α) = target` for a decreasing `f` on `α > 0` by bisection in `ln α`.
fn solve_decreasing(f: impl Fn(f64) -> f64, target: f64) -> f64 {
    let (mut lo, mut hi) = (1e-6f64.ln(), 1e9f64.ln());
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if f(mid.exp()) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// Effective number of looks of a Doppler sum under a symmetric Hann window of length `d`
/// (`numpy.hanning`): `(Σ w²)² / Σ w⁴`.
pub fn hann_looks(d: usize) -> f64 {
    if d < 3 {
        return d.max(1) as f64;
    }
    let (mut s2, mut s4) = (0.0f64, 0.0f64);
    for i in 0..d {
        let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (d - 1) as f64).cos();
        s2 += w * w;
        s4 += w * w * w * w;
    }
    if s4 > 0.0 { s2 * s2 / s4 } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_functions() {
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-9);
        // P(1, x) = 1 - e^-x
        assert!((gamma_p(1.0, 2.0) - (1.0 - (-2.0f64).exp())).abs() < 1e-12);
        assert!((gamma_q(1.0, 30.0) - (-30.0f64).exp()).abs() < 1e-20);
        // I_x(a, 1) = x^a
        assert!((beta_i(3.0, 1.0, 0.5) - 0.125).abs() < 1e-12);
        assert!((beta_i(2.0, 3.0, 0.4) - 0.5248).abs() < 1e-9);
    }

    #[test]
    fn ca_matches_single_look_closed_form() {
        for &(pfa, n) in &[(1e-3, 16usize), (1e-5, 128), (1e-6, 552)] {
            let exact = ca_alpha_single_look(pfa, n);
            let solved = ca_alpha(pfa, n, 1.0);
            assert!((exact - solved).abs() / exact < 1e-6, "{exact} vs {solved}");
        }
    }

    #[test]
    fn more_looks_lower_threshold() {
        let a1 = ca_alpha(1e-5, 200, 1.0);
        let a64 = ca_alpha(1e-5, 200, 64.0);
        assert!(a64 < a1);
        assert!(a64 > 1.0);
    }

    #[test]
    fn os_matches_single_look_closed_form() {
        // L = 1: Pfa = prod_{i=0}^{k-1} (N-i)/(N-i+α)
        let (n, k, alpha) = (24usize, 18usize, 12.0f64);
        let closed: f64 = (0..k)
            .map(|i| (n - i) as f64 / ((n - i) as f64 + alpha))
            .product();
        let num = os_pfa(alpha, n, k, 1.0);
        assert!((num - closed).abs() / closed < 0.02, "{num} vs {closed}");
    }

    #[test]
    fn hann_looks_about_half() {
        let l = hann_looks(64);
        assert!(l > 30.0 && l < 36.0, "{l}");
    }
}
