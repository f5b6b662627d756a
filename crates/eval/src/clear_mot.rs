//! CLEAR MOT metrics (Bernardin & Stiefelhagen 2008) with Euclidean distance in metres;
//! [`evaluate`] also fills the HOTA and IDF1 counts of [`crate::hota`].
//!
//! Per frame `t`, in this order:
//! 1. Every object's last correspondence (o ↔ h, from the latest earlier frame in which o was
//!    matched — normally `t−1`) is kept when h is present in `t` and `dist(o, h) ≤ max_dist`.
//!    (py-motmetrics keeps the correspondence across frames in which o was missed; so do we.)
//! 2. The remaining objects and hypotheses are matched by an optimal assignment (minimum total
//!    distance, [`crate::lsap`]) over pairs with `dist ≤ max_dist`.
//! 3. A match (o, h) is an identity switch when o's last matched hypothesis (in any earlier frame)
//!    was not h.
//! 4. Unmatched objects are misses (FN), unmatched hypotheses false positives (FP).
//!
//! With `GT` = number of object instances over all frames: `FNR = FN/GT`, `FPR = FP/GT`,
//! `IDSWR = IDSW/GT`, `MOTA = 1 − FNR − FPR − IDSWR`, `MOTP` = mean distance of all matches (m).
//! This is what py-motmetrics 1.4 computes (`num_misses`, `num_false_positives`, `num_switches`,
//! `mota`, `motp`) when given Euclidean distances with NaN beyond `max_dist`.
//!
//! Per class: one joint matching; misses, switches, matches and GT are attributed to the ground
//! truth object's class, false positives to the hypothesis's class (radar-only tracks are
//! `unknown`). `class_correct` counts matches whose hypothesis class equals the object's class.
//!
//! ```
//! use rcmot_eval::{evaluate, EvalConfig, Object};
//! use shm_types::ObjectClass::Person;
//! let gt = [Object { frame: 0, id: 1, class: Person, x: 0.0, y: 5.0 }];
//! let hyp = [Object { frame: 0, id: 7, class: Person, x: 0.3, y: 5.4 }];
//! let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
//! assert_eq!((m.total.matches, m.total.fp, m.total.fn_, m.total.idsw), (1, 0, 0, 0));
//! assert!((m.total.motp_m() - 0.5).abs() < 1e-9);
//! ```

use crate::hota::HotaCounts;
use crate::lsap::{Lsap, UNASSIGNED};
use shm_types::ObjectClass;
use std::collections::{BTreeMap, HashMap};

/// One object instance (ground truth or hypothesis) in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// Frame index.
    pub frame: u64,
    /// Object / track id.
    pub id: u64,
    /// Class.
    pub class: ObjectClass,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
}

impl From<&rcmot_recording::GtRow> for Object {
    /// A `gt.csv` or `tracks.csv` row (`TrackRow` is the same type).
    fn from(r: &rcmot_recording::GtRow) -> Self {
        Self {
            frame: r.frame,
            id: r.id,
            class: r.class,
            x: f64::from(r.x),
            y: f64::from(r.y),
        }
    }
}

impl Object {
    /// The objects of `gt.csv` or `tracks.csv` rows, in order.
    pub fn from_rows(rows: &[rcmot_recording::GtRow]) -> Vec<Self> {
        rows.iter().map(Self::from).collect()
    }
}

/// Evaluation parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalConfig {
    /// Matching threshold in metres (a pair farther apart never matches).
    pub max_dist_m: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self { max_dist_m: 2.0 }
    }
}

/// Errors of [`evaluate`].
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `max_dist_m` is not a positive finite number.
    #[error("max distance {0} m must be positive and finite")]
    BadThreshold(f64),
    /// A coordinate is NaN or infinite.
    #[error("{which} object id {id} in frame {frame} has a non-finite position")]
    NotFinite {
        /// "ground truth" or "hypothesis".
        which: &'static str,
        /// Frame.
        frame: u64,
        /// Id.
        id: u64,
    },
    /// The ground truth has no object: every rate would divide by zero (MOTA −∞, or 1.0 when
    /// the hypothesis is empty too), so there is no number to report.
    #[error("the ground truth holds no object: nothing to evaluate against")]
    EmptyGroundTruth,
    /// The same id appears twice in one frame.
    #[error("{which} id {id} appears twice in frame {frame}")]
    DuplicateId {
        /// "ground truth" or "hypothesis".
        which: &'static str,
        /// Frame.
        frame: u64,
        /// Id.
        id: u64,
    },
}

/// Counts of one evaluation (all classes or one).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    /// Ground-truth object instances.
    pub gt: u64,
    /// Matches.
    pub matches: u64,
    /// False positives.
    pub fp: u64,
    /// Misses.
    #[serde(rename = "fn")]
    pub fn_: u64,
    /// Identity switches.
    pub idsw: u64,
    /// Sum of match distances, m.
    pub dist_sum_m: f64,
    /// Matches whose hypothesis class equals the object's class.
    pub class_correct: u64,
    /// Identity true positives (IDF1, see [`crate::hota`]).
    pub idtp: u64,
    /// Identity false positives (track rows not in IDTP).
    pub idfp: u64,
    /// Identity false negatives (object rows not in IDTP).
    pub idfn: u64,
    /// HOTA counts per α (see [`crate::hota`]).
    pub hota: HotaCounts,
}

impl Counts {
    fn rate(&self, n: u64) -> f64 {
        if self.gt == 0 {
            if n == 0 { 0.0 } else { f64::INFINITY }
        } else {
            n as f64 / self.gt as f64
        }
    }
    /// FP / GT.
    pub fn fpr(&self) -> f64 {
        self.rate(self.fp)
    }
    /// FN / GT.
    pub fn fnr(&self) -> f64 {
        self.rate(self.fn_)
    }
    /// IDSW / GT.
    pub fn idswr(&self) -> f64 {
        self.rate(self.idsw)
    }
    /// 1 − FNR − FPR − IDSWR.
    pub fn mota(&self) -> f64 {
        1.0 - self.fnr() - self.fpr() - self.idswr()
    }
    /// Mean match distance in metres (NaN without matches).
    pub fn motp_m(&self) -> f64 {
        if self.matches == 0 {
            f64::NAN
        } else {
            self.dist_sum_m / self.matches as f64
        }
    }
    /// `f` of the HOTA counts, NaN without ground truth (a class seen only in tracks).
    fn with_gt(&self, f: impl Fn(&HotaCounts) -> f64) -> f64 {
        if self.gt == 0 {
            f64::NAN
        } else {
            f(&self.hota)
        }
    }
    /// HOTA averaged over α (NaN without ground truth).
    pub fn hota(&self) -> f64 {
        self.with_gt(HotaCounts::hota)
    }
    /// DetA averaged over α (NaN without ground truth).
    pub fn det_a(&self) -> f64 {
        self.with_gt(HotaCounts::det_a)
    }
    /// AssA averaged over α (NaN without ground truth).
    pub fn ass_a(&self) -> f64 {
        self.with_gt(HotaCounts::ass_a)
    }
    /// LocA averaged over α (NaN without ground truth).
    pub fn loc_a(&self) -> f64 {
        self.with_gt(HotaCounts::loc_a)
    }
    /// IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN) (NaN without ground truth).
    pub fn idf1(&self) -> f64 {
        if self.gt == 0 {
            return f64::NAN;
        }
        self.idtp as f64 / (self.idtp as f64 + 0.5 * (self.idfp + self.idfn) as f64).max(1.0)
    }
    /// IDP = IDTP / (IDTP + IDFP) (NaN without ground truth).
    pub fn idp(&self) -> f64 {
        if self.gt == 0 {
            return f64::NAN;
        }
        self.idtp as f64 / ((self.idtp + self.idfp) as f64).max(1.0)
    }
    /// IDR = IDTP / (IDTP + IDFN) (NaN without ground truth).
    pub fn idr(&self) -> f64 {
        if self.gt == 0 {
            return f64::NAN;
        }
        self.idtp as f64 / ((self.idtp + self.idfn) as f64).max(1.0)
    }
    /// Fraction of matches with the right class (NaN without matches).
    pub fn class_accuracy(&self) -> f64 {
        if self.matches == 0 {
            f64::NAN
        } else {
            self.class_correct as f64 / self.matches as f64
        }
    }
}

/// Result of [`evaluate`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metrics {
    /// Frames evaluated (union of GT and hypothesis frames).
    pub frames: u64,
    /// All classes.
    pub total: Counts,
    /// Per class (GT class for GT-side counts, hypothesis class for FP).
    pub per_class: BTreeMap<ObjectClass, Counts>,
}

/// Evaluates hypotheses against ground truth. Objects may come in any order; frames are
/// processed in increasing order.
pub fn evaluate(gt: &[Object], hyp: &[Object], cfg: &EvalConfig) -> Result<Metrics, EvalError> {
    if !(cfg.max_dist_m.is_finite() && cfg.max_dist_m > 0.0) {
        return Err(EvalError::BadThreshold(cfg.max_dist_m));
    }
    if gt.is_empty() {
        return Err(EvalError::EmptyGroundTruth);
    }
    let mut frames: BTreeMap<u64, (Vec<Object>, Vec<Object>)> = BTreeMap::new();
    for (which, list, is_gt) in [("ground truth", gt, true), ("hypothesis", hyp, false)] {
        for o in list {
            if !(o.x.is_finite() && o.y.is_finite()) {
                return Err(EvalError::NotFinite {
                    which,
                    frame: o.frame,
                    id: o.id,
                });
            }
            let e = frames.entry(o.frame).or_default();
            let v = if is_gt { &mut e.0 } else { &mut e.1 };
            if v.iter().any(|p| p.id == o.id) {
                return Err(EvalError::DuplicateId {
                    which,
                    frame: o.frame,
                    id: o.id,
                });
            }
            v.push(*o);
        }
    }

    let mut m = Metrics::default();
    // Last matched hypothesis of every object (any earlier frame).
    let mut last_match: HashMap<u64, u64> = HashMap::new();
    let mut lsap = Lsap::with_capacity(0, 0);
    let mut cost: Vec<f32> = Vec::new();
    let big = (cfg.max_dist_m * 1.0e3 + 1.0e3) as f32;

    for (gts, hyps) in frames.values_mut() {
        m.frames += 1;
        // Deterministic order regardless of input order.
        gts.sort_by_key(|o| o.id);
        hyps.sort_by_key(|o| o.id);
        let dist = |a: &Object, b: &Object| ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
        let mut gt_match = vec![UNASSIGNED; gts.len()];
        let mut hyp_taken = vec![false; hyps.len()];

        // 1. Keep the last correspondences within the threshold.
        for (gi, g) in gts.iter().enumerate() {
            if let Some(&hid) = last_match.get(&g.id)
                && let Some(hi) = hyps.iter().position(|h| h.id == hid)
                && !hyp_taken[hi]
                && dist(g, &hyps[hi]) <= cfg.max_dist_m
            {
                gt_match[gi] = hi;
                hyp_taken[hi] = true;
            }
        }
        // 2. Optimal assignment for the rest.
        let free_g: Vec<usize> = (0..gts.len())
            .filter(|&i| gt_match[i] == UNASSIGNED)
            .collect();
        let free_h: Vec<usize> = (0..hyps.len()).filter(|&i| !hyp_taken[i]).collect();
        if !free_g.is_empty() && !free_h.is_empty() {
            cost.clear();
            for &gi in &free_g {
                for &hi in &free_h {
                    let d = dist(&gts[gi], &hyps[hi]);
                    cost.push(if d <= cfg.max_dist_m { d as f32 } else { big });
                }
            }
            if lsap.cap_rows() < free_g.len() || lsap.cap_cols() < free_h.len() {
                lsap = Lsap::with_capacity(
                    free_g.len().max(lsap.cap_rows()),
                    free_h.len().max(lsap.cap_cols()),
                );
            }
            // Dimensions and finiteness were ensured above, so this cannot fail; treat a
            // failure as "no further matches" rather than panicking.
            if let Ok(assign) = lsap.solve(free_g.len(), free_h.len(), &cost) {
                for (r, &c) in assign.iter().enumerate() {
                    if c != UNASSIGNED && cost[r * free_h.len() + c] < big {
                        gt_match[free_g[r]] = free_h[c];
                        hyp_taken[free_h[c]] = true;
                    }
                }
            }
        }
        // 3./4. Count.
        for (gi, g) in gts.iter().enumerate() {
            let c = m.per_class.entry(g.class).or_default();
            c.gt += 1;
            m.total.gt += 1;
            let hi = gt_match[gi];
            if hi == UNASSIGNED {
                c.fn_ += 1;
                m.total.fn_ += 1;
                continue;
            }
            let h = &hyps[hi];
            let d = dist(g, h);
            let switched = last_match.get(&g.id).is_some_and(|&last| last != h.id);
            let correct = h.class == g.class;
            for c in [&mut m.total, m.per_class.entry(g.class).or_default()] {
                c.matches += 1;
                c.dist_sum_m += d;
                c.idsw += switched as u64;
                c.class_correct += correct as u64;
            }
            last_match.insert(g.id, h.id);
        }
        for (hi, h) in hyps.iter().enumerate() {
            if !hyp_taken[hi] {
                m.total.fp += 1;
                m.per_class.entry(h.class).or_default().fp += 1;
            }
        }
    }
    crate::hota::accumulate_hota(&frames, cfg.max_dist_m, &mut m);
    crate::hota::accumulate_identity(&frames, cfg.max_dist_m, &mut m);
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ObjectClass::{Car, Person, Unknown};

    fn o(frame: u64, id: u64, class: ObjectClass, x: f64, y: f64) -> Object {
        Object {
            frame,
            id,
            class,
            x,
            y,
        }
    }

    #[test]
    fn miss_false_track_switch_and_reidentification() {
        // Two objects over 5 frames.
        // GT 1 at (0, 10+t), GT 2 (car) at (5, 10).
        let mut gt = Vec::new();
        for t in 0..5u64 {
            gt.push(o(t, 1, Person, 0.0, 10.0 + t as f64));
            gt.push(o(t, 2, Car, 5.0, 10.0));
        }
        // Track 10 follows GT 1 in frames 0, 1; missing in frame 2 (miss);
        // track 11 takes GT 1 in frame 3 (switch); track 10 returns in frame 4 (switch back =
        // re-identification with the old id still counts as a switch).
        let mut hyp = vec![
            o(0, 10, Person, 0.1, 10.0),
            o(1, 10, Person, 0.1, 11.0),
            o(3, 11, Person, 0.2, 13.0),
            o(4, 10, Person, 0.0, 14.5),
        ];
        // Track 20 follows the car in every frame, but with the wrong class in frame 0.
        hyp.push(o(0, 20, Unknown, 5.0, 10.3));
        for t in 1..5 {
            hyp.push(o(t, 20, Car, 5.0, 10.3));
        }
        // A false track far away in frame 1 and 2.
        hyp.push(o(1, 30, Unknown, -8.0, 3.0));
        hyp.push(o(2, 30, Unknown, -8.0, 3.0));
        // A hypothesis too far from GT 1 (2.5 m > 2 m) in frame 2: FP, and GT 1 stays missed.
        hyp.push(o(2, 12, Person, 2.5, 12.0));

        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        let t = m.total;
        assert_eq!(m.frames, 5);
        assert_eq!(t.gt, 10);
        assert_eq!(t.matches, 9);
        assert_eq!(t.fn_, 1);
        assert_eq!(t.fp, 3);
        assert_eq!(t.idsw, 2);
        assert_eq!(t.class_correct, 8);
        let want_d = 0.1 + 0.1 + 0.2 + 0.5 + 0.3 * 5.0;
        assert!((t.dist_sum_m - want_d).abs() < 1e-9);
        assert!((t.mota() - (1.0 - 0.1 - 0.3 - 0.2)).abs() < 1e-12);
        assert!((t.motp_m() - want_d / 9.0).abs() < 1e-12);
        let p = m.per_class[&Person];
        assert_eq!((p.gt, p.matches, p.fn_, p.idsw, p.fp), (5, 4, 1, 2, 1));
        let c = m.per_class[&Car];
        assert_eq!((c.gt, c.matches, c.fn_, c.idsw, c.fp), (5, 5, 0, 0, 0));
        assert_eq!(m.per_class[&Unknown].fp, 2);
    }

    #[test]
    fn previous_correspondence_is_kept_over_a_closer_hypothesis() {
        // Track 1 matched GT 7 in frame 0; in frame 1 track 2 is closer but track 1 is still
        // within the threshold: no switch, track 2 is a false positive.
        let gt = [o(0, 7, Person, 0.0, 0.0), o(1, 7, Person, 0.0, 0.0)];
        let hyp = [
            o(0, 1, Person, 0.5, 0.0),
            o(1, 1, Person, 1.5, 0.0),
            o(1, 2, Person, 0.1, 0.0),
        ];
        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        assert_eq!((m.total.matches, m.total.fp, m.total.idsw), (2, 1, 0));
        // Past the threshold the correspondence breaks and track 2 takes over: a switch.
        let hyp = [
            o(0, 1, Person, 0.5, 0.0),
            o(1, 1, Person, 2.5, 0.0),
            o(1, 2, Person, 0.1, 0.0),
        ];
        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        assert_eq!((m.total.matches, m.total.fp, m.total.idsw), (2, 1, 1));
    }

    #[test]
    fn a_correspondence_survives_a_missed_frame_but_is_never_shared() {
        // GT 1 matched track 5 in frame 0, missed in frame 1 (track 5 elsewhere, taken by GT 2),
        // frame 2: both GT 1 and GT 2 last matched track 5; only the first (by id) keeps it,
        // the other is assigned anew.
        let gt = [
            o(0, 1, Car, 0.0, 0.0),
            o(1, 2, Car, 10.0, 0.0),
            o(2, 1, Car, 5.0, 0.0),
            o(2, 2, Car, 5.5, 0.0),
        ];
        let hyp = [
            o(0, 5, Car, 0.0, 0.0),
            o(1, 5, Car, 10.0, 0.0),
            o(2, 5, Car, 5.2, 0.0),
            o(2, 6, Car, 5.6, 0.0),
        ];
        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        // Frame 1: GT 2 takes track 5 (new, no switch); GT 1 absent. Frame 2: GT 1 keeps track 5
        // (its last), GT 2 gets track 6: a switch for GT 2.
        assert_eq!(
            (m.total.matches, m.total.fp, m.total.fn_, m.total.idsw),
            (4, 0, 0, 1)
        );
    }

    #[test]
    fn optimal_not_greedy_assignment() {
        // Greedy nearest-first would pair GT a with h1 (0.9) and leave GT b unmatched (h2 is
        // 2.1 from b); the optimum pairs a–h2 (1.0) and b–h1 (1.1).
        let gt = [o(0, 1, Car, 0.0, 0.0), o(0, 2, Car, 2.0, 0.0)];
        let hyp = [o(0, 10, Car, 0.9, 0.0), o(0, 11, Car, -1.0, 0.0)];
        let m = evaluate(&gt, &hyp, &EvalConfig::default()).unwrap();
        assert_eq!((m.total.matches, m.total.fn_, m.total.fp), (2, 0, 0));
    }

    #[test]
    fn empty_ground_truth_is_an_error_not_a_number() {
        let cfg = EvalConfig::default();
        let hyp = [o(0, 1, ObjectClass::Car, 1.0, 2.0)];
        assert!(matches!(
            evaluate(&[], &hyp, &cfg),
            Err(EvalError::EmptyGroundTruth)
        ));
        assert!(matches!(
            evaluate(&[], &[], &cfg),
            Err(EvalError::EmptyGroundTruth)
        ));
    }

    #[test]
    fn errors_name_the_problem() {
        let gt = [o(3, 1, Car, f64::NAN, 0.0)];
        let e = evaluate(&gt, &[], &EvalConfig::default()).unwrap_err();
        assert!(e.to_string().contains("frame 3"), "{e}");
        let gt = [o(3, 1, Car, 0.0, 0.0), o(3, 1, Car, 1.0, 0.0)];
        assert!(matches!(
            evaluate(&gt, &[], &EvalConfig::default()),
            Err(EvalError::DuplicateId { .. })
        ));
        assert!(evaluate(&[], &[], &EvalConfig { max_dist_m: 0.0 }).is_err());
    }
}
