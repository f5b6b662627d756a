//! Supervisor fault handling with real misbehaving processes (`rcmot-misbehave`): crash loops,
//! SIGTERM-ignoring children, restarts that resume, SIGINT shutdown, bad configs, missing
//! binaries. Each test has its own namespace and output directory and bounded waits.

mod supervisor_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use supervisor_support as s;

const LIMIT: Duration = Duration::from_secs(60);

fn pipeline(ns: &str, out: &std::path::Path, extra_run: &str, processes: &str) -> String {
    let defaults = [
        ("duration_s", "3"),
        ("sim_start_delay_ms", "100"),
        ("shutdown_grace_ms", "1000"),
    ];
    s::pipeline(ns, out, &defaults, extra_run, processes)
}

#[test]
fn crash_loop_stops_after_max_restarts_and_the_report_says_so() {
    let (dir, ns, out) = s::scratch("crashloop");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"steady\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"steady\"]\n\
             [[process]]\nname = \"crashy\"\nbinary = \"rcmot-misbehave\"\n\
             args = [\"--name\", \"crashy\", \"--mode\", \"crash\", \"--after-ms\", \"100\"]\n\
             restart = \"on-failure\"\nmax_restarts = 3\nrestart_delay_ms = 50\n",
        ),
    );
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(
        !r.status.success(),
        "a process that gave up fails the run:\n{}",
        r.stderr
    );
    assert!(r.stderr.contains("crashy"), "{}", r.stderr);
    let sum = s::summary(&out);
    let crashy = s::process(&sum, "crashy");
    assert_eq!(crashy["restarts"], 3, "{crashy:#}");
    assert_eq!(crashy["gave_up"], true);
    assert_eq!(crashy["state"], "gave-up");
    assert!(
        crashy["exit"].as_str().unwrap().contains("SIGABRT"),
        "{crashy:#}"
    );
    // The rest keeps running.
    let steady = s::process(&sum, "steady");
    assert_eq!(steady["restarts"], 0);
    assert_eq!(steady["state"], "stopped");
    let text = std::fs::read_to_string(out.join("latency.txt")).unwrap();
    assert!(text.contains("max_restarts reached"), "{text}");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}

#[test]
fn a_child_ignoring_sigterm_is_killed_after_the_grace_period() {
    let (dir, ns, out) = s::scratch("stubborn");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"deaf\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--mode\", \"ignore-sigterm\", \"--no-ipc\"]\n\
             [[process]]\nname = \"hang\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"hang\", \"--mode\", \"hang\"]\n",
        ),
    );
    let t0 = Instant::now();
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let sum = s::summary(&out);
    for name in ["deaf", "hang"] {
        let pr = s::process(&sum, name);
        assert_eq!(pr["state"], "stopped", "{pr:#}");
        assert!(pr["exit"].as_str().unwrap().contains("SIGKILL"), "{pr:#}");
    }
    assert!(
        sum["warnings"].to_string().contains("did not exit"),
        "{sum:#}"
    );
    assert!(
        t0.elapsed() >= Duration::from_secs(4),
        "ran 3 s + 1 s grace"
    );
    // The SIGKILLed node's resources were cleaned up.
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    assert_eq!(sum["shm_leftovers"].as_array().map(Vec::len), Some(0));
}

#[test]
fn a_crashed_producer_is_restarted_and_its_tracks_resume() {
    let (dir, ns, out) = s::scratch("resume");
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
                 args = [\"--name\", \"producer\", \"--tracks-hz\", \"30\", \"--mode\", \"crash\", \"--after-ms\", \"800\", \
                 \"--once-marker\", \"{}\"]\nrestart_delay_ms = 100\n",
                marker.display()
            ),
        ),
    );
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let sum = s::summary(&out);
    let pr = s::process(&sum, "producer");
    assert_eq!(pr["restarts"], 1, "{pr:#}");
    assert_eq!(pr["state"], "stopped");
    let rows = s::tracks_csv(&out.join("tracks_fusion.csv"));
    // Tracks before the crash (frames from the first instance) and after (seq restarts at 0).
    let restarts_in_seq = rows.windows(2).filter(|w| w[1].0 < w[0].0).count();
    assert_eq!(
        restarts_in_seq,
        1,
        "one sequence restart in {} rows",
        rows.len()
    );
    let last_seq = rows.last().map(|r| r.0).unwrap_or(0);
    assert!(
        last_seq >= 30,
        "tracks resumed for ≥ 1 s after the restart: last seq {last_seq}"
    );
    let ids: std::collections::BTreeSet<u64> = rows.iter().map(|r| r.1).collect();
    assert_eq!(ids.into_iter().collect::<Vec<_>>(), vec![1, 2]);
    // Accounting adds up over both instances.
    assert!(
        pr["accounting"]["processed"].as_u64().unwrap() >= rows.len() as u64 / 2 - 5,
        "{pr:#}"
    );
    assert!(s::shm_left(&ns).is_empty());
}

#[test]
fn sigint_stops_the_run_cleanly_and_writes_the_report() {
    let (dir, ns, out) = s::scratch("sigint");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"producer\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"producer\", \"--tracks-hz\", \"30\"]\n",
        ),
    )
    .to_str()
    .unwrap()
    .to_owned();
    let child = Command::new(s::bin("rcmot"))
        .args(["run", &p, "--duration-s", "0", "--status", "plain"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait (bounded) until fused tracks flow: the producer's log exists and time has passed.
    let t0 = Instant::now();
    while !out.join("logs/producer.log").exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: plain syscall on the pid of our own child.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let r = s::wait_bounded(child, LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(
        r.stderr.contains("producer"),
        "status lines name the process:\n{}",
        r.stderr
    );
    let sum = s::summary(&out);
    assert!(
        sum["end_reason"].as_str().unwrap().contains("interrupted"),
        "{sum:#}"
    );
    assert!(sum["tracks_rows"].as_u64().unwrap() > 20, "{sum:#}");
    assert_eq!(s::process(&sum, "producer")["state"], "stopped");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    // `rcmot latency` reprints the same report from latency.hlog + run.json.
    let again = s::rcmot(&["latency", out.to_str().unwrap()], LIMIT);
    assert!(again.status.success(), "{}", again.stderr);
    let text = std::fs::read_to_string(out.join("latency.txt")).unwrap();
    assert_eq!(again.stdout, text);
    assert!(text.contains("producer/proc"), "{text}");
    let hlog = std::fs::read_to_string(out.join("latency.hlog")).unwrap();
    assert!(hlog.contains("Tag=producer/proc"), "{hlog}");
}

#[test]
fn bad_pipeline_toml_names_the_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = s::write(
        dir.path(),
        "bad.toml",
        "[run]\nduration_s = 1\n\n[[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\nrestart_polcy = \"never\"\n",
    );
    for cmd in ["validate", "run"] {
        let r = s::rcmot(&[cmd, p.to_str().unwrap()], LIMIT);
        assert!(!r.status.success());
        let all = format!("{}{}", r.stdout, r.stderr);
        assert!(all.contains("restart_polcy"), "{cmd}: {all}");
        assert!(all.contains("bad.toml:7:"), "{cmd}: {all}");
    }
    let p = s::write(
        dir.path(),
        "bad2.toml",
        "[run]\nduration_s = -3\n[[process]]\nname = \"a\"\nbinary = \"x\"\n",
    );
    let r = s::rcmot(&["validate", p.to_str().unwrap()], LIMIT);
    assert!(!r.status.success());
    assert!(r.stdout.contains("run.duration_s"), "{}", r.stdout);
}

#[test]
fn a_missing_binary_is_named_and_nothing_starts() {
    let (dir, ns, out) = s::scratch("missing");
    let p = s::write(
        dir.path(),
        "p.toml",
        &pipeline(
            &ns,
            &out,
            "",
            "[[process]]\nname = \"ok\"\nbinary = \"rcmot-misbehave\"\n\
             [[process]]\nname = \"ghost\"\nbinary = \"rcmot-no-such-stage\"\n",
        ),
    );
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(!r.status.success());
    assert!(r.stderr.contains("rcmot-no-such-stage"), "{}", r.stderr);
    assert!(r.stderr.contains("ghost"), "{}", r.stderr);
    assert!(r.stderr.contains("cargo build"), "build hint: {}", r.stderr);
    assert!(!out.join("logs/ok.log").exists(), "nothing was started");
    let r = s::rcmot(
        &["validate", "--check-binaries", p.to_str().unwrap()],
        LIMIT,
    );
    assert!(!r.status.success());
    assert!(r.stdout.contains("rcmot-no-such-stage"), "{}", r.stdout);
}
