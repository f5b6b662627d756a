//! Developer tool: tune the tracker in seconds instead of minutes.
//!
//! The expensive part of `rcmot replay` (RAD FFT, radar detection, online calibration) does not
//! depend on the tracker, so it runs once per recording and its event stream (radar detections,
//! camera detections, calibration estimates, in the order the offline pipeline hands them to
//! `TrackNode`) is cached; the tracker then replays from the cache exactly as `rcmot replay`
//! runs it (same calls in the same order, so the same tracks) and is evaluated in-process
//! with `rcmot_eval` (CLEAR MOT, `--max-dist 2`).
//!
//! ```text
//! cargo run --release --example track_tune -- cache <recording> <cache_dir>
//! cargo run --release --example track_tune -- run [--config t.toml] [--warm] [--tracks out_dir]
//!     [--recalibrate | --calib-config c.toml] [--pairs pairs.csv] <cache_dir>...
//! ```
//! `cache` writes `<cache_dir>/events.bin` and copies `gt.csv`; `run` prints one JSON line per
//! cache and tracker (`rec`, `tracker`, `mota`, `fpr`, `fnr`, `idswr`, `motp_m`, counts).
//! `--warm` starts the tracker and the calibrator (run again, as below) with the calibrator's
//! final estimate (as `rcmot replay --initial-calibration <first pass>/calibration.json`). `--recalibrate` (default calibration
//! config) or `--calib-config` runs the online calibrator again on the cached detections instead
//! of replaying the cached estimates, fed exactly as the offline pipeline feeds it, so a
//! calibration change is measured without re-caching (with the default config it reproduces the
//! cached estimates); `--pairs` writes the pairs it accepted (`t_ns,u,v,x_m,y_m,class,score`). `tools/track_tune.py` loops over
//! presets and seeds and tabulates the means.

use anyhow::{Context, Result, bail};
use rcmot_calibrate::{CalibConfig, OnlineCalibrator, PairSample};
use rcmot_eval::{EvalConfig, Object, evaluate};
use rcmot_offline::pipeline::{Event, PipelineConfig, run_recording};
use rcmot_recording::{Recording, TrackRow, read_gt_csv, write_tracks_csv};
use rcmot_track::{TrackConfig, TrackNode};
use shm_types::{
    Calibration, CameraDetection, CameraDetections, RadarDetection, RadarDetections, TrackerKind,
    Tracks,
};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"RCTTUNE1";
const TAG_CAMERA: u8 = 1;
const TAG_RADAR: u8 = 2;
const TAG_ESTIMATE: u8 = 3;
const TAG_FINAL: u8 = 4;

const RADAR_HEAD: usize = size_of::<RadarDetections>() - 64 * size_of::<RadarDetection>();
const CAMERA_HEAD: usize = size_of::<CameraDetections>() - 64 * size_of::<CameraDetection>();

/// The bytes of a plain-number `repr(C)` value.
fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: only called with the shm_types message structs, `repr(C)` of integers and floats
    // whose compile-time size asserts in shm_types prove they hold no padding, so every byte
    // is initialised; the slice borrows `v` for its lifetime.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The bytes of a plain-number `repr(C)` value, writable.
fn bytes_of_mut<T: Copy>(v: &mut T) -> &mut [u8] {
    // SAFETY: as `bytes_of`; every bit pattern is a valid value of these structs (integers and
    // floats only), so any bytes written through the slice leave a valid `T`.
    unsafe { std::slice::from_raw_parts_mut((v as *mut T).cast::<u8>(), size_of::<T>()) }
}

enum Ev {
    Camera(Box<CameraDetections>),
    Radar(Box<RadarDetections>, u64),
    Estimate(Box<Calibration>),
}

struct Cache {
    t0: u64,
    period: u64,
    events: Vec<Ev>,
    last: Option<Calibration>,
}

fn cache(rec: &Path, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let meta = Recording::open(rec)?.read_meta()?;
    let mut out = Vec::<u8>::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&meta.t0_wall_ns.to_le_bytes());
    out.extend_from_slice(&meta.radar_period_ns.max(1).to_le_bytes());
    // `RCMOT_TUNE_FFT=<fft options TOML>`: cache what the chain gives with other FFT options
    // (e.g. `doppler_compensation = true`).
    let fft_path = std::env::var_os("RCMOT_TUNE_FFT").map(PathBuf::from);
    let cfg = PipelineConfig {
        calibrators: vec![CalibConfig::default()],
        tracker: None,
        fft: rcmot_radar_fft::FftOptions::load_or_default(fft_path.as_deref())?,
        // `RCMOT_TUNE_DETECT=<detector TOML>` likewise.
        detector: match std::env::var_os("RCMOT_TUNE_DETECT") {
            Some(p) => rcmot_radar_detect::DetectorConfig::from_file(PathBuf::from(p))?,
            None => Default::default(),
        },
        ..Default::default()
    };
    let mut last = None;
    run_recording(rec, &cfg, |ev| match ev {
        Event::Camera { detections, .. } => {
            out.push(TAG_CAMERA);
            let n = CAMERA_HEAD + detections.count as usize * size_of::<CameraDetection>();
            out.extend_from_slice(&bytes_of(detections)[..n]);
        }
        Event::Radar(f) => {
            out.push(TAG_RADAR);
            out.extend_from_slice(&f.t_ns.to_le_bytes());
            let n = RADAR_HEAD + f.detections.count as usize * size_of::<RadarDetection>();
            out.extend_from_slice(&bytes_of(f.detections)[..n]);
        }
        Event::Estimate { index, calibration } => {
            if index == 0 {
                out.push(TAG_ESTIMATE);
                out.extend_from_slice(bytes_of(calibration));
                last = Some(*calibration);
            }
        }
        Event::Tracks(_) => {}
    })
    .with_context(|| format!("replaying {}", rec.display()))?;
    if let Some(c) = last {
        out.push(TAG_FINAL);
        out.extend_from_slice(bytes_of(&c));
    }
    std::fs::File::create(dir.join("events.bin"))?.write_all(&out)?;
    std::fs::copy(rec.join("gt.csv"), dir.join("gt.csv"))?;
    Ok(())
}

fn load(dir: &Path) -> Result<Cache> {
    let mut buf = Vec::new();
    let p = dir.join("events.bin");
    std::fs::File::open(&p)
        .with_context(|| format!("opening {}", p.display()))?
        .read_to_end(&mut buf)?;
    if buf.len() < 24 || &buf[..8] != MAGIC {
        bail!("{}: not a track_tune cache", p.display());
    }
    let u64_at = |b: &[u8]| u64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8]));
    let (t0, period) = (u64_at(&buf[8..]), u64_at(&buf[16..]));
    let mut i = 24;
    let mut events = Vec::new();
    let mut last = None;
    let short = || anyhow::anyhow!("{}: truncated", p.display());
    while i < buf.len() {
        let tag = buf[i];
        i += 1;
        match tag {
            TAG_CAMERA => {
                let mut d = Box::new(CameraDetections::EMPTY);
                let head = buf.get(i..i + CAMERA_HEAD).ok_or_else(short)?;
                bytes_of_mut(&mut *d)[..CAMERA_HEAD].copy_from_slice(head);
                let n = CAMERA_HEAD + d.count as usize * size_of::<CameraDetection>();
                let all = buf.get(i..i + n).ok_or_else(short)?;
                bytes_of_mut(&mut *d)[..n].copy_from_slice(all);
                i += n;
                events.push(Ev::Camera(d));
            }
            TAG_RADAR => {
                let t = u64_at(buf.get(i..i + 8).ok_or_else(short)?);
                i += 8;
                let mut d = Box::new(RadarDetections::EMPTY);
                let head = buf.get(i..i + RADAR_HEAD).ok_or_else(short)?;
                bytes_of_mut(&mut *d)[..RADAR_HEAD].copy_from_slice(head);
                let n = RADAR_HEAD + d.count as usize * size_of::<RadarDetection>();
                let all = buf.get(i..i + n).ok_or_else(short)?;
                bytes_of_mut(&mut *d)[..n].copy_from_slice(all);
                i += n;
                events.push(Ev::Radar(d, t));
            }
            TAG_ESTIMATE | TAG_FINAL => {
                let mut c = Calibration::default();
                let n = size_of::<Calibration>();
                bytes_of_mut(&mut c).copy_from_slice(buf.get(i..i + n).ok_or_else(short)?);
                i += n;
                if tag == TAG_ESTIMATE {
                    events.push(Ev::Estimate(Box::new(c)));
                } else {
                    last = Some(c);
                }
            }
            t => bail!("{}: unknown tag {t} at byte {}", p.display(), i - 1),
        }
    }
    Ok(Cache {
        t0,
        period,
        events,
        last,
    })
}

#[derive(Default)]
struct Collector {
    rows: Vec<TrackRow>,
    cur_frame: Option<u64>,
    cur_start: usize,
}

impl Collector {
    fn push(&mut self, frame: u64, t: &Tracks) {
        if self.cur_frame == Some(frame) {
            self.rows.truncate(self.cur_start);
        } else {
            self.cur_frame = Some(frame);
            self.cur_start = self.rows.len();
        }
        self.rows.extend(rcmot_recording::track_rows(frame, t));
    }
}

/// Where the tracker's calibrations come from.
#[derive(Clone)]
enum Calib {
    /// The estimates cached with the detections.
    Cached,
    /// A calibrator with this configuration, run on the cached detections in the order the
    /// offline pipeline feeds it (after the tracker's own call and poll), its estimates handed
    /// to the tracker as they come: what the cache would hold had it been made with it.
    Rerun(Box<CalibConfig>),
}

/// With `RCMOT_TUNE_SHOW_ESTIMATES` set, one line per estimate of a rerun calibrator on stderr.
fn show_estimate(k: &Calibration) {
    if std::env::var_os("RCMOT_TUNE_SHOW_ESTIMATES").is_some() {
        eprintln!(
            "estimate t {:.1} s epoch {} pairs {} inliers {}/{} err {:.1} px {:.2} m flags {}",
            k.frame.t_capture_ns as f64 * 1e-9,
            k.epoch,
            k.window_pairs,
            k.inliers_upper,
            k.inliers_lower,
            k.reproj_error_px,
            k.reproj_error_m,
            k.flags
        );
    }
}

/// The final estimate of a calibrator with `cfg` over the cache (a warm start's calibration).
fn final_calibration(c: &Cache, cfg: &CalibConfig) -> Result<Option<Calibration>> {
    let mut cal = OnlineCalibrator::new(cfg.clone())?;
    for ev in &c.events {
        match ev {
            Ev::Camera(d) => {
                cal.on_camera(d);
            }
            Ev::Radar(d, _) => {
                cal.on_radar(d);
            }
            Ev::Estimate(_) => {}
        }
    }
    cal.flush();
    Ok(cal.current().copied())
}

/// Runs the tracker over a cache as the offline pipeline does; rows per tracker, and the pairs
/// a rerun calibrator accepted. A warm start runs the calibrator again (the default one for
/// `Calib::Cached`, whose cached estimates are a cold calibrator's), started from the final
/// estimate as the offline pipeline and the live process start it.
fn track(
    c: &Cache,
    cfg: TrackConfig,
    warm: bool,
    calib: &Calib,
) -> Result<([Vec<TrackRow>; 3], Vec<PairSample>)> {
    let cal_cfg = match calib {
        Calib::Rerun(k) => Some((**k).clone()),
        Calib::Cached if warm => Some(CalibConfig::default()),
        Calib::Cached => None,
    };
    let initial = match (warm, calib) {
        (false, _) => None,
        // The cache's own final estimate is the default calibrator's.
        (true, Calib::Cached) => c.last,
        (true, Calib::Rerun(k)) => final_calibration(c, k)?,
    };
    if warm && initial.is_none() {
        bail!("no final calibration in the cache for --warm");
    }
    let mut node = TrackNode::new(cfg)?;
    let mut cal = cal_cfg.map(OnlineCalibrator::new).transpose()?;
    if let Some(cal) = cal.as_mut() {
        cal.log_pairs();
    }
    if let Some(k) = initial {
        node.on_calibration(&k);
        if let Some(cal) = cal.as_mut() {
            cal.set_initial(k);
        }
    }
    let mut out = Box::new([Tracks::EMPTY; 3]);
    let mut cols: [Collector; 3] = Default::default();
    let frame_of = |t: u64| (t.saturating_sub(c.t0) + c.period / 2) / c.period;
    let mut poll = |node: &mut TrackNode, now: u64, cols: &mut [Collector; 3]| {
        while node.poll(now, &mut out) {
            let f = frame_of(out[TrackerKind::Fusion as usize].t_update_ns);
            for (col, t) in cols.iter_mut().zip(out.iter()) {
                col.push(f, t);
            }
        }
    };
    for ev in &c.events {
        match ev {
            Ev::Camera(d) => {
                let t = d.frame.t_capture_ns;
                node.on_camera(d, t);
                poll(&mut node, t, &mut cols);
                if let Some(k) = cal.as_mut().and_then(|cal| cal.on_camera(d)) {
                    show_estimate(&k);
                    node.on_calibration(&k);
                }
            }
            Ev::Radar(d, t) => {
                node.on_radar(d, *t);
                poll(&mut node, *t, &mut cols);
                if let Some(k) = cal.as_mut().and_then(|cal| cal.on_radar(d)) {
                    show_estimate(&k);
                    node.on_calibration(&k);
                }
            }
            Ev::Estimate(k) => {
                if cal.is_none() {
                    node.on_calibration(k);
                }
            }
        }
    }
    if let Some(k) = cal.as_mut().and_then(OnlineCalibrator::flush) {
        node.on_calibration(&k);
    }
    poll(&mut node, u64::MAX, &mut cols);
    let pairs = cal
        .as_mut()
        .map(OnlineCalibrator::take_pair_log)
        .unwrap_or_default();
    Ok((cols.map(|c| c.rows), pairs))
}

fn run(args: &[String]) -> Result<()> {
    let mut cfg = TrackConfig::default();
    let mut warm = false;
    let mut tracks_out: Option<PathBuf> = None;
    let mut calib = Calib::Cached;
    let mut pairs_out: Option<PathBuf> = None;
    let mut dirs = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--config" => {
                let p = it.next().context("--config needs a path")?;
                let text = std::fs::read_to_string(p).with_context(|| format!("reading {p}"))?;
                cfg = TrackConfig::parse(&text).with_context(|| p.clone())?;
            }
            "--warm" => warm = true,
            "--recalibrate" => calib = Calib::Rerun(Box::default()),
            "--calib-config" => {
                let p = it.next().context("--calib-config needs a path")?;
                calib = Calib::Rerun(Box::new(
                    CalibConfig::load(Path::new(p)).with_context(|| p.clone())?,
                ));
            }
            "--pairs" => pairs_out = Some(PathBuf::from(it.next().context("--pairs file")?)),
            "--tracks" => tracks_out = Some(PathBuf::from(it.next().context("--tracks dir")?)),
            d => dirs.push(PathBuf::from(d)),
        }
    }
    let names = ["radar", "camera", "fusion"];
    for d in dirs {
        let c = load(&d)?;
        let (rows, pairs) = track(&c, cfg, warm, &calib)?;
        if let Some(p) = &pairs_out {
            let mut text = String::from("t_ns,u,v,x_m,y_m,class,score\n");
            for q in &pairs {
                text += &format!(
                    "{},{},{},{},{},{},{}\n",
                    q.t_ns, q.u, q.v, q.x_m, q.y_m, q.class, q.score
                );
            }
            std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        }
        let gt = Object::from_rows(&read_gt_csv(&d.join("gt.csv"))?);
        for (k, name) in names.iter().enumerate() {
            if let Some(o) = &tracks_out {
                std::fs::create_dir_all(o)?;
                write_tracks_csv(&o.join(format!("tracks_{name}.csv")), &rows[k])?;
            }
            let m = evaluate(
                &gt,
                &Object::from_rows(&rows[k]),
                &EvalConfig { max_dist_m: 2.0 },
            )?;
            let t = &m.total;
            println!(
                "{}",
                serde_json::json!({
                    "rec": d.display().to_string(), "tracker": name, "warm": warm,
                    "mota": t.mota(), "fpr": t.fpr(), "fnr": t.fnr(), "idswr": t.idswr(),
                    "motp_m": if t.motp_m().is_finite() { t.motp_m() } else { 0.0 },
                    "gt": t.gt, "fp": t.fp, "fn": t.fn_, "idsw": t.idsw,
                })
            );
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("cache") if args.len() == 3 => cache(Path::new(&args[1]), Path::new(&args[2])),
        Some("run") => run(&args[1..]),
        _ => bail!(
            "usage: track_tune cache <recording> <cache_dir> | run [--config t.toml] [--warm] [--tracks dir] [--recalibrate | --calib-config c.toml] [--pairs pairs.csv] <cache_dir>..."
        ),
    }
}
