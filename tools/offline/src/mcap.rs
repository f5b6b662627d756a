//! MCAP recordings as offline input (feature `mcap`): [`export`] converts a recording
//! directory into an MCAP file (`rcmot export-mcap`), [`import`] writes the recording
//! directory an MCAP file holds (ADC frames → `adc.bin`, camera detections → `camera.csv`,
//! `radar.cfg` and `meta.json` from its attachments or derived from the messages), so `rcmot
//! replay` / `rcmot eval` run the one offline pipeline on it unchanged.
//!
//! Round trip: `import(export(dir))` replays to byte-identical tracks (`tests/record_mcap.rs`).
//! A live recording has no frame numbers in the file order a directory needs: ADC frame `i`
//! of the directory is the frame with `seq = first seq + i`; frames the recorder missed become
//! all-zero frames (an outage, which replay passes over), and the radar period is the
//! recording's median frame interval.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rcmot_mcap::channels::{read_value, value_bytes};
use rcmot_mcap::{RcmotChannel, Recording as Mcap, RecordingWriter};
use rcmot_radar::RadarConfig;
use rcmot_recording::{
    CameraRow, FrameClock, GtRow, Meta, Recording, TrackListFrames, TrackRow, write_camera_csv,
    write_meta,
};
use shm_types::{AdcHeader, CameraDetections, FrameHeader, ObjectClass, Tracks};

use crate::OfflineError;
use crate::camera::CameraStage;

/// Attachments [`export`] stores: the recording directory's files besides `adc.bin` and
/// `camera.csv` (which become messages).
pub const ATTACHED_FILES: [&str; 4] = ["radar.cfg", "meta.json", "gt.csv", "scenario.toml"];

/// Errors of converting between MCAP files and recording directories.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The MCAP file is unreadable, truncated, corrupt or of another schema version.
    #[error(transparent)]
    Read(#[from] rcmot_mcap::ReadError),
    /// Writing the MCAP file failed.
    #[error(transparent)]
    Write(#[from] rcmot_mcap::WriteError),
    /// The recording directory failed.
    #[error(transparent)]
    Offline(#[from] Box<OfflineError>),
    /// A file of the directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The MCAP file lacks what a replay needs.
    #[error("{path}: {what}")]
    Missing {
        /// The MCAP file.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> McapError + '_ {
    move |source| McapError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn offline(e: impl Into<OfflineError>) -> McapError {
    McapError::Offline(Box::new(e.into()))
}

/// What [`export`] wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// ADC frames.
    pub radar_frames: u64,
    /// Camera frames.
    pub camera_frames: u64,
    /// Bytes of the file.
    pub bytes: u64,
}

/// Writes the recording in `dir` as the MCAP file `out`: `adc` messages (one per frame of
/// `adc.bin`, as `radar_ingest --source file` publishes them), `camera_detections` messages
/// (as `camera_detect --source csv` publishes them, features included), the other files as
/// attachments. Times: the recording's (`meta.t0_wall_ns + i·period` for radar frames, the
/// `t_ns` column for camera frames); log time = publish time = capture time.
pub fn export(dir: &Path, out: &Path) -> Result<ExportSummary, McapError> {
    let rec = Recording::open(dir).map_err(offline)?;
    let meta = rec.read_meta().map_err(offline)?;
    let cfg = RadarConfig::from_file(&rec.radar_cfg).map_err(|source| {
        offline(OfflineError::RadarConfig {
            path: rec.radar_cfg.clone(),
            source: Box::new(source),
        })
    })?;
    let mut extra = BTreeMap::new();
    extra.insert("source".to_string(), dir.display().to_string());
    extra.insert("scenario".to_string(), meta.scenario.clone());
    extra.insert("sim_seed".to_string(), meta.seed.to_string());
    let mut w = RecordingWriter::create(out, "rcmot export-mcap", 0, &extra)?;
    for name in ATTACHED_FILES {
        let p = dir.join(name);
        if p.is_file() {
            let data = std::fs::read(&p).map_err(io(&p))?;
            w.attach(name, "text/plain", meta.t0_wall_ns, &data)?;
        }
    }
    let adc = std::fs::read(&rec.adc).map_err(io(&rec.adc))?;
    let frame_bytes = cfg.adc_frame_bytes.max(1);
    let period = if meta.radar_period_ns > 0 {
        meta.radar_period_ns
    } else {
        cfg.frame_period_ns()
    };
    let mut camera = CameraStage::open(&rec, &meta).map_err(offline)?;
    let mut frame = vec![0u8; frame_bytes];
    let mut summary = ExportSummary::default();
    let n_frames = adc.len().div_ceil(frame_bytes) as u64;
    for i in 0..n_frames {
        let start = i as usize * frame_bytes;
        let chunk = &adc[start..(start + frame_bytes).min(adc.len())];
        frame[..chunk.len()].copy_from_slice(chunk);
        frame[chunk.len()..].fill(0);
        let t = meta.t0_wall_ns + i * period;
        // Camera frames up to this radar frame's time first (the replay order).
        while let Some(tc) = camera.peek_t_ns().map_err(offline)? {
            if tc > t {
                break;
            }
            write_camera(&mut w, &mut camera, &mut summary)?;
        }
        let missing = (frame_bytes - chunk.len()) as u64;
        let header = AdcHeader {
            frame: FrameHeader {
                seq: i,
                t_capture_ns: t,
                t_sensor_wall_ns: t,
                flags: FrameHeader::FLAG_REPLAYED
                    | if missing > 0 {
                        FrameHeader::FLAG_INCOMPLETE
                    } else {
                        0
                    },
                ..Default::default()
            },
            num_chirps: cfg.chirps_per_frame as u32,
            num_rx: cfg.num_rx() as u32,
            num_samples: cfg.num_samples as u32,
            lost_packets: 0,
            zero_filled_bytes: missing,
        };
        let mut data = Vec::with_capacity(size_of::<AdcHeader>() + frame_bytes);
        data.extend_from_slice(value_bytes(&header));
        data.extend_from_slice(&frame);
        w.write_rcmot(RcmotChannel::Adc, t, t, &data)?;
        summary.radar_frames += 1;
    }
    while camera.peek_t_ns().map_err(offline)?.is_some() {
        write_camera(&mut w, &mut camera, &mut summary)?;
    }
    w.finish()?;
    summary.bytes = std::fs::metadata(out).map_err(io(out))?.len();
    Ok(summary)
}

fn write_camera(
    w: &mut RecordingWriter,
    camera: &mut CameraStage,
    summary: &mut ExportSummary,
) -> Result<(), McapError> {
    if let Some(d) = camera.take() {
        let t = d.frame.t_capture_ns;
        w.write_rcmot(RcmotChannel::CameraDetections, t, t, value_bytes(d))?;
        summary.camera_frames += 1;
    }
    Ok(())
}

/// Median of the positive differences of `ts` (0 when there are none).
fn median_step(ts: &[u64]) -> u64 {
    let mut d: Vec<u64> = ts
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .filter(|d| *d > 0)
        .collect();
    d.sort_unstable();
    d.get(d.len() / 2).copied().unwrap_or(0)
}

/// Writes the recording directory `dir` (created) that the MCAP file `path` holds, and
/// returns it: see the module docs.
pub fn import(path: &Path, dir: &Path) -> Result<Recording, McapError> {
    let m = Mcap::open(path)?;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let rec = Recording::at(dir);
    let missing = |what: &str| McapError::Missing {
        path: path.to_path_buf(),
        what: what.into(),
    };
    let radar_cfg = m
        .attachment("radar.cfg")
        .ok_or_else(|| missing("no radar.cfg attachment: the radar profile is needed to replay ADC frames (record with [record] in a pipeline whose [run] radar_cfg exists)"))?;
    std::fs::write(&rec.radar_cfg, radar_cfg).map_err(io(&rec.radar_cfg))?;
    for name in ["gt.csv", "scenario.toml"] {
        if let Some(data) = m.attachment(name) {
            let p = dir.join(name);
            std::fs::write(&p, data).map_err(io(&p))?;
        }
    }
    let cfg = RadarConfig::from_file(&rec.radar_cfg).map_err(|source| {
        offline(OfflineError::RadarConfig {
            path: rec.radar_cfg.clone(),
            source: Box::new(source),
        })
    })?;

    // Radar: frames by seq, gaps zero-filled.
    let frames: Vec<(AdcHeader, &[u8])> = m
        .messages_of(RcmotChannel::Adc)
        .filter_map(|msg| {
            let data = m.data(msg);
            read_value::<AdcHeader>(data).map(|h| (h, &data[size_of::<AdcHeader>()..]))
        })
        .collect();
    if frames.is_empty() {
        return Err(missing(
            "no ADC frames (channel /rcmot/adc): nothing to replay",
        ));
    }
    let first = frames[0].0.frame;
    let times: Vec<u64> = frames.iter().map(|f| f.0.frame.t_capture_ns).collect();
    let frame_bytes = cfg.adc_frame_bytes;
    let mut adc = Vec::new();
    let mut next_seq = first.seq;
    for (h, payload) in &frames {
        if h.frame.seq < next_seq {
            continue; // a restarted source: keep the first run of frames
        }
        let gap = (h.frame.seq - next_seq) as usize;
        adc.resize(adc.len() + gap * frame_bytes, 0);
        let n = payload.len().min(frame_bytes);
        adc.extend_from_slice(&payload[..n]);
        adc.resize(adc.len() + (frame_bytes - n), 0);
        next_seq = h.frame.seq + 1;
    }
    std::fs::write(&rec.adc, &adc).map_err(io(&rec.adc))?;
    let radar_frames = (adc.len() / frame_bytes.max(1)) as u64;

    // Camera: one row per detection.
    let mut rows = Vec::new();
    let (mut image, mut cam_times) = ((0u32, 0u32), Vec::new());
    for msg in m.messages_of(RcmotChannel::CameraDetections) {
        let Some(d) = read_value::<CameraDetections>(m.data(msg)) else {
            continue;
        };
        image = (d.image_width, d.image_height);
        cam_times.push(d.frame.t_capture_ns);
        for det in d.as_slice() {
            rows.push(CameraRow {
                frame: d.frame.seq,
                t_ns: d.frame.t_capture_ns,
                class: ObjectClass::from_u8(det.class),
                conf: det.confidence,
                u0: det.u0,
                v0: det.v0,
                u1: det.u1,
                v1: det.v1,
            });
        }
    }
    write_camera_csv(&rec.camera_csv, &rows).map_err(offline)?;

    let recorded: Option<Meta> = m
        .attachment("meta.json")
        .and_then(|b| rcmot_recording::parse_meta(&String::from_utf8_lossy(b), path).ok());
    let radar_period_ns = match &recorded {
        Some(r) if r.radar_period_ns > 0 => r.radar_period_ns,
        _ => match median_step(&times) {
            0 => cfg.frame_period_ns(),
            p => p,
        },
    };
    let camera_period_ns = match &recorded {
        Some(r) if r.camera_period_ns > 0 => r.camera_period_ns,
        _ => median_step(&cam_times),
    };
    let info = m.info().cloned().unwrap_or_default();
    let meta = match recorded {
        Some(r) => Meta { radar_frames, ..r },
        None => Meta {
            producer: format!("rcmot import of {}", path.display()),
            scenario: info.get("scenario").cloned().unwrap_or_default(),
            seed: info
                .get("sim_seed")
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            radar_frames,
            radar_period_ns,
            camera_frames: cam_times.len() as u64,
            camera_period_ns,
            image_width: image.0,
            image_height: image.1,
            t0_wall_ns: first.t_capture_ns,
            duration_s: radar_frames as f64 * radar_period_ns as f64 * 1e-9,
            radar_outage_frames: Vec::new(),
        },
    };
    write_meta(&rec.meta, &meta).map_err(offline)?;
    Ok(rec)
}

/// The ground truth an MCAP file carries (its `gt.csv` attachment: recorded on a recording
/// directory by `[record]`, or written by [`export`]). Read without loading the file whole.
pub fn gt_rows(path: &Path) -> Result<Vec<GtRow>, McapError> {
    let bytes =
        rcmot_mcap::read::read_attachment(path, "gt.csv")?.ok_or_else(|| McapError::Missing {
            path: path.to_path_buf(),
            what: "no gt.csv attachment: ground truth is recorded only for runs on a recording \
               directory ([run] recording) or simulator recordings converted by `rcmot export-mcap`"
                .into(),
        })?;
    rcmot_recording::parse_gt_csv(&String::from_utf8_lossy(&bytes), path).map_err(offline)
}

/// The track lists of `channel` (`tracks/fusion`, `tracks/radar`, `tracks/camera`) of an MCAP
/// file as tracks-CSV rows, the way the run wrote its CSV: with the recording's frame clock
/// (`meta.json` attachment) the `frame` column is the radar frame nearest each list's time and
/// a frame's last list stands for it (as `rcmot replay` and a lockstep run write it); without
/// one, `frame` is the `seq` of the frame that drove each list, every list kept (as a
/// real-time run's `tracks_fusion.csv`).
pub fn track_rows(path: &Path, channel: RcmotChannel) -> Result<Vec<TrackRow>, McapError> {
    let m = Mcap::open(path)?;
    if m.channel_id(channel).is_none() {
        return Err(McapError::Missing {
            path: path.to_path_buf(),
            what: format!(
                "no /rcmot/{} channel: record it ([record] channels)",
                channel.service()
            ),
        });
    }
    let clock = m
        .attachment("meta.json")
        .and_then(|b| rcmot_recording::parse_meta(&String::from_utf8_lossy(b), path).ok())
        .map(|meta| FrameClock::of(&meta));
    let mut frames = TrackListFrames::new(clock);
    let mut rows = Vec::new();
    let lists = m
        .messages_of(channel)
        .filter_map(|msg| read_value::<Tracks>(m.data(msg)));
    for t in lists {
        if let Some((f, l)) = frames.push(&t) {
            rows.extend(rcmot_recording::track_rows(f, &l));
        }
    }
    if let Some((f, l)) = frames.finish() {
        rows.extend(rcmot_recording::track_rows(f, &l));
    }
    Ok(rows)
}

/// The recording directory to replay for `input`: `input` itself when it is a directory,
/// else the MCAP file imported into `scratch` ([`import`]).
pub fn recording_dir(input: &Path, scratch: &Path) -> Result<PathBuf, McapError> {
    if input.is_dir() {
        return Ok(input.to_path_buf());
    }
    Ok(import(input, scratch)?.dir)
}
