//! The per-frame hot path allocates nothing *through the node runtime*: the real stage adapters
//! of three processes (`radar_fft`'s `FftStage`, `radar_detect`'s `DetectStage`, `track`'s
//! `TrackStage`), each driven by its own `StageRunner::step` over real iceoryx2 services in one
//! test process (what each process's `main` runs), fed ADC frames and empty camera frames by
//! test publishers. After warm-up a counting global allocator sees no allocation over N frames:
//! the runner's waiting, input bookkeeping (`SliceInput`/`ValueInput`), loan → stamp → send,
//! histogram records and deadline handling included. `tests/hot_path_alloc.rs` proves the same
//! for the stage structs called directly.
//!
//! Known upstream exception, pinned exactly so that anything else fails the test: iceoryx2 0.10
//! allocates one 48-byte `Rc` per *loaned sample* (see `tests/hot_path_alloc.rs`), i.e. 8 per
//! frame here (ADC and camera detections by the test, RAD and RA power map by the FFT,
//! detections, 3 track lists).
//!
//! Telemetry is off (`--telemetry-ms 0`: only the final sample at exit), as its encoding runs
//! every 500 ms off the frame path and may allocate.

use rcmot_ipc::runtime::{StageArgs, StageRunner};
use rcmot_ipc::{CommonArgs, SlicePublisher, ValuePublisher, ValueSubscriber};
use rcmot_radar::RadarConfig;
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_detect::node::DetectStage;
use rcmot_radar_fft::FftOptions;
use rcmot_radar_fft::node::{FftStage, FftStageConfig};
use rcmot_track::stage::{TrackStage, TrackStageConfig};
use shm_types::{
    AdcHeader, CI16, CameraDetections, ServiceSizing, Stage, TrackerKind, Tracks, monotonic_ns,
    service_names as names,
};

mod alloc_counter;
mod common;

use alloc_counter::ICEORYX2_LOAN_RC_BYTES;

/// Samples loaned per frame: ADC, camera detections, RAD, RA power, radar detections,
/// radar/camera/fusion tracks.
const LOANS_PER_FRAME: u64 = 8;

/// The small profile of `tests/hot_path_alloc.rs` (64 samples, 16 loops, 3 TX, 4 RX).
const SMALL_CFG: &str = "channelCfg 15 7 0\nadcCfg 2 1\n\
    profileCfg 0 77 7 6 35 0 0 60 1 64 10000 0 0 30\n\
    chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nchirpCfg 2 2 0 0 0 0 0 2\n\
    frameCfg 0 2 16 0 33.333 1 0\n";

/// Steps of a runner tried per frame before the test gives up (each waits at most 100 ms).
const MAX_STEPS: usize = 50;

/// The test side: what `radar_ingest` and `camera_detect` would publish.
struct Feed {
    adc: SlicePublisher<CI16, AdcHeader>,
    camera: ValuePublisher<CameraDetections>,
    adc_hdr: AdcHeader,
}

impl Feed {
    /// Frame `seq`: a moving point target in the ADC (a phase ramp along each chirp and from
    /// chirp to chirp) and an empty camera frame of the same capture time.
    fn frame(&self, seq: u64) {
        let t = monotonic_ns();
        let n = self.adc_hdr.len();
        let mut loan = self.adc.loan(n).expect("adc loan");
        let (h, p) = loan.parts_mut();
        *h = self.adc_hdr;
        h.frame.seq = seq;
        h.frame.t_capture_ns = t;
        let ns = self.adc_hdr.num_samples as usize;
        for (i, v) in p.iter_mut().enumerate() {
            let k = (i % ns) as f32;
            let chirp_rx = (i / ns) as f32;
            let ph = 2.0 * std::f32::consts::PI * (10.0 * k / ns as f32 + 0.05 * chirp_rx);
            *v = CI16 {
                re: (1000.0 * ph.cos()) as i16,
                im: (1000.0 * ph.sin()) as i16,
            };
        }
        h.frame.stamp(Stage::RadarIngest, monotonic_ns());
        loan.send().expect("adc send");

        let mut cam = self.camera.loan().expect("camera loan");
        let d = cam.payload_mut();
        d.clear();
        d.image_width = 640;
        d.image_height = 480;
        d.frame.seq = seq;
        d.frame.t_capture_ns = t;
        d.frame.stamp(Stage::CameraDetect, monotonic_ns());
        cam.send().expect("camera send");
    }
}

/// Steps `runner` until its `processed` counter reached `target`.
fn step_until<S: rcmot_ipc::runtime::Stage>(runner: &mut StageRunner<S>, target: u64) {
    for _ in 0..MAX_STEPS {
        if runner.context().telemetry.counters.processed >= target {
            return;
        }
        assert!(runner.step().expect("step"), "{} ended", S::ID.name());
    }
    panic!(
        "{} processed {} of {target} frames",
        S::ID.name(),
        runner.context().telemetry.counters.processed
    );
}

#[test]
fn stage_runners_frame_path_allocates_nothing() {
    let ns = common::namespace("runner-alloc");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    {
        let common = CommonArgs {
            namespace: Some(ns.clone()),
            telemetry_ms: 0,
            ..CommonArgs::default()
        };
        let args = StageArgs::default();
        let radar = RadarConfig::parse(SMALL_CFG, "small.cfg").expect("cfg");
        let fft_cfg = FftStageConfig {
            radar: radar.clone(),
            options: FftOptions {
                azimuth_bins: 64,
                ..FftOptions::default()
            },
        };
        // Consumers first, so every publish of a producer is delivered.
        let mut track =
            StageRunner::<TrackStage>::start(TrackStageConfig::default(), &common, &args)
                .expect("track");
        let mut detect =
            StageRunner::<DetectStage>::start(DetectorConfig::default(), &common, &args)
                .expect("detect");
        let mut fft = StageRunner::<FftStage>::start(fft_cfg, &common, &args).expect("fft");
        let node = rcmot_ipc::IpcNode::new("feed", &ns).expect("node");
        let feed = Feed {
            adc: SlicePublisher::open(
                &node,
                names::ADC,
                &ServiceSizing::ADC,
                radar.adc_frame_len(),
            )
            .expect("adc pub"),
            camera: ValuePublisher::open(
                &node,
                names::CAMERA_DETECTIONS,
                &ServiceSizing::DETECTIONS,
            )
            .expect("camera pub"),
            adc_hdr: AdcHeader {
                num_chirps: radar.chirps_per_frame as u32,
                num_rx: radar.num_rx() as u32,
                num_samples: radar.num_samples as u32,
                ..Default::default()
            },
        };
        let fusion: ValueSubscriber<Tracks> =
            ValueSubscriber::open(&node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
                .expect("tracks sub");
        let mut fusion_lists = 0u64;
        let mut fusion_tracks = 0u64;
        let mut run = |seq: u64, lists: &mut u64, tracks: &mut u64| {
            feed.frame(seq);
            step_until(&mut fft, seq + 1);
            step_until(&mut detect, seq + 1);
            // radar + camera frame
            step_until(&mut track, 2 * (seq + 1));
            while let Some(t) = fusion.receive().expect("rx") {
                assert_eq!(t.tracker, TrackerKind::Fusion as u32);
                *lists += 1;
                *tracks += t.count as u64;
            }
        };
        const WARM: u64 = 30;
        const N: u64 = 100;
        for seq in 0..WARM {
            run(seq, &mut fusion_lists, &mut fusion_tracks);
        }
        let lists_before = fusion_lists;
        let counted = alloc_counter::count(|| {
            for seq in WARM..WARM + N {
                run(seq, &mut fusion_lists, &mut fusion_tracks);
            }
        });
        let (allocs, bytes, rcs) = (counted.allocs, counted.bytes, counted.loan_rcs);
        // One tracking step (three lists) per radar frame, each paired with its camera frame.
        assert_eq!(fusion_lists - lists_before, N, "one fused list per frame");
        let tc = track.context().telemetry.counters;
        assert_eq!(tc.received, 2 * (WARM + N));
        assert_eq!(tc.dropped_overflow + tc.dropped_late + tc.errors, 0);
        assert!(fusion_tracks > 0, "the target must become a fusion track");
        assert_eq!(
            (allocs, bytes),
            (0, 0),
            "{allocs} allocations ({bytes} bytes) in {N} frames through the stage runners"
        );
        assert_eq!(
            rcs,
            LOANS_PER_FRAME * N,
            "expected exactly one {ICEORYX2_LOAN_RC_BYTES}-byte iceoryx2 Rc per loan"
        );
        fft.finish();
        detect.finish();
        track.finish();
    }
    common::assert_no_leftovers(&ns);
}
