//! Radar–camera association shared by the calibrator (`rcmot-calibrate`) and the tracker
//! (`rcmot-track`), and by the evaluator (`rcmot-eval`) for its optimal matching:
//!
//! - [`lsap`]: optimal linear sum assignment (allocation-free after construction).
//!
//! Process crates are leaves: what two of them share lives here, never in one of them.
//!
//! ```
//! use rcmot_assoc::lsap::Lsap;
//! let mut lsap = Lsap::with_capacity(2, 2);
//! assert_eq!(lsap.solve(2, 2, &[1.0, 0.0, 0.0, 1.0]).unwrap(), &[1, 0]);
//! ```

pub mod lsap;
