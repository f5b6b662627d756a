//! Truth-free live generators for the pipeline's `sim` sources.
//!
//! [`LiveRadar`] renders the ADC frame and [`LiveCamera`] the detection list of a given frame
//! index; nothing else leaves them (no poses, intrinsics or ground truth). Frame `k` of the radar
//! is scenario time `k · period`; camera frame `j` is `offset + j · period_camera`. Two processes
//! started separately agree on the world state when they derive the index from the same epoch
//! (`t = now − epoch`, `index = t / period`). With the same seed the frames equal those that
//! `rcmot sim` writes.
//!
//! Past the scenario's duration the generators **loop the scenario**: scenario time is
//! `t mod duration_s` (the objects jump back to their start positions; closed paths make the
//! seam invisible), while the noise and detector errors keep drawing fresh values from the raw
//! index. Outage intervals repeat with the loop: a radar outage makes [`LiveRadar::frame`]
//! return `false` (publish nothing), a camera outage makes [`LiveCamera::frame`] return `false`.
//!
//! ```
//! use rcmot_sim::live::{LiveRadar, LiveCamera};
//! let cfg = rcmot_radar::RadarConfig::parse(rcmot_sim::live::DEFAULT_RADAR_CFG, "default").unwrap();
//! let mut radar = LiveRadar::new("controlled-1", &cfg, 1).unwrap();
//! let mut adc = vec![shm_types::CI16::default(); cfg.adc_frame_len()];
//! assert!(radar.frame(0, &mut adc));
//! let mut cam = LiveCamera::new("controlled-1", 1).unwrap();
//! let mut dets = Box::new(shm_types::CameraDetections::EMPTY);
//! assert!(cam.frame(0, &mut dets));
//! assert_eq!(dets.image_width, 640);
//! ```

use crate::camera::{CameraSynth, PinholeCamera, SynthDetection};
use crate::radar::{RadarSynth, RenderStats, Scatterer};
use crate::rng::{Stream, frame_rng};
use crate::scenario::{Scenario, ScenarioError, Sensor};
use crate::scene::Scene;
use crate::world::ObjectState;
use rcmot_radar::RadarConfig;
use shm_types::{CI16, CameraDetection, CameraDetections, FrameHeader};

pub use crate::scenario::DEFAULT_RADAR_CFG;

/// Errors of the live generators.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The scenario cannot be loaded.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The output buffer does not hold one ADC frame.
    #[error("ADC buffer has {found} samples, the radar config needs {expected}")]
    OutputLength {
        /// Samples needed.
        expected: usize,
        /// Samples given.
        found: usize,
    },
}

/// The seed a scenario file or preset names (what `rcmot sim` uses without `--seed`).
pub fn scenario_seed(scenario: &str) -> Result<u64, LiveError> {
    Ok(Scenario::load(scenario)?.seed)
}

/// Number of frames of `period_ns` inside `duration_s` (frames start at 0, `k · period`).
pub(crate) fn frames_in(duration_s: f64, period_ns: u64) -> u64 {
    if period_ns == 0 {
        return 0;
    }
    ((duration_s * 1e9) / period_ns as f64 + 1e-6)
        .floor()
        .max(0.0) as u64
}

pub(crate) fn scenario_time_s(t_ns: f64, duration_s: f64) -> f64 {
    (t_ns * 1e-9).rem_euclid(duration_s)
}

/// Radar generator with truth access (shared by [`LiveRadar`] and the recording writer).
#[derive(Debug)]
pub(crate) struct RadarGen {
    pub(crate) scene: Scene,
    synth: RadarSynth,
    pub(crate) states: Vec<ObjectState>,
    scatterers: Vec<Scatterer>,
    pub(crate) period_ns: u64,
    pub(crate) max_range_m: f64,
}

impl RadarGen {
    pub(crate) fn new(scenario: &Scenario, cfg: &RadarConfig, seed: u64) -> Self {
        let scene = Scene::new(scenario, seed);
        let mut synth = RadarSynth::new(
            cfg,
            scenario.radar.amplitude_counts_1m2_at_10m,
            scenario.noise.thermal_std_counts,
        );
        let max = scene.max_scatterers();
        synth.reserve(max);
        Self {
            states: Vec::with_capacity(scene.world.len()),
            scatterers: Vec::with_capacity(max),
            synth,
            period_ns: cfg.frame_period_ns(),
            max_range_m: cfg.max_range_m,
            scene,
        }
    }

    /// Scenario time of frame `index` (looped).
    pub(crate) fn time_s(&self, index: u64) -> f64 {
        scenario_time_s(
            index as f64 * self.period_ns as f64,
            self.scene.scenario.duration_s,
        )
    }

    /// Updates `states` for frame `index`; returns the scenario time and whether the radar is up.
    pub(crate) fn advance(&mut self, index: u64) -> (f64, bool) {
        let t = self.time_s(index);
        self.scene.world.states_at(t, &mut self.states);
        (t, !self.scene.scenario.in_outage(Sensor::Radar, t))
    }

    /// Renders frame `index` after [`RadarGen::advance`].
    pub(crate) fn render(
        &mut self,
        index: u64,
        t: f64,
        out: &mut [CI16],
    ) -> Result<RenderStats, LiveError> {
        let mut rng = frame_rng(self.scene.seed, Stream::Radar, index);
        self.scene
            .scatterers(t, &self.states, &mut rng, &mut self.scatterers);
        self.synth
            .render(&self.scatterers, &mut rng, out)
            .map_err(|e| match e {
                crate::radar::RenderError::OutputLength { expected, found } => {
                    LiveError::OutputLength { expected, found }
                }
            })
    }
}

/// Camera generator with truth access.
#[derive(Debug)]
pub(crate) struct CameraGen {
    pub(crate) scene: Scene,
    synth: CameraSynth,
    pub(crate) states: Vec<ObjectState>,
    pub(crate) detections: Vec<SynthDetection>,
    pub(crate) period_ns: u64,
    pub(crate) offset_ns: i64,
}

impl CameraGen {
    pub(crate) fn new(scenario: &Scenario, seed: u64) -> Self {
        let scene = Scene::new(scenario, seed);
        let period_ns = (1e9 / scenario.camera.rate_hz).round() as u64;
        Self {
            states: Vec::with_capacity(scene.world.len()),
            detections: Vec::with_capacity(scene.world.len() + 8),
            synth: CameraSynth::with_capacity(scene.world.len()),
            period_ns,
            offset_ns: (scenario.camera.time_offset_ms * 1e6).round() as i64,
            scene,
        }
    }

    /// Unlooped time of camera frame `index` (ns, may be negative for a negative offset).
    pub(crate) fn raw_time_ns(&self, index: u64) -> f64 {
        self.offset_ns as f64 + index as f64 * self.period_ns as f64
    }

    /// Generates the detections of frame `index` into `detections`; false during an outage.
    pub(crate) fn frame(&mut self, index: u64) -> bool {
        let t = scenario_time_s(self.raw_time_ns(index), self.scene.scenario.duration_s);
        self.detections.clear();
        if self.scene.scenario.in_outage(Sensor::Camera, t) {
            return false;
        }
        self.scene.world.states_at(t, &mut self.states);
        let cam = PinholeCamera::from_scenario(&self.scene.scenario, t);
        let mut rng = frame_rng(self.scene.seed, Stream::Camera, index);
        self.synth.frame(
            &cam,
            &self.scene.scenario.camera.detector,
            &self.states,
            &mut rng,
            &mut self.detections,
        );
        true
    }
}

/// Live radar ADC generator (truth-free API).
pub struct LiveRadar {
    inner: RadarGen,
    frame_len: usize,
    num_frames: u64,
    reported_len_error: bool,
}

impl std::fmt::Debug for LiveRadar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveRadar")
            .field("period_ns", &self.inner.period_ns)
            .field("num_frames", &self.num_frames)
            .finish_non_exhaustive()
    }
}

impl LiveRadar {
    /// A generator for `scenario` (preset name or TOML path) rendered with the pipeline's radar
    /// config `cfg` (the scenario's own `radar.cfg` is not used here) and `seed`.
    pub fn new(scenario: &str, cfg: &RadarConfig, seed: u64) -> Result<Self, LiveError> {
        let s = Scenario::load(scenario)?;
        let inner = RadarGen::new(&s, cfg, seed);
        Ok(Self {
            num_frames: frames_in(s.duration_s, inner.period_ns),
            frame_len: cfg.adc_frame_len(),
            reported_len_error: false,
            inner,
        })
    }

    /// Radar frame period (ns), from the radar config.
    pub fn period_ns(&self) -> u64 {
        self.inner.period_ns
    }

    /// Frames in one pass of the scenario (the generator loops after that).
    pub fn num_frames(&self) -> u64 {
        self.num_frames
    }

    /// `CI16` samples per frame.
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// Renders frame `index` into `out` (`(chirp, rx, sample)`, `frame_len()` samples).
    /// Returns `false` during a radar outage (publish nothing) and when `out` has the wrong
    /// length (logged once at error level; [`LiveRadar::try_frame`] returns it as an error).
    pub fn frame(&mut self, index: u64, out: &mut [CI16]) -> bool {
        match self.try_frame(index, out) {
            Ok(up) => up,
            Err(e) => {
                if !self.reported_len_error {
                    tracing::error!("LiveRadar: {e}");
                    self.reported_len_error = true;
                }
                false
            }
        }
    }

    /// As [`LiveRadar::frame`], with the buffer-length error returned.
    pub fn try_frame(&mut self, index: u64, out: &mut [CI16]) -> Result<bool, LiveError> {
        if out.len() != self.frame_len {
            return Err(LiveError::OutputLength {
                expected: self.frame_len,
                found: out.len(),
            });
        }
        let (t, up) = self.inner.advance(index);
        if !up {
            tracing::trace!(index, "radar outage");
            return Ok(false);
        }
        let stats = self.inner.render(index, t, out)?;
        tracing::trace!(
            index,
            scatterers = stats.scatterers,
            saturated = stats.saturated,
            "radar frame"
        );
        Ok(true)
    }
}

/// Live camera detection generator (truth-free API).
pub struct LiveCamera {
    inner: CameraGen,
}

impl std::fmt::Debug for LiveCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveCamera")
            .field("period_ns", &self.inner.period_ns)
            .field("offset_ns", &self.inner.offset_ns)
            .finish_non_exhaustive()
    }
}

impl LiveCamera {
    /// A generator for `scenario` (preset name or TOML path) with `seed`.
    pub fn new(scenario: &str, seed: u64) -> Result<Self, LiveError> {
        let s = Scenario::load(scenario)?;
        Ok(Self {
            inner: CameraGen::new(&s, seed),
        })
    }

    /// Camera frame period (ns).
    pub fn period_ns(&self) -> u64 {
        self.inner.period_ns
    }

    /// Time of camera frame 0 relative to radar frame 0 (ns): frame `j` is at
    /// `offset_ns() + j · period_ns()`.
    pub fn offset_ns(&self) -> i64 {
        self.inner.offset_ns
    }

    /// Image size `(width, height)` in pixels.
    pub fn image_size(&self) -> (u32, u32) {
        let c = &self.inner.scene.scenario.camera;
        (c.width_px, c.height_px)
    }

    /// Frames in one pass of the scenario.
    pub fn num_frames(&self) -> u64 {
        let d = self.inner.scene.scenario.duration_s;
        let off = self.inner.offset_ns as f64 * 1e-9;
        frames_in((d - off).max(0.0), self.inner.period_ns)
    }

    /// Fills `out` with the detections of camera frame `index`: image size, `count`, the boxes
    /// (ground point = bottom centre, features zero), `frame.seq = index` and
    /// `FLAG_SIMULATED`; timing fields are the caller's. Returns `false` during a camera outage
    /// (publish nothing; `out` is left empty).
    pub fn frame(&mut self, index: u64, out: &mut CameraDetections) -> bool {
        out.clear();
        let (w, h) = self.image_size();
        out.image_width = w;
        out.image_height = h;
        out.frame.seq = index;
        out.frame.flags |= FrameHeader::FLAG_SIMULATED;
        if !self.inner.frame(index) {
            tracing::trace!(index, "camera outage");
            return false;
        }
        for d in &self.inner.detections {
            out.push(CameraDetection::from_box(d.class, d.confidence, d.box_px));
        }
        tracing::trace!(index, count = out.count, "camera frame");
        true
    }
}
