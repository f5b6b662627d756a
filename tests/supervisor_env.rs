//! What the supervisor hands its children through the environment takes effect in them: a
//! pipeline's `[services.*]` sizing (`RCMOT_SERVICE_SIZING`) changes the shared memory the
//! children allocate, and real-time mode (`RCMOT_MLOCKALL=1`) makes a process lock its memory
//! or say clearly why it could not.

mod supervisor_support;

use std::time::Duration;
use supervisor_support as s;

const LIMIT: Duration = Duration::from_secs(60);

fn run_misbehave(tag: &str, services: &str) -> (serde_json::Value, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace(tag);
    let out = dir.path().join("run");
    let text = format!(
        "[run]\nduration_s = 2\nnamespace = \"{ns}\"\noutput_dir = \"{}\"\nsim_start_delay_ms = 100\n\
         status_period_ms = 300\nshutdown_grace_ms = 1000\n\
         [[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"a\", \"--tracks-hz\", \"30\"]\n\
         [[process]]\nname = \"b\"\nbinary = \"rcmot-misbehave\"\nargs = [\"--name\", \"b\"]\n{services}",
        out.display()
    );
    let p = s::write(dir.path(), "p.toml", &text);
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let sum = s::summary(&out);
    let left = s::shm_left(&ns);
    (sum, left)
}

#[test]
fn pipeline_service_sizing_reaches_every_process() {
    // max_loaned_samples is a publisher property: only a child that applies the override
    // preallocates the extra samples (the service itself is created by the supervisor).
    let extra_loans = 6u64;
    let (base, left) = run_misbehave("szbase", "");
    assert!(left.is_empty(), "{left:?}");
    let (big, left) = run_misbehave(
        "szbig",
        &format!(
            "[services.telemetry]\nmax_loaned_samples = {}\n",
            1 + extra_loans
        ),
    );
    assert!(left.is_empty(), "{left:?}");
    for sum in [&base, &big] {
        for name in ["a", "b"] {
            let p = s::process(sum, name);
            assert!(p["telemetry_samples"].as_u64().unwrap() > 0, "{p:#}");
        }
        assert!(sum["tracks_frames"].as_u64().unwrap() > 10, "{sum:#}");
    }
    let size = |v: &serde_json::Value| v["shm_peak_size_bytes"].as_u64().unwrap();
    let grown = size(&big).saturating_sub(size(&base));
    // Two telemetry publishers × extra loans × one telemetry sample each.
    let expected = 2 * extra_loans * shm_types::TELEMETRY_MAX_BYTES as u64;
    assert!(
        grown >= expected * 9 / 10,
        "/dev/shm grew by {grown} bytes, expected ≈ {expected} (base {}, with override {})",
        size(&base),
        size(&big)
    );
}

#[test]
fn realtime_mode_locks_child_memory_or_warns() {
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("mlock");
    let out = dir.path().join("run");
    let text = format!(
        "[run]\nduration_s = 1.5\nnamespace = \"{ns}\"\noutput_dir = \"{}\"\nsim_start_delay_ms = 200\n\
         status_period_ms = 300\nshutdown_grace_ms = 2000\nrealtime = true\nrealtime_priority = 5\n\
         scenario = \"controlled-1\"\n\
         [[process]]\nname = \"camera_detect\"\nbinary = \"rcmot-camera-detect\"\n\
         args = [\"--source\", \"sim\", \"--scenario\", \"{{scenario}}\", \"--sim-epoch-ns\", \"{{sim_epoch_ns}}\", \
         \"--namespace\", \"{{namespace}}\"]\n",
        out.display()
    );
    let p = s::write(dir.path(), "p.toml", &text);
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(r.status.success(), "{}", r.stderr);
    let log = std::fs::read_to_string(out.join("logs/camera_detect.log")).unwrap();
    assert!(
        log.contains("memory locked (mlockall") || log.contains("mlockall not permitted"),
        "the child neither locked its memory nor warned:\n{log}"
    );
    let sum = s::summary(&out);
    let cam = s::process(&sum, "camera_detect");
    assert!(
        cam["accounting"]["produced"].as_u64().unwrap() > 0,
        "{cam:#}"
    );
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}
