//! Reliability of the supervised run (issue 14): children never outlive a supervisor killed
//! with SIGKILL and the next run cleans up after it; stalled processes (no heartbeat, no
//! progress, SIGSTOP) are detected, counted, restarted by policy and fail the run; every start
//! gets its start generation; systemd's notify protocol; bounded durations and sizes. Real
//! processes (`rcmot-misbehave`, the demo pipeline) over real shared memory, one namespace per
//! test, every wait bounded.

mod supervisor_support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use supervisor_support as s;

const LIMIT: Duration = Duration::from_secs(90);

/// A pipeline of `processes`; `[run]` lines in `extra_run` replace the defaults here.
fn pipeline(ns: &str, out: &Path, extra_run: &str, processes: &str) -> String {
    let defaults = [
        ("duration_s", "3"),
        ("sim_start_delay_ms", "100"),
        ("shutdown_grace_ms", "2000"),
    ];
    s::pipeline(ns, out, &defaults, extra_run, processes)
}

/// True while `pid` exists and is not a zombie.
fn alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => {
            // state is the field after the parenthesised command name
            let state = stat
                .rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next())
                .unwrap_or("X");
            state != "Z" && state != "X"
        }
        Err(_) => false,
    }
}

/// Pids of processes whose environment has `RCMOT_NAMESPACE=ns` (children of a run).
fn children_of_namespace(ns: &str) -> Vec<i32> {
    let needle = format!("RCMOT_NAMESPACE={ns}");
    std::fs::read_dir("/proc")
        .map(|rd| {
            rd.filter_map(Result::ok)
                .filter_map(|e| e.file_name().to_string_lossy().parse::<i32>().ok())
                .filter(|pid| {
                    std::fs::read(format!("/proc/{pid}/environ"))
                        .is_ok_and(|env| env.split(|b| *b == 0).any(|kv| kv == needle.as_bytes()))
                        && alive(*pid)
                })
                .collect()
        })
        .unwrap_or_default()
}

fn wait_until(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    done()
}

#[test]
fn kill_9_of_the_supervisor_stops_every_child_and_the_next_run_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("sup-kill9");
    let run = dir.path().join("run");
    let p = s::demo_pipeline(dir.path(), &ns, 0.0, |_| {});
    let child = Command::new(s::bin("rcmot"))
        .args(["run", p.to_str().unwrap(), "--status", "off"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let supervisor = child.id() as i32;
    let rows = s::wait_rows(&run.join("tracks_fusion.csv"), 30, Duration::from_secs(60));
    let kids = children_of_namespace(&ns);
    s::kill(supervisor, libc::SIGKILL);
    let _ = s::wait_bounded(child, Duration::from_secs(10));
    assert!(rows >= 30, "the pipeline ran: {rows} track rows");
    assert_eq!(kids.len(), 6, "six children before the kill: {kids:?}");
    // Every child gets SIGTERM from the kernel (parent-death signal) and exits.
    let all_gone = wait_until(Duration::from_secs(30), || !kids.iter().any(|p| alive(*p)));
    let left: Vec<i32> = kids.iter().copied().filter(|p| alive(*p)).collect();
    for p in &left {
        s::kill(*p, libc::SIGKILL);
    }
    assert!(all_gone, "children outlived the supervisor: {left:?}");
    // The next run in the namespace removes what the dead run left (the supervisor's dead node,
    // the node counter) and leaves nothing itself.
    let out2 = dir.path().join("run2");
    let p2 = s::write(
        dir.path(),
        "next.toml",
        &pipeline(
            &ns,
            &out2,
            "duration_s = 1",
            "[[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"a\"]\n",
        ),
    );
    let r = s::rcmot(&["run", p2.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    assert!(rcmot_ipc::namespace_leftovers(&ns).is_empty());
}

/// Runs the pipeline; (outcome, run.json, latency.txt).
fn stall_run(
    tag: &str,
    extra_run: &str,
    processes: &str,
) -> (s::Finished, serde_json::Value, String) {
    let (dir, ns, out) = s::scratch(tag);
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(&ns, &out, extra_run, processes),
    );
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    let sum = s::summary(&out);
    let text = std::fs::read_to_string(out.join("latency.txt")).unwrap_or_default();
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    (r, sum, text)
}

#[test]
fn a_process_that_stops_heartbeating_is_reported_restarted_and_fails_the_run() {
    let (r, sum, _) = stall_run(
        "stall-hb",
        "duration_s = 5\nstall_timeout_ms = 800\non_stall = \"restart\"",
        "[[process]]\nname = \"steady\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"steady\"]\n\
         [[process]]\nname = \"mute\"\nbinary = \"rcmot-misbehave\"\n\
         args = [\"--name\", \"mute\", \"--mode\", \"stop-heartbeat\", \"--after-ms\", \"500\"]\n\
         restart_delay_ms = 50\n",
    );
    assert!(!r.status.success(), "a stalled process fails the run");
    assert!(r.stderr.contains("mute stalled"), "{}", r.stderr);
    let mute = s::process(&sum, "mute");
    assert!(mute["stalls"].as_u64().unwrap() >= 1, "{mute:#}");
    assert!(
        mute["restarts"].as_u64().unwrap() >= 1,
        "restarted: {mute:#}"
    );
    let steady = s::process(&sum, "steady");
    assert_eq!(steady["stalls"], 0, "{steady:#}");
    assert_eq!(steady["restarts"], 0);
    assert!(
        sum["warnings"].to_string().contains("no telemetry"),
        "{sum:#}"
    );
}

#[test]
fn a_process_whose_counters_freeze_while_upstream_produces_is_a_stall() {
    let (r, sum, text) = stall_run(
        "stall-prog",
        "duration_s = 4\nstall_timeout_ms = 800\non_stall = \"report\"",
        "[[process]]\nname = \"source\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"source\"]\n\
         [[process]]\nname = \"stuck\"\nbinary = \"rcmot-misbehave\"\n\
         args = [\"--name\", \"stuck\", \"--mode\", \"stall\", \"--after-ms\", \"500\"]\n\
         upstream = [\"source\"]\n",
    );
    assert!(!r.status.success(), "{}", r.stderr);
    let stuck = s::process(&sum, "stuck");
    assert_eq!(stuck["stalls"], 1, "one stall episode: {stuck:#}");
    assert_eq!(stuck["restarts"], 0, "policy report: {stuck:#}");
    assert_eq!(stuck["state"], "stopped");
    assert!(
        sum["warnings"].to_string().contains("no progress"),
        "{sum:#}"
    );
    assert!(text.contains("stuck stalled 1 time(s)"), "{text}");
    assert!(text.contains("stalls"), "stall column: {text}");
}

/// With the defaults (`stall_timeout_ms = 3000`, `on_stall = "restart"`), as in the issue: a
/// process SIGSTOPped for 5 s.
#[test]
fn a_sigstopped_process_is_detected_and_the_run_fails() {
    let (dir, ns, out) = s::scratch("stall-stop");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"frozen\"\nbinary = \"rcmot-misbehave\"\n\
             args = [\"--name\", \"frozen\", \"--tracks-hz\", \"30\"]\nrestart_delay_ms = 50\n",
        ),
    );
    let r = s::run_with(&p, &[], |_| {
        s::wait_rows(&out.join("tracks_fusion.csv"), 10, Duration::from_secs(30));
        let pids = children_of_namespace(&ns);
        assert_eq!(pids.len(), 1, "{pids:?}");
        s::kill(pids[0], libc::SIGSTOP);
        std::thread::sleep(Duration::from_secs(5));
        s::kill(pids[0], libc::SIGCONT);
        // The restarted instance publishes again.
        let n = s::tracks_csv(&out.join("tracks_fusion.csv")).len();
        s::wait_rows(
            &out.join("tracks_fusion.csv"),
            n + 10,
            Duration::from_secs(30),
        );
    });
    assert!(!r.status.success(), "{}", r.stderr);
    assert!(r.stderr.contains("frozen stalled"), "{}", r.stderr);
    let sum = s::summary(&out);
    let f = s::process(&sum, "frozen");
    assert_eq!(f["stalls"], 1, "{f:#}");
    assert_eq!(
        f["restarts"], 1,
        "killed and restarted (on_stall = restart): {f:#}"
    );
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}

#[test]
fn every_start_gets_its_generation_so_ids_stay_unique_across_restarts() {
    let (dir, ns, out) = s::scratch("generation");
    let marker = dir.path().join("crashed-once");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            &format!(
                "[[process]]\nname = \"producer\"\nbinary = \"rcmot-misbehave\"\n\
                 args = [\"--name\", \"producer\", \"--tracks-hz\", \"30\", \"--ids-from-generation\", \
                 \"--mode\", \"crash\", \"--after-ms\", \"700\", \"--once-marker\", \"{}\"]\n\
                 restart_delay_ms = 100\n",
                marker.display()
            ),
        ),
    );
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let ids: std::collections::BTreeSet<u64> = s::tracks_csv(&out.join("tracks_fusion.csv"))
        .iter()
        .map(|r| r.1)
        .collect();
    assert_eq!(
        ids.into_iter().collect::<Vec<_>>(),
        vec![1, 2, 1001, 1002],
        "generation 0, then 1 after the restart"
    );
}

#[test]
fn systemd_gets_ready_watchdog_and_stopping() {
    use std::os::unix::net::UnixDatagram;
    let (dir, ns, out) = s::scratch("sdnotify");
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"a\"]\n",
        ),
    );
    let child = Command::new(s::bin("rcmot"))
        .args(["run", p.to_str().unwrap(), "--status", "off"])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut messages = Vec::new();
    let mut buf = [0u8; 512];
    let t0 = Instant::now();
    while t0.elapsed() < LIMIT && !messages.iter().any(|m: &String| m.contains("STOPPING=1")) {
        if let Ok(n) = sock.recv(&mut buf) {
            messages.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    let r = s::wait_bounded(child, LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let ready = messages.iter().position(|m| m.contains("READY=1"));
    let stopping = messages.iter().position(|m| m.contains("STOPPING=1"));
    let pings = messages
        .iter()
        .filter(|m| m.as_str() == "WATCHDOG=1")
        .count();
    assert!(ready.is_some() && stopping.is_some(), "{messages:?}");
    assert!(ready < stopping, "{messages:?}");
    // 3 s at a 200 ms ping period.
    assert!(pings >= 2, "{pings} watchdog pings: {messages:?}");
}

#[test]
fn absurd_durations_and_sizes_are_refused_by_validate_and_run() {
    let (dir, ns, out) = s::scratch("bounds");
    let proc_a = "[[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\n";
    for (extra, services, field) in [
        (
            "sim_start_delay_ms = 18446744073709551615",
            "",
            "run.sim_start_delay_ms",
        ),
        ("stall_timeout_ms = 99999999999", "", "run.stall_timeout_ms"),
        (
            "shutdown_grace_ms = 18446744073709551615",
            "",
            "run.shutdown_grace_ms",
        ),
        (
            "",
            "[services.rad]\nsubscriber_max_buffer_size = 100000\n",
            "services.rad.subscriber_max_buffer_size",
        ),
        (
            "",
            "[services.rad]\nsubscriber_max_buffer_size = 40\n",
            "services.rad",
        ),
    ] {
        let text = pipeline(&ns, &out, extra, &format!("{proc_a}{services}"));
        let p = s::write(dir.path(), "p.toml", &text);
        for cmd in ["validate", "run"] {
            let r = s::rcmot(&[cmd, p.to_str().unwrap()], LIMIT);
            let all = format!("{}{}", r.stdout, r.stderr);
            assert!(
                !r.status.success(),
                "{cmd} accepted {extra}{services}: {all}"
            );
            assert!(all.contains(field), "{cmd}: {field} not named: {all}");
        }
    }
    // The largest accepted delay still gives a deadline (no overflow): a one-second run with
    // a small delay ends by itself.
    let text = pipeline(&ns, &out, "duration_s = 1", proc_a);
    let p = s::write(dir.path(), "p.toml", &text);
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(s::shm_left(&ns).is_empty());
}

/// (t_ns, id) of the rows of a tracks CSV.
fn id_times(path: &Path) -> Vec<(u64, u64)> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            let _frame = f.next()?;
            let t: u64 = f.next()?.parse().ok()?;
            let id: u64 = f.next()?.parse().ok()?;
            Some((t, id))
        })
        .collect()
}

/// Needs the tracker's id base from `RCMOT_START_GENERATION` (branch `leaf`): on its own the
/// restarted tracker numbers its tracks from 1 again.
#[test]
fn kill_9_of_track_never_reuses_a_fused_track_id() {
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("kill-track");
    let p = s::demo_pipeline(dir.path(), &ns, 0.0, |_| {});
    let run = dir.path().join("run");
    let csv = run.join("tracks_fusion.csv");
    let (mut t_kill, mut t_restarted) = (0u64, 0u64);
    let r = s::run_with(&p, &[], |_| {
        s::wait_rows(&csv, 150, Duration::from_secs(60));
        let pids = s::pids_of("rcmot-track", &ns);
        assert_eq!(pids.len(), 1, "one track: {pids:?}");
        t_kill = shm_types::monotonic_ns();
        s::kill(pids[0], libc::SIGKILL);
        let restarted = wait_until(Duration::from_secs(20), || {
            let now = s::pids_of("rcmot-track", &ns);
            now.len() == 1 && now[0] != pids[0]
        });
        assert!(restarted, "track not restarted");
        t_restarted = shm_types::monotonic_ns();
        let n = id_times(&csv).len();
        s::wait_rows(&csv, n + 150, Duration::from_secs(60));
    });
    assert!(r.status.success(), "{}", r.stderr);
    let rows = id_times(&csv);
    let before: std::collections::BTreeSet<u64> =
        rows.iter().filter(|r| r.0 < t_kill).map(|r| r.1).collect();
    let after: std::collections::BTreeSet<u64> = rows
        .iter()
        .filter(|r| r.0 > t_restarted)
        .map(|r| r.1)
        .collect();
    assert!(
        !before.is_empty() && !after.is_empty(),
        "{before:?} {after:?}"
    );
    // The tracker hands out ids in increasing order, so the first one handed out every id up to
    // the largest it published: any id of the restarted tracker at or below it is a reuse.
    let first_max = before.iter().max().copied().unwrap_or(0);
    let reused: Vec<&u64> = after.iter().filter(|id| **id <= first_max).collect();
    assert!(
        reused.is_empty(),
        "ids the first tracker had already handed out (≤ {first_max}) reused by the restarted \
         one: {reused:?} (before {before:?}, after {after:?})"
    );
    let sum = s::summary(&run);
    assert_eq!(s::process(&sum, "track")["restarts"], 1);
}
