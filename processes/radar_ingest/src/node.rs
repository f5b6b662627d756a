//! [`IngestSource`]: the process `radar_ingest` as a [`rcmot_ipc::runtime::Source`], and its
//! command-line options ([`IngestArgs`]).
//!
//! - `--source sim`: frame `k` shows the scenario at `k·period` and is due at
//!   `sim_epoch + k·period` (CLOCK_MONOTONIC; the supervisor passes the same epoch to the
//!   camera). It is rendered into the loan ahead of time — starting only 1.5 × the recent render
//!   time before it is due — and sent at that instant with `t_capture_ns` = the due time (or the
//!   moment it was ready, if the render finished late). A radar outage publishes nothing; a
//!   simulator more than a period behind skips ahead (counted as `late`).
//! - `--source file`: paced at the frame period (`--pace realtime`) or as fast as possible;
//!   `--loop` restarts at the end; a truncated last frame is zero-filled and flagged.
//! - `--source udp`: DCA1000 packets reassembled by byte counter; lost packets are zero-filled,
//!   counted (`incomplete`, `missing_bytes`) and flagged, never shift later data.
//!
//! The runner paces (`Pacing::Ahead`: produce into the loan, then wait until due), stamps,
//! sends and records `produce`, `age`, `late`. Frames a source skipped are this stage's
//! `dropped_overflow`; frames the simulator skipped to catch up, `dropped_late`.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::ValueEnum;
use rcmot_ipc::SlicePublisher;
use rcmot_ipc::runtime::{BoxError, FrameInfo, Produced, Setup, Source};
use rcmot_ipc::service::SliceLoan;
use rcmot_radar::RadarConfig;
use shm_types::{AdcHeader, CI16, ServiceSizing, Stage, monotonic_ns, service_names as names};

#[cfg(feature = "sim")]
use crate::SimSource;
use crate::{AdcSource, FileSource, Pacing, SourceFilter, UdpSource, UdpSourceConfig};

/// Where frames come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    /// Built-in simulator (live, truth-free).
    Sim,
    /// DCA1000 `.bin` capture.
    File,
    /// Live DCA1000 UDP data packets.
    Udp,
}

/// File pacing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Pace {
    /// One frame per frame period.
    Realtime,
    /// As fast as possible.
    Fast,
}

/// The process's source options.
#[derive(Debug, Clone, clap::Args)]
pub struct IngestArgs {
    /// Where frames come from.
    #[arg(long, value_enum, default_value = "sim")]
    pub source: SourceKind,
    /// TI mmWave CLI profile of the radar.
    #[arg(long, default_value = "configs/radar/awr1843_rad256.cfg")]
    pub cfg: PathBuf,
    /// sim: scenario preset name or TOML path.
    #[arg(long, default_value = "campus-street")]
    pub scenario: String,
    /// sim: seed (same seed → same data as `rcmot sim`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// sim: scenario time 0; file with `--pace realtime`: time of frame 0 (CLOCK_MONOTONIC ns,
    /// default: now). Give the camera the same epoch to replay a recording in sync.
    #[arg(long)]
    pub sim_epoch_ns: Option<u64>,
    /// sim: render each frame right after the previous one was published instead of just
    /// before it is due (then the synthesis overlaps the previous frame's processing).
    #[arg(long)]
    pub render_asap: bool,
    /// file: the `.bin` capture.
    #[arg(long)]
    pub adc: Option<PathBuf>,
    /// file: pacing.
    #[arg(long, value_enum, default_value = "realtime")]
    pub pace: Pace,
    /// file: start again at the end.
    #[arg(long = "loop")]
    pub looping: bool,
    /// udp: address to bind (the host interface the DCA1000 sends to; TI: 192.168.33.30).
    #[arg(long, default_value = "192.168.33.30:4098")]
    pub udp_bind: SocketAddr,
    /// udp: the only sender accepted, IP or IP:PORT (the DCA1000 FPGA; TI: 192.168.33.180).
    #[arg(long, default_value = "192.168.33.180")]
    pub udp_source: SourceFilter,
    /// udp: kernel receive buffer to ask for.
    #[arg(long, default_value_t = 16 * 1024 * 1024)]
    pub udp_rcvbuf_bytes: usize,
}

/// Configuration of [`IngestSource`]: the options and the radar profile they name.
#[derive(Debug, Clone)]
pub struct IngestConfig {
    /// Command-line options.
    pub args: IngestArgs,
    /// The loaded radar profile (`args.cfg`).
    pub radar: RadarConfig,
}

/// Errors of building the source.
#[derive(Debug, thiserror::Error)]
pub enum IngestSetupError {
    /// `--source sim` in a binary built without the `sim` feature.
    #[error("--source sim needs the `sim` feature (this binary was built without the simulator)")]
    NoSimulator,
    /// `--source file` without `--adc`.
    #[error("--source file needs --adc <capture.bin>")]
    NoCapture,
    /// The profile's frame is not chirps × rx × samples.
    #[error("radar config {path}: ADC frame of {len} samples is not chirps × rx × samples")]
    FrameSize {
        /// Profile path.
        path: String,
        /// Samples per frame.
        len: usize,
    },
    /// A source failed to open.
    #[error("{what}: {source}")]
    Open {
        /// What was opened.
        what: String,
        /// The cause.
        source: crate::IngestError,
    },
}

fn make_source(
    args: &IngestArgs,
    cfg: &RadarConfig,
) -> Result<Box<dyn AdcSource>, IngestSetupError> {
    let open = |what: String| move |source| IngestSetupError::Open { what, source };
    Ok(match args.source {
        #[cfg(not(feature = "sim"))]
        SourceKind::Sim => return Err(IngestSetupError::NoSimulator),
        #[cfg(feature = "sim")]
        SourceKind::Sim => {
            let epoch_ns = args.sim_epoch_ns.unwrap_or_else(monotonic_ns);
            let src = SimSource::new(&args.scenario, cfg, args.seed, epoch_ns)
                .map_err(open(format!("loading scenario {:?}", args.scenario)))?;
            Box::new(src.with_pacing(Pacing::Ahead).render_asap(args.render_asap))
        }
        SourceKind::File => {
            let path = args.adc.clone().ok_or(IngestSetupError::NoCapture)?;
            let pacing = match args.pace {
                Pace::Realtime => Pacing::Ahead,
                Pace::Fast => Pacing::Fast,
            };
            let mut src = FileSource::open(&path, cfg, pacing, args.looping)
                .map_err(open(format!("opening ADC capture {}", path.display())))?;
            if let Some(epoch) = args.sim_epoch_ns {
                src = src.with_start_ns(epoch);
            }
            Box::new(src)
        }
        SourceKind::Udp => {
            let udp = UdpSourceConfig {
                bind: args.udp_bind,
                source: args.udp_source,
                rcvbuf_bytes: args.udp_rcvbuf_bytes,
                ..UdpSourceConfig::default()
            };
            let src = UdpSource::bind(cfg, udp)
                .map_err(open(format!("binding UDP {}", args.udp_bind)))?;
            tracing::info!(addr = %src.local_addr(), source = %args.udp_source, "listening for DCA1000 packets");
            Box::new(src)
        }
    })
}

/// The recording's (t0_wall_ns, radar_period_ns) from the `meta.json` next to `adc`, if any.
fn recorded_times(adc: &std::path::Path) -> Result<Option<(u64, u64)>, BoxError> {
    let Some(meta) = adc
        .parent()
        .map(|d| d.join("meta.json"))
        .filter(|m| m.exists())
    else {
        return Ok(None);
    };
    let m = rcmot_recording::read_meta(&meta)?;
    Ok(Some((m.t0_wall_ns, m.radar_period_ns.max(1))))
}

/// The `radar_ingest` process: one of the sources writing into the loaned ADC sample.
pub struct IngestSource {
    source: Box<dyn AdcSource>,
    template: AdcHeader,
    /// Lockstep on a recording: (t0_wall_ns, radar_period_ns) of its `meta.json`, so frame `k`
    /// carries the recorded time `t0 + k·period`, as in `rcmot replay`.
    recorded: Option<(u64, u64)>,
}

impl std::fmt::Debug for IngestSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IngestSource")
            .field("template", &self.template)
            .finish_non_exhaustive()
    }
}

impl Source for IngestSource {
    type Config = IngestConfig;
    type Output = SlicePublisher<CI16, AdcHeader>;
    const ID: Stage = Stage::RadarIngest;

    fn new(cfg: IngestConfig, setup: &mut Setup<'_>) -> Result<(Self, Self::Output), BoxError> {
        let radar = &cfg.radar;
        let source = make_source(&cfg.args, radar)?;
        let template = AdcHeader {
            num_chirps: radar.chirps_per_frame as u32,
            num_rx: radar.num_rx() as u32,
            num_samples: radar.num_samples as u32,
            ..Default::default()
        };
        let len = radar.adc_frame_len();
        if template.len() != len {
            return Err(IngestSetupError::FrameSize {
                path: cfg.args.cfg.display().to_string(),
                len,
            }
            .into());
        }
        let recorded = match (&cfg.args.source, &cfg.args.adc) {
            (SourceKind::File, Some(adc)) if setup.lockstep() => recorded_times(adc)?,
            _ => None,
        };
        let output = SlicePublisher::open(setup.node(), names::ADC, &ServiceSizing::ADC, len)?;
        tracing::info!(source = ?cfg.args.source, samples = len, period_ms = radar.frame_period_ms, "radar_ingest ready");
        Ok((
            Self {
                source,
                template,
                recorded,
            },
            output,
        ))
    }

    fn next_start_ns(&self) -> u64 {
        self.source.next_start_ns()
    }

    fn produce(&mut self, loan: &mut SliceLoan<'_, CI16, AdcHeader>) -> Result<Produced, BoxError> {
        let (h, payload) = loan.parts_mut();
        let f = match self.source.next_frame(payload)? {
            Some(f) => f,
            None if self.source.finished() => return Ok(Produced::End),
            None => return Ok(Produced::Nothing), // receive timeout or outage
        };
        *h = self.template;
        h.lost_packets = f.lost_packets;
        h.zero_filled_bytes = f.zero_filled_bytes;
        Ok(Produced::Frame(FrameInfo {
            seq: f.seq,
            t_capture_ns: f.t_capture_ns,
            t_wall_ns: f.t_wall_ns,
            t_recorded_ns: self.recorded.map(|(t0, period)| t0 + f.seq * period),
            flags: f.flags,
            due_ns: f.due_ns,
            skipped_frames: f.skipped_frames,
            late_frames: f.late_frames,
            missing_bytes: f.zero_filled_bytes,
        }))
    }

    fn rejected(&self) -> u64 {
        self.source.rejected()
    }

    fn shutdown(&mut self) {
        self.source.log_summary();
    }
}
