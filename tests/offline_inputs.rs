//! Bad recordings through the real `rcmot` binary (issue 14, "silent wrong results"): every
//! case gives an error or a counted warning, never a silently wrong number.
//!
//! - `rcmot eval` against a ground truth without objects is an error (it printed MOTA −inf, or
//!   1.000 when the tracks were empty too).
//! - `rcmot replay` reads camera.csv with the live `CsvSource` (it is the same source), which
//!   refuses rows out of frame order with their line (it made 1221 frames out of 449).
//! - Duplicated rows are dropped and boxes beyond a frame's capacity truncated, each warned
//!   about with its count and written to replay.json (they were dropped silently).
//! - An empty or short `adc.bin` against `meta.json` is an error naming both files and the
//!   counts (an empty one replayed as "0 radar frames" with exit 0).
//!
//! Needs the release binaries: `cargo build --release --workspace --bins`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

/// Simulates `seconds` of controlled-1 into `dir`.
fn simulate(dir: &Path, seconds: f64) {
    let s = rcmot_sim::Scenario::load("controlled-1").expect("preset");
    let opts = rcmot_sim::RecordOptions {
        seconds: Some(seconds),
        seed: Some(1),
    };
    rcmot_sim::write_recording(&s, dir, &opts, &mut |_, _| {}).expect("recording");
}

/// A copy of the recording `src` in `dst` with `camera.csv` replaced by `camera`; `adc.bin` is
/// hard-linked (read only) unless `adc` gives its new contents.
fn variant(src: &Path, dst: &Path, camera: Option<&str>, adc: Option<&[u8]>) {
    std::fs::create_dir_all(dst).expect("mkdir");
    for f in [
        "radar.cfg",
        "meta.json",
        "camera.csv",
        "gt.csv",
        "scenario.toml",
    ] {
        std::fs::copy(src.join(f), dst.join(f)).expect("copy");
    }
    match adc {
        Some(bytes) => std::fs::write(dst.join("adc.bin"), bytes).expect("write adc"),
        None => std::fs::hard_link(src.join("adc.bin"), dst.join("adc.bin")).expect("link adc"),
    }
    if let Some(text) = camera {
        std::fs::write(dst.join("camera.csv"), text).expect("write camera.csv");
    }
}

/// Runs `rcmot args…`; stderr without ANSI colour codes.
fn rcmot(args: &[&std::ffi::OsStr]) -> (Output, String) {
    let out = std::process::Command::new(common::bin("rcmot"))
        .args(args)
        .env("RUST_LOG", "info")
        .output()
        .expect("run rcmot");
    let raw = String::from_utf8_lossy(&out.stderr);
    let mut err = String::with_capacity(raw.len());
    let mut chars = raw.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d == 'm' {
                    break;
                }
            }
        } else {
            err.push(c);
        }
    }
    (out, err)
}

fn replay(rec: &Path, out: &Path) -> (Output, String) {
    rcmot(&[
        "replay".as_ref(),
        rec.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ])
}

fn json(path: PathBuf) -> serde_json::Value {
    let text = std::fs::read_to_string(&path).expect("read json");
    serde_json::from_str(&text).expect("parse json")
}

fn camera_lines(rec: &Path) -> (String, Vec<String>) {
    let text = std::fs::read_to_string(rec.join("camera.csv")).expect("camera.csv");
    let mut lines = text.lines().map(str::to_owned);
    let header = lines.next().expect("header");
    (header, lines.collect())
}

#[test]
fn eval_refuses_a_ground_truth_without_objects() {
    let d = tempfile::tempdir().expect("tempdir");
    let header = "frame,t_ns,id,class,x,y,vx,vy\n";
    let gt = d.path().join("gt.csv");
    std::fs::write(&gt, header).expect("gt");
    let tracks = d.path().join("tracks.csv");
    let empty = d.path().join("empty_tracks.csv");
    std::fs::write(&tracks, format!("{header}0,0,1,car,1.0,8.0,0.0,0.0\n")).expect("tracks");
    std::fs::write(&empty, header).expect("empty tracks");
    for t in [&tracks, &empty] {
        for json in [false, true] {
            let mut args = vec![
                "eval".as_ref(),
                "--gt".as_ref(),
                gt.as_os_str(),
                "--tracks".as_ref(),
                t.as_os_str(),
            ];
            if json {
                args.push("--json".as_ref());
            }
            let (out, err) = rcmot(&args);
            assert!(
                !out.status.success(),
                "{} gave a number: {}",
                t.display(),
                String::from_utf8_lossy(&out.stdout)
            );
            assert!(
                err.contains("ground truth holds no object") && err.contains("gt.csv"),
                "{err}"
            );
        }
    }
}

#[test]
fn replay_refuses_camera_rows_out_of_frame_order_with_the_line() {
    let d = tempfile::tempdir().expect("tempdir");
    let rec = d.path().join("rec");
    simulate(&rec, 2.0);
    let (header, rows) = camera_lines(&rec);
    // Even rows first, then odd ones: most frames are split in two places of the file, frame
    // order is broken. The reference is the same rows stably sorted by frame (boxes of one
    // frame keep their order in the file, as the live source keeps them).
    let shuffled_rows: Vec<&String> = rows
        .iter()
        .step_by(2)
        .chain(rows.iter().skip(1).step_by(2))
        .collect();
    let frame_of = |r: &str| -> u64 {
        r.split(',')
            .next()
            .and_then(|f| f.parse().ok())
            .expect("frame")
    };
    let mut sorted_rows = shuffled_rows.clone();
    sorted_rows.sort_by_key(|r| frame_of(r));
    let join = |v: &[&String]| {
        format!(
            "{header}\n{}\n",
            v.iter().map(|s| s.as_str()).collect::<Vec<_>>().join("\n")
        )
    };
    let sorted = d.path().join("sorted");
    variant(&rec, &sorted, Some(&join(&sorted_rows)), None);
    let shuffled = d.path().join("shuffled");
    variant(&rec, &shuffled, Some(&join(&shuffled_rows)), None);
    let (a, err_a) = replay(&sorted, &d.path().join("out_a"));
    assert!(a.status.success(), "{err_a}");
    // Replay reads camera.csv with the live CsvSource's reader, which refuses rows out of
    // frame order with their line (the live source and replay agree: neither guesses).
    let (b, err_b) = replay(&shuffled, &d.path().join("out_b"));
    assert!(
        !b.status.success(),
        "an unsorted camera.csv must be refused"
    );
    assert!(
        err_b.contains("camera.csv:") && err_b.contains("rows must be ordered by frame"),
        "{err_b}"
    );
}

#[test]
fn replay_counts_duplicated_and_truncated_camera_rows() {
    let d = tempfile::tempdir().expect("tempdir");
    let rec = d.path().join("rec");
    simulate(&rec, 1.0);
    let (header, rows) = camera_lines(&rec);
    // Every row twice (each copy right after its row: frame order is kept), and 2000
    // distinct boxes more in frame 5.
    let frame5: Vec<&String> = rows.iter().filter(|r| r.starts_with("5,")).collect();
    let t5 = frame5
        .first()
        .and_then(|r| r.split(',').nth(1))
        .expect("frame 5 has a detection")
        .to_owned();
    let last5 = rows
        .iter()
        .rposition(|r| r.starts_with("5,"))
        .expect("frame 5 row");
    let mut text = format!("{header}\n");
    for (i, r) in rows.iter().enumerate() {
        for _ in 0..2 {
            text.push_str(r);
            text.push('\n');
        }
        if i == last5 {
            for k in 0..2000 {
                let u = (k % 600) as f32 + 0.25 * (k / 600) as f32;
                text.push_str(&format!(
                    "5,{t5},person,0.5000,{u:.3},100.000,{:.3},200.000\n",
                    u + 10.0
                ));
            }
        }
    }
    let bad = d.path().join("bad");
    variant(&rec, &bad, Some(&text), None);
    let (out, err) = replay(&bad, &d.path().join("out"));
    assert!(out.status.success(), "{err}");
    let dup = rows.len();
    let truncated = frame5.len() + 2000 - shm_types::MAX_CAMERA_DETECTIONS;
    assert!(err.contains(&format!("duplicate_rows={dup}")), "{err}");
    assert!(
        err.contains(&format!("truncated_rows={truncated}")),
        "{err}"
    );
    let j = json(d.path().join("out/replay.json"));
    assert_eq!(j["camera_rows_duplicate"], dup as u64, "{j}");
    assert_eq!(j["camera_rows_truncated"], truncated as u64, "{j}");
}

#[test]
fn replay_and_detect_refuse_an_empty_or_short_adc_bin() {
    let d = tempfile::tempdir().expect("tempdir");
    let rec = d.path().join("rec");
    simulate(&rec, 1.0);
    let meta = json(rec.join("meta.json"));
    let frames = meta["radar_frames"].as_u64().expect("radar_frames");
    let adc = std::fs::read(rec.join("adc.bin")).expect("adc");
    let frame_bytes = adc.len() / frames as usize;
    for (name, keep) in [
        ("empty", 0usize),
        ("short", 10 * frame_bytes + frame_bytes / 2),
    ] {
        let v = d.path().join(name);
        variant(&rec, &v, None, Some(&adc[..keep]));
        let complete = keep / frame_bytes;
        let (out, err) = replay(&v, &d.path().join(format!("out_{name}")));
        assert!(!out.status.success(), "{name} adc.bin replayed: {err}");
        for want in [
            "adc.bin".to_string(),
            "meta.json".to_string(),
            format!("holds {complete} complete radar frames"),
            format!("says {frames}"),
        ] {
            assert!(err.contains(&want), "{name}: no `{want}` in {err}");
        }
        let (out, err) = rcmot(&[
            "detect".as_ref(),
            "--recording".as_ref(),
            v.as_os_str(),
            "--out".as_ref(),
            d.path().join(format!("{name}.csv")).as_os_str(),
        ]);
        assert!(!out.status.success(), "{name} adc.bin detected: {err}");
        assert!(err.contains(&format!("says {frames}")), "{err}");
    }
}
