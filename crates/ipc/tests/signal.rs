//! SIGINT is not lost to iceoryx2's signal bookkeeping: iceoryx2 keeps only the last signal in
//! one global and resets it before each of its interruptible calls
//! (`SignalHandler::call_and_fetch`), so a signal that arrives during one such call and is
//! followed by another before the process looks is gone. A real child process makes exactly
//! that sequence in a loop; with rcmot's latch (`IpcNode`) it still stops on SIGINT.
//!
//! The child is this test binary again, running the ignored test `child_loops_on_iceoryx2_calls`.

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2_bb_posix::signal::SignalHandler;
use rcmot_ipc::IpcNode;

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
    let mut child = Command::new(std::env::current_exe().expect("current_exe"))
        .args([
            "--exact",
            "child_loops_on_iceoryx2_calls",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_ENV, &ns)
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawning the child");
    let stdout = child.stdout.take().expect("child stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send(line);
        }
    });
    let wait_for = |what: &str, limit: Duration| -> Result<(), String> {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(l) if l.contains(what) => return Ok(()),
                Ok(l) if l.contains("TIMEOUT") => return Err(l),
                Ok(_) => {}
                Err(e) => return Err(format!("no {what} within {limit:?}: {e}")),
            }
        }
    };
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
    // SAFETY: the child exited; nothing else uses the namespace.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(&ns) };
    if let Err(e) = stopped {
        // The killed child's node files: removed, so that a failure leaves nothing behind.
        let mut left = rcmot_ipc::namespace_leftovers(&ns);
        left.sort_by_key(|p| std::cmp::Reverse(p.components().count()));
        for p in left {
            let _ = std::fs::remove_file(&p).or_else(|_| std::fs::remove_dir_all(&p));
        }
        panic!("the child did not stop on SIGINT: {e}");
    }
    assert!(status.success(), "child exited with {status}");
    let left = rcmot_ipc::namespace_leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}
