//! HOTA (Luiten et al., IJCV 2021) and the identity metrics IDF1 / IDP / IDR (Ristani et al. 2016)
//! on the ground plane, computed as TrackEval 1.3 computes them.
//!
//! **Similarity.** A track and an object at distance `d` (m) have similarity
//! `S = max(0, 1 − d / max_dist)` ([`similarity`]): 1 on top of each other, 0 at `max_dist` and
//! beyond (TrackEval's IoU for boxes, here for points).
//!
//! **HOTA**, for each α in 0.05, 0.10, …, 0.95 ([`alpha`]):
//! 1. Over the whole sequence, for every object o and track h, `potential(o, h) = Σ_t S / (Σ_row S
//!    + Σ_col S − S)` (the per-frame soft IoU), and the global alignment
//!    `A(o, h) = potential / (|o| + |h| − potential)` with `|o|`, `|h|` the frames in which each exists.
//! 2. Per frame, one optimal assignment maximising `A · S` ([`crate::assign`], as SciPy); a pair
//!    assigned with `S ≥ α` is a true positive (TP) at α, the rest of the objects are FN, of the
//!    tracks FP.
//! 3. `DetA = TP / (TP + FN + FP)`; `AssA = (1/TP) Σ_TP TPA / (TPA + FNA + FPA)` where, for the
//!    pair (o, h) of a TP, `TPA` = TPs of that pair, `FNA = |o| − TPA`, `FPA = |h| − TPA`;
//!    `LocA = mean S over the TPs` (1 without TPs, as TrackEval); `HOTA = √(DetA · AssA)`.
//!
//! The reported HOTA, DetA, AssA and LocA are the means over the 19 α (TrackEval's summary).
//!
//! **IDF1.** `n(o, h)` = frames in which o and h both exist within `max_dist` (the CLEAR MOT match
//! rule; TrackEval's `Identity` with the same similarity and threshold `S ≥ 0`, i.e. `d ≤ max_dist`,
//! py-motmetrics' `idf1` with distances beyond `max_dist` as NaN). One optimal one-to-one
//! assignment of object ids to track ids maximises `IDTP = Σ n(o, h)` over the assigned pairs;
//! `IDFN = GT − IDTP`, `IDFP = (track rows) − IDTP`, `IDP = IDTP / (IDTP + IDFP)`,
//! `IDR = IDTP / (IDTP + IDFN)`, `IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN)`.
//!
//! **Per class** (as for CLEAR MOT): one joint computation; TPs, FNs, their similarities and
//! association scores (and IDTP, IDFN) count for the object's class, FPs (and IDFP) for the
//! track row's class. TrackEval instead evaluates each class on its own (objects of class c against
//! tracks of class c); the totals are what it compares.

use crate::clear_mot::{Metrics, Object};
use shm_types::ObjectClass;
use std::collections::{BTreeMap, HashMap};

/// Number of α thresholds.
pub const ALPHAS: usize = 19;

/// The k-th α threshold, `0.05 + 0.05 k` (bit for bit NumPy's `arange(0.05, 0.99, 0.05)`).
pub fn alpha(k: usize) -> f64 {
    0.05 + k as f64 * 0.05
}

/// Similarity of two points `d` metres apart: `max(0, 1 − d / max_dist)`.
pub fn similarity(d: f64, max_dist_m: f64) -> f64 {
    (1.0 - d / max_dist_m).max(0.0)
}

/// Per-α HOTA counts of one evaluation (all classes or one).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct HotaCounts {
    /// True positives per α.
    pub tp: [u64; ALPHAS],
    /// Missed objects per α.
    #[serde(rename = "fn")]
    pub fn_: [u64; ALPHAS],
    /// False-positive track rows per α.
    pub fp: [u64; ALPHAS],
    /// Sum of the TPs' similarities per α.
    pub loc_sum: [f64; ALPHAS],
    /// Sum over the TPs of their pair's association score per α.
    pub ass_sum: [f64; ALPHAS],
}

fn mean(f: impl Fn(usize) -> f64) -> f64 {
    (0..ALPHAS).map(f).sum::<f64>() / ALPHAS as f64
}

impl HotaCounts {
    /// DetA at α index `k`.
    pub fn det_a_at(&self, k: usize) -> f64 {
        self.tp[k] as f64 / (self.tp[k] + self.fn_[k] + self.fp[k]).max(1) as f64
    }
    /// AssA at α index `k`.
    pub fn ass_a_at(&self, k: usize) -> f64 {
        self.ass_sum[k] / self.tp[k].max(1) as f64
    }
    /// LocA at α index `k` (1 without TPs, as TrackEval).
    pub fn loc_a_at(&self, k: usize) -> f64 {
        self.loc_sum[k].max(1e-10) / (self.tp[k] as f64).max(1e-10)
    }
    /// HOTA at α index `k`.
    pub fn hota_at(&self, k: usize) -> f64 {
        (self.det_a_at(k) * self.ass_a_at(k)).sqrt()
    }
    /// HOTA averaged over α.
    pub fn hota(&self) -> f64 {
        mean(|k| self.hota_at(k))
    }
    /// DetA averaged over α.
    pub fn det_a(&self) -> f64 {
        mean(|k| self.det_a_at(k))
    }
    /// AssA averaged over α.
    pub fn ass_a(&self) -> f64 {
        mean(|k| self.ass_a_at(k))
    }
    /// LocA averaged over α.
    pub fn loc_a(&self) -> f64 {
        mean(|k| self.loc_a_at(k))
    }
}

/// Frames in increasing order, each with its objects and hypotheses sorted by id.
pub(crate) type Frames = BTreeMap<u64, (Vec<Object>, Vec<Object>)>;

fn dist(a: &Object, b: &Object) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

/// Dense indices of ids in order of first appearance.
#[derive(Default)]
struct Ids(HashMap<u64, usize>);

impl Ids {
    fn index(&mut self, id: u64) -> usize {
        let n = self.0.len();
        *self.0.entry(id).or_insert(n)
    }
}

/// One assigned pair in one frame with `S ≥ α_0`.
struct Event {
    gt: usize,
    hyp: usize,
    class: ObjectClass,
    sim: f64,
}

/// α indices at which similarity `s` is a match (TrackEval: `s ≥ α − ε`).
fn matched_alphas(s: f64) -> impl Iterator<Item = usize> {
    (0..ALPHAS).take_while(move |&k| s >= alpha(k) - f64::EPSILON)
}

/// Adds HOTA counts to `m.total.hota` and `m.per_class[..].hota`.
pub(crate) fn accumulate_hota(frames: &Frames, max_dist_m: f64, m: &mut Metrics) {
    let (mut gids, mut hids) = (Ids::default(), Ids::default());
    let (mut gt_count, mut trk_count): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut potential: HashMap<(usize, usize), f64> = HashMap::new();
    let mut sim = Vec::new();
    let sims = |gts: &[Object], hyps: &[Object], sim: &mut Vec<f64>| {
        sim.clear();
        for g in gts {
            for h in hyps {
                sim.push(similarity(dist(g, h), max_dist_m));
            }
        }
    };

    // 1. Global alignment.
    for (gts, hyps) in frames.values() {
        let gi: Vec<usize> = gts.iter().map(|o| gids.index(o.id)).collect();
        let hi: Vec<usize> = hyps.iter().map(|o| hids.index(o.id)).collect();
        gt_count.resize(gids.0.len(), 0.0);
        trk_count.resize(hids.0.len(), 0.0);
        sims(gts, hyps, &mut sim);
        let nh = hyps.len();
        let row: Vec<f64> = (0..gts.len())
            .map(|i| sim[i * nh..(i + 1) * nh].iter().sum())
            .collect();
        let col: Vec<f64> = (0..nh)
            .map(|j| (0..gts.len()).map(|i| sim[i * nh + j]).sum())
            .collect();
        for i in 0..gts.len() {
            for j in 0..nh {
                let s = sim[i * nh + j];
                let denom = col[j] + row[i] - s;
                if s > 0.0 && denom > f64::EPSILON {
                    *potential.entry((gi[i], hi[j])).or_default() += s / denom;
                }
            }
        }
        for &g in &gi {
            gt_count[g] += 1.0;
        }
        for &h in &hi {
            trk_count[h] += 1.0;
        }
    }
    let global = |g: usize, h: usize| {
        potential
            .get(&(g, h))
            .map_or(0.0, |&p| p / (gt_count[g] + trk_count[h] - p))
    };

    // 2. Per-frame matching.
    let mut events: Vec<Event> = Vec::new();
    for (gts, hyps) in frames.values() {
        let mut gt_hit = vec![0usize; gts.len()]; // number of α at which each object matched
        let mut hyp_hit = vec![0usize; hyps.len()];
        if !gts.is_empty() && !hyps.is_empty() {
            let gi: Vec<usize> = gts.iter().map(|o| gids.0[&o.id]).collect();
            let hi: Vec<usize> = hyps.iter().map(|o| hids.0[&o.id]).collect();
            sims(gts, hyps, &mut sim);
            let nh = hyps.len();
            let score = |i: usize, j: usize| -(global(gi[i], hi[j]) * sim[i * nh + j]);
            for (i, j) in crate::assign::min_cost(gts.len(), nh, score)
                .into_iter()
                .enumerate()
            {
                let Some(j) = j else { continue };
                let s = sim[i * nh + j];
                let n = matched_alphas(s).count();
                if n == 0 {
                    continue;
                }
                gt_hit[i] = n;
                hyp_hit[j] = n;
                let class = gts[i].class;
                for c in [
                    &mut m.total.hota,
                    &mut m.per_class.entry(class).or_default().hota,
                ] {
                    for k in 0..n {
                        c.tp[k] += 1;
                        c.loc_sum[k] += s;
                    }
                }
                events.push(Event {
                    gt: gi[i],
                    hyp: hi[j],
                    class,
                    sim: s,
                });
            }
        }
        for (o, &hit) in gts.iter().zip(&gt_hit) {
            for c in [
                &mut m.total.hota,
                &mut m.per_class.entry(o.class).or_default().hota,
            ] {
                for f in &mut c.fn_[hit..] {
                    *f += 1;
                }
            }
        }
        for (o, &hit) in hyps.iter().zip(&hyp_hit) {
            for c in [
                &mut m.total.hota,
                &mut m.per_class.entry(o.class).or_default().hota,
            ] {
                for f in &mut c.fp[hit..] {
                    *f += 1;
                }
            }
        }
    }

    // 3. Association scores of the TPs.
    let mut pair_tp: HashMap<(usize, usize), [u64; ALPHAS]> = HashMap::new();
    for e in &events {
        let t = pair_tp.entry((e.gt, e.hyp)).or_default();
        for k in matched_alphas(e.sim) {
            t[k] += 1;
        }
    }
    for e in &events {
        let t = &pair_tp[&(e.gt, e.hyp)];
        for k in matched_alphas(e.sim) {
            let tpa = t[k] as f64;
            let a = tpa / (gt_count[e.gt] + trk_count[e.hyp] - tpa).max(1.0);
            m.total.hota.ass_sum[k] += a;
            m.per_class.entry(e.class).or_default().hota.ass_sum[k] += a;
        }
    }
}

/// Adds IDTP / IDFP / IDFN to `m.total` and `m.per_class`.
pub(crate) fn accumulate_identity(frames: &Frames, max_dist_m: f64, m: &mut Metrics) {
    let (mut gids, mut hids) = (Ids::default(), Ids::default());
    // Frames within max_dist per (object, track), split by (object class, track row class).
    let mut pairs: HashMap<(usize, usize), BTreeMap<(ObjectClass, ObjectClass), u64>> =
        HashMap::new();
    let mut hyp_rows: BTreeMap<ObjectClass, u64> = BTreeMap::new();
    let mut gt_rows: BTreeMap<ObjectClass, u64> = BTreeMap::new();
    for (gts, hyps) in frames.values() {
        for h in hyps {
            *hyp_rows.entry(h.class).or_default() += 1;
        }
        for g in gts {
            *gt_rows.entry(g.class).or_default() += 1;
            for h in hyps {
                if dist(g, h) <= max_dist_m {
                    let key = (gids.index(g.id), hids.index(h.id));
                    *pairs
                        .entry(key)
                        .or_default()
                        .entry((g.class, h.class))
                        .or_default() += 1;
                }
            }
        }
    }
    let n = |g: usize, h: usize| pairs.get(&(g, h)).map_or(0, |p| p.values().sum::<u64>());
    let assigned = crate::assign::min_cost(gids.0.len(), hids.0.len(), |g, h| -(n(g, h) as f64));
    let mut idtp: BTreeMap<ObjectClass, u64> = BTreeMap::new();
    let mut matched_hyp: BTreeMap<ObjectClass, u64> = BTreeMap::new();
    for (g, h) in assigned.into_iter().enumerate() {
        let Some(p) = h.and_then(|h| pairs.get(&(g, h))) else {
            continue;
        };
        for (&(gc, hc), &k) in p {
            *idtp.entry(gc).or_default() += k;
            *matched_hyp.entry(hc).or_default() += k;
        }
    }
    let total_tp: u64 = idtp.values().sum();
    m.total.idtp = total_tp;
    m.total.idfn = gt_rows.values().sum::<u64>() - total_tp;
    m.total.idfp = hyp_rows.values().sum::<u64>() - total_tp;
    for (&c, &rows) in &gt_rows {
        let tp = idtp.get(&c).copied().unwrap_or(0);
        let e = m.per_class.entry(c).or_default();
        e.idtp = tp;
        e.idfn = rows - tp;
    }
    for (&c, &rows) in &hyp_rows {
        m.per_class.entry(c).or_default().idfp = rows - matched_hyp.get(&c).copied().unwrap_or(0);
    }
}

#[cfg(test)]
mod tests {
    use crate::{EvalConfig, Object, evaluate};
    use shm_types::ObjectClass::{self, Car, Person, Unknown};

    fn o(frame: u64, id: u64, class: ObjectClass, x: f64, y: f64) -> Object {
        Object {
            frame,
            id,
            class,
            x,
            y,
        }
    }
    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn alphas_are_numpys() {
        assert_eq!(super::alpha(0), 0.05);
        assert_eq!(super::alpha(18), 0.05 + 18.0 * 0.05);
        assert!((super::alpha(18) - 0.95).abs() < 1e-12);
    }

    #[test]
    fn perfect_tracking_scores_one() {
        let gt: Vec<_> = (0..4).map(|t| o(t, 1, Car, 1.0, 5.0 + t as f64)).collect();
        let hyp: Vec<_> = gt.iter().map(|g| Object { id: 9, ..*g }).collect();
        let t = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap().total;
        for v in [
            t.hota(),
            t.det_a(),
            t.ass_a(),
            t.loc_a(),
            t.idf1(),
            t.idp(),
            t.idr(),
        ] {
            close(v, 1.0);
        }
    }

    #[test]
    fn an_id_switch_halves_association_and_idf1() {
        // One object over 4 frames; track 10 covers frames 0–1, track 11 frames 2–3, exactly.
        let gt: Vec<_> = (0..4).map(|t| o(t, 1, Person, 0.0, 5.0)).collect();
        let hyp: Vec<_> = (0..4).map(|t| o(t, 10 + t / 2, Person, 0.0, 5.0)).collect();
        let t = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap().total;
        close(t.det_a(), 1.0);
        // Each pair: TPA 2, FNA 2, FPA 0 → 0.5.
        close(t.ass_a(), 0.5);
        close(t.hota(), 0.5f64.sqrt());
        assert_eq!((t.idtp, t.idfn, t.idfp), (2, 2, 2));
        close(t.idf1(), 0.5);
        assert_eq!(t.idsw, 1);
    }

    #[test]
    fn localisation_error_removes_the_strict_thresholds() {
        // d = 0.56 m with max_dist 2 m: S = 0.72, a TP at α = 0.05 … 0.70 (14 of 19).
        let gt = [o(0, 1, Car, 0.0, 5.0)];
        let hyp = [o(0, 2, Car, 0.56, 5.0)];
        let t = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap().total;
        close(t.hota.loc_sum[0], 0.72);
        assert_eq!(t.hota.tp.iter().sum::<u64>(), 14);
        close(t.det_a(), 14.0 / 19.0);
        close(t.ass_a(), 14.0 / 19.0);
        close(t.hota(), 14.0 / 19.0);
        // LocA is 1 at the α without TPs (TrackEval's convention).
        close(t.loc_a(), (14.0 * 0.72 + 5.0) / 19.0);
        close(t.idf1(), 1.0);
    }

    #[test]
    fn classes_split_as_for_clear_mot_and_a_track_only_class_has_no_score() {
        // A person tracked by an unknown-class track, and a false unknown track.
        let gt = [o(0, 1, Person, 0.0, 5.0), o(1, 1, Person, 0.0, 6.0)];
        let hyp = [
            o(0, 7, Unknown, 0.0, 5.0),
            o(1, 7, Unknown, 0.0, 6.0),
            o(1, 8, Unknown, 9.0, 9.0),
        ];
        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        let p = m.per_class[&Person];
        close(p.hota(), 1.0);
        assert_eq!((p.idtp, p.idfn, p.idfp), (2, 0, 0));
        let u = m.per_class[&Unknown];
        assert_eq!((u.idtp, u.idfn, u.idfp), (0, 0, 1));
        assert_eq!(u.hota.fp[0], 1);
        assert!(u.hota().is_nan() && u.idf1().is_nan());
        // Totals: 2 TP, 1 FP at every α.
        let t = m.total;
        close(t.det_a(), 2.0 / 3.0);
        assert_eq!((t.idtp, t.idfn, t.idfp), (2, 0, 1));
        close(t.idf1(), 4.0 / 5.0);
    }

    #[test]
    fn no_tracks_scores_zero_with_unit_loca() {
        let gt = [o(0, 1, Car, 0.0, 5.0)];
        let t = evaluate(&gt, &[], &EvalConfig::default()).unwrap().total;
        close(t.hota(), 0.0);
        close(t.loc_a(), 1.0);
        close(t.idf1(), 0.0);
    }
}
