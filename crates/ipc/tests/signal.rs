//! SIGINT is not lost to iceoryx2's signal bookkeeping: iceoryx2 keeps only the last signal in
//! one global and resets it before each of its interruptible calls
//! (`SignalHandler::call_and_fetch`), so a signal that arrives during one such call and is
//! followed by another before the process looks is gone. A real child process makes exactly
//! that sequence in a loop; with rcmot's latch (`IpcNode`) it still stops on SIGINT.
//!
//! The child is this test binary again, running the ignored test `child_loops_on_iceoryx2_calls`.

use std::time::{Duration, Instant};

use common::{spawn_child, wait_for_line};
use iceoryx2_bb_posix::signal::SignalHandler;
use rcmot_ipc::IpcNode;

mod common;

const CHILD_ENV: &str = "RCMOT_SIGNAL_TEST_CHILD_NS";

/// Not a test of its own: the child process of the test below (runs only with [`CHILD_ENV`]).
#[test]
#[ignore = "the child process of the signal test"]
fn child_loops_on_iceoryx2_calls() {
    let Ok(ns) = std::env::var(CHILD_ENV) else {
        return;
    };
    let node = IpcNode::new("signal_child", &ns).expect("child node");
    println!("READY");
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        // A signal during the first call is erased by the start of the second.
        let _ = SignalHandler::call_and_fetch(|| std::thread::sleep(Duration::from_millis(2)));
        let _ = SignalHandler::call_and_fetch(|| {});
        if node.shutdown_requested() {
            println!("STOPPED");
            return;
        }
    }
    println!("TIMEOUT");
}

#[test]
fn sigint_between_iceoryx2_calls_stops_the_process() {
    let ns = format!("ipct-signal-{}", std::process::id());
    let (mut child, rx) = spawn_child("child_loops_on_iceoryx2_calls", CHILD_ENV, &ns);
    let wait_for = |what: &str, limit: Duration| wait_for_line(&rx, what, Some("TIMEOUT"), limit);
    let ready = wait_for("READY", Duration::from_secs(20));
    let stopped = ready.and_then(|()| {
        // Let the loop run, then interrupt it (mostly during the first call's sleep).
        std::thread::sleep(Duration::from_millis(100));
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        wait_for("STOPPED", Duration::from_secs(5))
    });
    if stopped.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().expect("reaping the child");
    if let Err(e) = stopped {
        // The killed child's node files: removed, so that a failure leaves nothing behind.
        common::remove_all(&ns);
        panic!("the child did not stop on SIGINT: {e}");
    }
    assert!(status.success(), "child exited with {status}");
    let left = common::leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}
