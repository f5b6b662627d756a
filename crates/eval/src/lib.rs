//! CLEAR MOT, HOTA and IDF1 evaluation of tracks against ground truth, and the optimal assignment solver
//! ([`lsap`], from `rcmot-assoc`) shared with the tracker.
//!
//! See [`clear_mot`] for the CLEAR MOT definitions (they match py-motmetrics 1.4) and [`hota`]
//! for HOTA (DetA, AssA, LocA) and IDF1 / IDP / IDR (they match TrackEval 1.3).
//!
//! ```
//! use rcmot_eval::{evaluate, EvalConfig, Object};
//! use shm_types::ObjectClass;
//! let gt = [Object { frame: 0, id: 1, class: ObjectClass::Car, x: 1.0, y: 8.0 }];
//! let m = evaluate(&gt, &[], &EvalConfig::default()).unwrap();
//! assert_eq!(m.total.fn_, 1);
//! assert_eq!(m.total.mota(), 0.0);
//! ```

mod assign;
pub mod clear_mot;
pub mod hota;
pub mod motchallenge;
/// The solver moved to `rcmot-assoc`; re-exported so `rcmot_eval::lsap::*` keeps working.
pub use rcmot_assoc::lsap;

pub use clear_mot::{Counts, EvalConfig, EvalError, Metrics, Object, evaluate};
pub use hota::{HotaCounts, similarity};
