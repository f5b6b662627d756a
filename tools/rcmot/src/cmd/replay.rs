//! `rcmot replay`: the whole pipeline offline on a recording, in one process, deterministically.
//!
//! ```text
//! rcmot replay rec/c1 --out out/c1 [--track-config track.toml] [--no-cfd] [--quiet]
//! ```
//!
//! Chain (the same stage structs as the processes): `adc.bin` → `RadFft` → `RadarDetector`,
//! `camera.csv` → `CameraDetections`, both in time order into `OnlineCalibrator`
//! (`rcmot_calibrate::offline::run_recording`) and into `TrackNode`; each input is followed by
//! `poll` with `now` = that frame's timestamp, so pairing and timeouts behave as live.
//!
//! Writes `tracks_radar.csv`, `tracks_camera.csv`, `tracks_fusion.csv`
//! (`frame,t_ns,id,class,x,y,vx,vy`, frame = radar frame index of the update time), `calibration.json`
//! (final calibration, if one was estimated), `detections_radar.csv` and `replay.json` (counters).
//! Same input → byte-identical output.

use anyhow::{Context, Result};
use rcmot_calibrate::CalibConfig;
use rcmot_calibrate::offline::{Event, run_recording};
use rcmot_recording::{Recording, TrackRow, write_tracks_csv};
use rcmot_track::{NoCfd, TrackConfig, TrackNode};
use shm_types::{ObjectClass, TrackerKind, Tracks};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (radar.cfg, adc.bin, camera.csv, meta.json).
    pub recording: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Tracker configuration TOML (`TrackConfig` fields; default: built-in defaults).
    #[arg(long)]
    pub track_config: Option<PathBuf>,
    /// Calibration configuration TOML (`CalibConfig` fields; default: built-in defaults).
    #[arg(long)]
    pub calib_config: Option<PathBuf>,
    /// Fusion without the CFD stage (distance-only association of radar and camera).
    #[arg(long)]
    pub no_cfd: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Everything a replay produced, in memory.
#[derive(Debug, Default)]
pub struct ReplayOutput {
    /// Track rows per tracker (indexed by `TrackerKind as usize`).
    pub tracks: [Vec<TrackRow>; 3],
    /// `detections_radar.csv` text.
    pub detections_csv: String,
    /// Final calibration.
    pub calibration: Option<shm_types::Calibration>,
    /// Node counters.
    pub stats: rcmot_track::TrackNodeStats,
    /// Radar frames processed / camera frames processed.
    pub frames: (u64, u64),
}

/// Collects the rows of one tracker: one row per track per radar frame index; a later update
/// that maps to the same frame replaces the earlier one (camera-driven steps can be denser).
#[derive(Debug, Default)]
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
        for tr in t.as_slice() {
            self.rows.push(TrackRow {
                frame,
                t_ns: t.t_update_ns,
                id: tr.id,
                class: ObjectClass::from_u8(tr.class),
                x: tr.x_m,
                y: tr.y_m,
                vx: tr.vx_mps,
                vy: tr.vy_mps,
            });
        }
    }
}

/// Runs the pipeline on `dir` and returns the outputs (no files written).
pub fn replay(
    dir: &Path,
    track_cfg: TrackConfig,
    calib_cfg: CalibConfig,
    use_cfd: bool,
    bar: &indicatif::ProgressBar,
) -> Result<ReplayOutput> {
    let rec =
        Recording::open(dir).with_context(|| format!("opening recording {}", dir.display()))?;
    let meta = rec
        .read_meta()
        .with_context(|| format!("reading {}", rec.meta.display()))?;
    let period = meta.radar_period_ns.max(1);
    let t0 = meta.t0_wall_ns;
    bar.set_length(meta.radar_frames);
    let frame_of = |t: u64| -> u64 { (t.saturating_sub(t0) + period / 2) / period };

    let mut node = TrackNode::new(track_cfg).context("tracker configuration")?;
    if !use_cfd {
        node.set_cfd(Box::new(NoCfd));
    }
    let mut out = Box::new([Tracks::EMPTY; 3]);
    let mut collectors: [Collector; 3] = Default::default();
    let mut detections_csv = String::from(
        "frame,t_ns,range_m,azimuth_rad,x_m,y_m,velocity_mps,snr_db,extent_range_m,extent_cross_m,class\n",
    );
    let mut poll = |node: &mut TrackNode, now: u64, out: &mut [Tracks; 3]| {
        while node.poll(now, out) {
            let frame = frame_of(out[TrackerKind::Fusion as usize].t_update_ns);
            for (c, t) in collectors.iter_mut().zip(out.iter()) {
                c.push(frame, t);
            }
        }
    };
    let summary = run_recording(dir, &Default::default(), &[calib_cfg], |ev| match ev {
        Event::Radar(d) => {
            let t = d.frame.t_capture_ns;
            for r in d.as_slice() {
                let _ = writeln!(
                    detections_csv,
                    "{},{},{:.4},{:.5},{:.4},{:.4},{:.4},{:.2},{:.3},{:.3},{}",
                    d.frame.seq,
                    t,
                    r.range_m,
                    r.azimuth_rad,
                    r.x_m,
                    r.y_m,
                    r.velocity_mps,
                    r.snr_db,
                    r.extent_range_m,
                    r.extent_cross_m,
                    ObjectClass::from_u8(r.class).name()
                );
            }
            node.on_radar(d, t);
            poll(&mut node, t, &mut out);
            bar.inc(1);
        }
        Event::Camera { detections, .. } => {
            let t = detections.frame.t_capture_ns;
            node.on_camera(detections, t);
            poll(&mut node, t, &mut out);
        }
        Event::Estimate { calibration, .. } => node.on_calibration(calibration),
    })
    .with_context(|| format!("replaying {}", dir.display()))?;
    poll(&mut node, u64::MAX, &mut out);
    bar.finish_and_clear();
    let calibration = summary.final_calibrations.first().copied().flatten();
    Ok(ReplayOutput {
        tracks: collectors.map(|c| c.rows),
        detections_csv,
        calibration,
        stats: node.stats(),
        frames: (summary.radar_frames, summary.camera_frames),
    })
}

fn load_toml_text(path: &Option<PathBuf>) -> Result<Option<String>> {
    path.as_ref()
        .map(|p| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())))
        .transpose()
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let track_cfg = match load_toml_text(&args.track_config)? {
        Some(t) => TrackConfig::parse(&t).with_context(|| {
            format!(
                "{}",
                args.track_config
                    .as_deref()
                    .unwrap_or(Path::new(""))
                    .display()
            )
        })?,
        None => TrackConfig::default(),
    };
    let calib_cfg = match load_toml_text(&args.calib_config)? {
        Some(t) => CalibConfig::from_toml(&t).with_context(|| {
            format!(
                "{}",
                args.calib_config
                    .as_deref()
                    .unwrap_or(Path::new(""))
                    .display()
            )
        })?,
        None => CalibConfig::default(),
    };
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "replay {bar:40} {pos}/{len} radar frames {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let r = replay(&args.recording, track_cfg, calib_cfg, !args.no_cfd, &bar)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    for kind in TrackerKind::ALL {
        let p = args.out.join(format!("tracks_{}.csv", kind.name()));
        write_tracks_csv(&p, &r.tracks[kind as usize])
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let p = args.out.join("detections_radar.csv");
    std::fs::write(&p, &r.detections_csv).with_context(|| format!("writing {}", p.display()))?;
    let p = args.out.join("calibration.json");
    match &r.calibration {
        Some(c) => {
            rcmot_calibrate::save(&p, c).with_context(|| format!("writing {}", p.display()))?
        }
        None => {
            // A stale file from an earlier run must not pass for this run's result.
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
            tracing::warn!("no calibration was estimated: camera detections were never placed");
        }
    }
    let s = r.stats;
    let info = serde_json::json!({
        "recording": args.recording.display().to_string(),
        "radar_frames": r.frames.0, "camera_frames": r.frames.1,
        "radar_steps": s.radar_steps, "paired_steps": s.paired_steps,
        "camera_steps": s.camera_steps, "uncalibrated_steps": s.uncalibrated_steps,
        "radar_dropped": s.radar_dropped, "camera_unused": s.camera_unused,
        "calibration_epoch": r.calibration.map_or(0, |c| c.epoch),
        "calibration_error_m": r.calibration.map(|c| c.reproj_error_m),
        "track_rows": { "radar": r.tracks[0].len(), "camera": r.tracks[1].len(), "fusion": r.tracks[2].len() },
    });
    let p = args.out.join("replay.json");
    std::fs::write(&p, serde_json::to_string_pretty(&info)? + "\n")
        .with_context(|| format!("writing {}", p.display()))?;
    eprintln!(
        "replayed {} radar / {} camera frames: {} radar steps ({} paired), {} camera-only steps, \
         calibration epoch {} → {}",
        r.frames.0,
        r.frames.1,
        s.radar_steps,
        s.paired_steps,
        s.camera_steps,
        r.calibration.map_or(0, |c| c.epoch),
        args.out.display()
    );
    Ok(())
}
