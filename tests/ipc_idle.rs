//! Idle processes do not spin: the stage processes block in one iceoryx2 Listener
//! (`Inbox::wait`) per process — `track` waits on three inputs, `calibrate` on two, through one
//! shared wake service — so with no input they use (almost) no CPU. Guards against the failure
//! mode of upstream issue #1680 (a WaitSet with ≥ 2 listeners spinning at 100 %).
//!
//! The bound is deliberately loose (a spinning process burns ~100 % of a core; an idle one
//! ~0 %): it is a functional check, not a benchmark. Measured numbers: docs/bench/ipc.md.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

mod common;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

/// CPU seconds (user + system) of process `pid` from /proc.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("proc stat");
    // fields after the parenthesised command name; utime and stime are fields 14 and 15
    let rest = stat.rsplit_once(')').map(|(_, r)| r).expect("stat format");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime");
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks / hz
}

#[test]
fn waiting_stage_processes_are_idle() {
    let ns = namespace("idle");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    {
        let node = rcmot_ipc::IpcNode::new("idle_test", &ns).expect("node");
        let tel = rcmot_ipc::TelemetrySubscriber::open(&node).expect("telemetry");
        let procs = vec![
            Proc::spawn("rcmot-track", &ns, &["--telemetry-ms", "200"]),
            Proc::spawn("rcmot-calibrate", &ns, &["--telemetry-ms", "200"]),
            Proc::spawn("rcmot-radar-detect", &ns, &["--telemetry-ms", "200"]),
        ];
        // all three are in their wait loop once each has sent telemetry
        let mut up = std::collections::BTreeSet::new();
        wait_until(Duration::from_secs(60), "telemetry from all three", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            while let Ok(Some(r)) = tel.receive() {
                up.insert(r.process);
            }
            (up.len() == 3).then_some(())
        });
        let before: Vec<f64> = procs.iter().map(|p| cpu_seconds(p.pid())).collect();
        let t0 = Instant::now();
        std::thread::sleep(Duration::from_secs(2));
        let wall = t0.elapsed().as_secs_f64();
        for (p, b) in procs.iter().zip(before) {
            let used = cpu_seconds(p.pid()) - b;
            eprintln!("{}: {:.1} % CPU while idle", p.name, 100.0 * used / wall);
            assert!(
                used < 0.25 * wall,
                "{} used {used:.2} s CPU in {wall:.2} s without input: it spins",
                p.name
            );
        }
        for mut p in procs {
            assert!(
                p.interrupt_and_wait(Duration::from_secs(20)).success(),
                "{} exit",
                p.name
            );
        }
    }
    assert_no_leftovers(&ns);
}

/// For the record (docs/bench/ipc.md): how often a WaitSet with two attached listeners returns
/// in 1 s of 100 ms timed waits after one event was delivered and drained. With the events
/// drained in the callback it blocks (≈ 10 returns); issue #1680 reported it spinning.
#[test]
fn waitset_with_two_listeners_blocks_after_draining() {
    let ns = namespace("waitset");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    {
        let config = rcmot_ipc::iceoryx_config(&ns).expect("config");
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .expect("node");
        let mk = |name: &str| {
            node.service_builder(&ServiceName::new(&format!("rcmot/{ns}/{name}")).expect("name"))
                .event()
                .open_or_create()
                .expect("event service")
        };
        let (e1, e2) = (mk("ws1"), mk("ws2"));
        let l1 = e1.listener_builder().create().expect("listener");
        let l2 = e2.listener_builder().create().expect("listener");
        let n1 = e1.notifier_builder().create().expect("notifier");
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .expect("waitset");
        let g1 = waitset.attach_notification(&l1).expect("attach");
        let g2 = waitset.attach_notification(&l2).expect("attach");
        n1.notify().expect("notify");
        let mut returns = 0u32;
        let mut events = 0u32;
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(1) {
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&g1) {
                            let _ = l1.try_wait(|_| events += 1);
                        }
                        if id.has_event_from(&g2) {
                            let _ = l2.try_wait(|_| events += 1);
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(100),
                )
                .expect("wait");
            returns += 1;
        }
        eprintln!("WaitSet, 2 listeners, 1 event: {returns} returns in 1 s, {events} events");
        assert_eq!(events, 1);
        assert!(returns < 100, "WaitSet spins: {returns} returns in 1 s");
        drop((g1, g2));
    }
    assert_no_leftovers(&ns);
}
