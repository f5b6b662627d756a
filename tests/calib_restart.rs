//! Restart: a killed and restarted `rcmot-calibrate` republishes the persisted calibration at
//! once (real process, real iceoryx2 services in a per-test namespace, bounded waits).
//!
//! Needs the process binaries: `cargo build --release --workspace --bins` (tools/test.sh does it).

mod common;

use common::{Proc, assert_no_leftovers, namespace, wait_until};
use rcmot_ipc::{IpcNode, ValueSubscriber};
use shm_types::{Calibration, ServiceSizing, service_names as names};
use std::time::Duration;

fn persisted() -> Calibration {
    Calibration {
        epoch: 42,
        split: 1,
        split_v_px: 320.0,
        image_height_px: 480.0,
        upper: [0.01, 0.0, -3.0, 0.0, -0.002, 6.0, 0.0, 0.004, 1.0],
        lower: [0.012, 0.0, -3.5, 0.0, -0.003, 7.0, 0.0, 0.005, 1.0],
        inliers_upper: 30,
        inliers_lower: 25,
        reproj_error_px: 2.0,
        reproj_error_m: 0.2,
        window_pairs: 500,
        ..Default::default()
    }
}

fn wait_for_calibration(sub: &ValueSubscriber<Calibration>, what: &str) -> Calibration {
    wait_until(Duration::from_secs(20), what, || {
        sub.receive().expect("receive").map(|s| *s)
    })
}

#[test]
fn restarted_process_republishes_persisted_calibration() {
    let ns = namespace("calib-restart");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("calibration.json");
    let want = persisted();
    rcmot_calibrate::save(&state, &want).unwrap();
    let state_arg = state.to_str().unwrap();
    {
        let node = IpcNode::new("calib_restart_test", &ns).expect("node");
        let sub: ValueSubscriber<Calibration> =
            ValueSubscriber::open(&node, names::CALIBRATION, &ServiceSizing::CALIBRATION)
                .expect("subscriber");

        let first = Proc::spawn("rcmot-calibrate", &ns, &["--state-file", state_arg]);
        let c = wait_for_calibration(&sub, "the persisted calibration after the first start");
        assert_eq!(
            (c.epoch, c.upper, c.lower),
            (want.epoch, want.upper, want.lower)
        );
        assert!(c.flags & Calibration::FLAG_FROM_FILE != 0);

        // Kill it hard (no clean shutdown), start again: the same calibration comes at once.
        drop(first);
        let mut second = Proc::spawn("rcmot-calibrate", &ns, &["--state-file", state_arg]);
        let c = wait_for_calibration(&sub, "the persisted calibration after the restart");
        assert_eq!(
            (c.epoch, c.upper, c.lower),
            (want.epoch, want.upper, want.lower)
        );
        assert!(c.flags & Calibration::FLAG_FROM_FILE != 0);
        // The file is still valid (a restart does not clobber it).
        assert_eq!(rcmot_calibrate::load(&state).unwrap().upper, want.upper);
        second.interrupt_and_wait(Duration::from_secs(10));
    }
    // The SIGKILLed first process left its node behind; the restarted one cleans dead nodes.
    assert_no_leftovers(&ns);
}
