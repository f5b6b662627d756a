//! The per-frame hot path allocates nothing: in one process, over real iceoryx2 services,
//! ADC loan → publish → receive → `RadFft::process` into the loaned RAD sample → publish →
//! receive → `RadarDetector::detect` into the loaned detections → publish → receive →
//! `TrackNode` update → three track publishes, with the wake inboxes, per-input bookkeeping
//! (`InputPort`: counters, sequence gaps, hop histograms) and latency histograms the processes use. After warm-up a counting global allocator sees no
//! allocation from rcmot code over N frames.
//!
//! Known upstream exception, pinned exactly so that anything else fails the test: iceoryx2 0.10
//! allocates one 48-byte `Rc` per *loaned sample* (`ChunkMutSharedState::new` in
//! `Publisher::loan*`, single-threaded service policy), i.e. 6 per frame here (ADC, RAD,
//! detections, 3 track lists). Receiving allocates nothing.
//!
//! Telemetry encoding (every 500 ms, off the frame path) is excluded on purpose; it may allocate.

use std::time::Duration;

use rcmot_ipc::{
    Inbox, InputPort, IpcNode, LatencySet, SlicePublisher, SliceSubscriber, StageCounters,
    ValuePublisher, ValueSubscriber,
};
use rcmot_radar::RadarConfig;
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_track::{TrackConfig, TrackNode};
use shm_types::{
    AdcHeader, C32, CI16, RadCubeHeader, RadarDetections, ServiceSizing, Stage, TrackerKind,
    Tracks, monotonic_ns, service_names as names,
};

mod alloc_counter;
mod common;

use alloc_counter::ICEORYX2_LOAN_RC_BYTES;

/// Samples loaned per frame: ADC, RAD, radar detections, radar/camera/fusion tracks.
const LOANS_PER_FRAME: u64 = 6;

/// A small profile (64 samples, 16 loops, 3 TX, 4 RX) so the debug-build test is quick; the
/// code path is the one of the default profile.
const SMALL_CFG: &str = "channelCfg 15 7 0\nadcCfg 2 1\n\
    profileCfg 0 77 7 6 35 0 0 60 1 64 10000 0 0 30\n\
    chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nchirpCfg 2 2 0 0 0 0 0 2\n\
    frameCfg 0 2 16 0 33.333 1 0\n";

struct Pipeline {
    adc_pub: SlicePublisher<CI16, AdcHeader>,
    adc_sub: SliceSubscriber<CI16, AdcHeader>,
    adc_inbox: Inbox,
    rad_pub: SlicePublisher<C32, RadCubeHeader>,
    rad_sub: SliceSubscriber<C32, RadCubeHeader>,
    rad_inbox: Inbox,
    det_pub: ValuePublisher<RadarDetections>,
    det_sub: ValueSubscriber<RadarDetections>,
    det_inbox: Inbox,
    tracks_pub: [ValuePublisher<Tracks>; 3],
    fft: RadFft,
    detector: RadarDetector,
    tracker: TrackNode,
    out: Box<[Tracks; 3]>,
    lat: LatencySet,
    e2e_id: rcmot_ipc::LatencyId,
    /// Per-input bookkeeping as the process mains do it: ADC (fft), RAD (detect), detections
    /// (track).
    inputs: [InputPort; 3],
    counters: StageCounters,
    adc_hdr: AdcHeader,
    fusion_tracks: u64,
}

const WAIT: Duration = Duration::from_secs(2);

impl Pipeline {
    /// One frame through every stage; panics (test failure) if a stage does not deliver.
    fn frame(&mut self, seq: u64) {
        // ingest: write a target straight into the loan: a phase ramp along each chirp (range)
        // and from chirp to chirp (Doppler: a static reflector would be clutter to the tracker)
        let n = self.adc_hdr.len();
        let mut loan = self.adc_pub.loan(n).expect("adc loan");
        let (h, p) = loan.parts_mut();
        *h = self.adc_hdr;
        h.frame.seq = seq;
        h.frame.t_capture_ns = monotonic_ns();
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

        // fft
        assert!(
            self.adc_inbox
                .wait(WAIT)
                .expect("wait adc")
                .contains(names::ADC)
        );
        let adc = self.adc_sub.receive().expect("rx").expect("adc sample");
        let frame = adc.header().frame;
        self.inputs[0].record(&mut self.counters, &mut self.lat, &frame, monotonic_ns());
        let mut rad = self.rad_pub.loan(self.fft.output_len()).expect("rad loan");
        self.fft
            .process(adc.payload(), rad.payload_uninit_mut())
            .expect("fft");
        drop(adc);
        let h = rad.header_mut();
        *h = self.fft.header_template();
        h.frame = frame;
        h.frame.stamp(Stage::RadarFft, monotonic_ns());
        rad.send().expect("rad send");

        // detect
        assert!(
            self.rad_inbox
                .wait(WAIT)
                .expect("wait rad")
                .contains(names::RAD)
        );
        let cube = self.rad_sub.receive().expect("rx").expect("rad sample");
        let ch = *cube.header();
        self.inputs[1].record(&mut self.counters, &mut self.lat, &ch.frame, monotonic_ns());
        let mut dets = self.det_pub.loan().expect("det loan");
        self.detector
            .detect(&ch, cube.payload(), dets.payload_mut())
            .expect("detect");
        drop(cube);
        dets.payload_mut()
            .frame
            .stamp(Stage::RadarDetect, monotonic_ns());
        dets.send().expect("det send");

        // track
        let woken = self.det_inbox.wait(WAIT).expect("wait dets");
        assert!(woken.contains(names::RADAR_DETECTIONS));
        let d = self.det_sub.receive().expect("rx").expect("dets sample");
        let t_rx = monotonic_ns();
        self.inputs[2].record(&mut self.counters, &mut self.lat, &d.frame, t_rx);
        self.tracker.on_radar(&d, t_rx);
        drop(d);
        // no camera in this test: let the camera time out so radar frames are processed at once
        let now = t_rx + 10_000_000_000;
        while self.tracker.poll(now, &mut self.out) {
            let t_pub = monotonic_ns();
            for kind in TrackerKind::ALL {
                let k = kind as usize;
                self.out[k].frame.stamp(Stage::Track, t_pub);
                self.tracks_pub[k]
                    .publish_copy(&self.out[k])
                    .expect("tracks send");
            }
            let e2e = self.out[TrackerKind::Fusion as usize].frame.age_ns(t_pub);
            self.fusion_tracks += self.out[TrackerKind::Fusion as usize].count as u64;
            self.lat.record(self.e2e_id, e2e);
        }
    }
}

fn setup(node: &IpcNode) -> Pipeline {
    let cfg = RadarConfig::parse(SMALL_CFG, "small.cfg").expect("cfg");
    let fft = RadFft::new(
        &cfg,
        FftOptions {
            azimuth_bins: 64,
            ..FftOptions::default()
        },
    )
    .expect("fft");
    let detector =
        RadarDetector::new(DetectorConfig::default(), &fft.header_template()).expect("detector");
    let adc_hdr = AdcHeader {
        num_chirps: cfg.chirps_per_frame as u32,
        num_rx: cfg.num_rx() as u32,
        num_samples: cfg.num_samples as u32,
        ..Default::default()
    };
    assert_eq!(adc_hdr.len(), fft.input_len());
    let mut lat = LatencySet::new();
    let id = lat.register("e2e.radar").expect("reg");
    let inputs = [
        InputPort::register(&mut lat, "hop.adc", Stage::RadarIngest).expect("reg"),
        InputPort::register(&mut lat, "hop.rad", Stage::RadarFft).expect("reg"),
        InputPort::register(&mut lat, "hop.radar", Stage::RadarDetect).expect("reg"),
    ];
    Pipeline {
        adc_pub: SlicePublisher::open(node, names::ADC, &ServiceSizing::ADC, fft.input_len())
            .expect("adc pub"),
        adc_sub: SliceSubscriber::open(node, names::ADC, &ServiceSizing::ADC).expect("adc sub"),
        adc_inbox: Inbox::open(node, &[names::ADC]).expect("inbox"),
        rad_pub: SlicePublisher::open(node, names::RAD, &ServiceSizing::RAD, fft.output_len())
            .expect("rad pub"),
        rad_sub: SliceSubscriber::open(node, names::RAD, &ServiceSizing::RAD).expect("rad sub"),
        rad_inbox: Inbox::open(node, &[names::RAD]).expect("inbox"),
        det_pub: ValuePublisher::open(node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
            .expect("det pub"),
        det_sub: ValueSubscriber::open(node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
            .expect("det sub"),
        det_inbox: Inbox::open(
            node,
            &[
                names::RADAR_DETECTIONS,
                names::CAMERA_DETECTIONS,
                names::CALIBRATION,
            ],
        )
        .expect("inbox"),
        tracks_pub: [
            ValuePublisher::open(node, names::TRACKS_RADAR, &ServiceSizing::TRACKS).expect("t"),
            ValuePublisher::open(node, names::TRACKS_CAMERA, &ServiceSizing::TRACKS).expect("t"),
            ValuePublisher::open(node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).expect("t"),
        ],
        fft,
        detector,
        tracker: TrackNode::new(TrackConfig::default()).expect("tracker"),
        out: Box::new([Tracks::EMPTY; 3]),
        lat,
        e2e_id: id,
        inputs,
        counters: StageCounters::default(),
        adc_hdr,
        fusion_tracks: 0,
    }
}

#[test]
fn ipc_pipeline_frame_path_allocates_nothing() {
    let ns = common::namespace("alloc");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    {
        let node = IpcNode::new("alloc_test", &ns).expect("node");
        // a subscriber on every track service, so the publishes really deliver
        let tracks_sub: ValueSubscriber<Tracks> =
            ValueSubscriber::open(&node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
                .expect("tracks sub");
        let mut p = setup(&node);
        for seq in 0..30 {
            p.frame(seq);
            while tracks_sub.receive().expect("rx").is_some() {}
        }
        const N: u64 = 100;
        let counted = alloc_counter::count(|| {
            for seq in 30..30 + N {
                p.frame(seq);
                while let Some(t) = tracks_sub.receive().expect("rx") {
                    assert_eq!(t.tracker, TrackerKind::Fusion as u32);
                }
            }
        });
        let (allocs, bytes) = (counted.allocs, counted.bytes);
        // three inputs per frame, no gaps, a hop recorded on each
        assert_eq!(p.counters.received, 3 * (30 + N));
        assert_eq!(p.counters.dropped_overflow, 0);
        assert_eq!(p.inputs[2].seq().last(), Some(29 + N));
        for input in &p.inputs {
            assert_eq!(p.lat.get(input.hop()).expect("hop").len(), 30 + N);
        }
        assert!(p.fusion_tracks > 0, "the target must become a fusion track");
        assert_eq!(
            (allocs, bytes),
            (0, 0),
            "{allocs} allocations ({bytes} bytes) in {N} frames on the hot path"
        );
        let rcs = counted.loan_rcs;
        assert_eq!(
            rcs,
            LOANS_PER_FRAME * N,
            "expected exactly one {ICEORYX2_LOAN_RC_BYTES}-byte iceoryx2 Rc per loan"
        );
    }
    common::assert_no_leftovers(&ns);
}
