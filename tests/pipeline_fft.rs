//! Real processes over real iceoryx2: `rcmot-radar-ingest` (file source on a capture written
//! here with `rcmot_radar::dca1000`) → `rcmot-radar-fft` → this test's RAD subscriber. Every RAD
//! frame must equal `RadFft` run in-process on the same capture frame (≤ 1e-6 relative), the
//! headers must carry the frame identity and stage stamps, the FFT's final telemetry must show
//! no drops, and after shutdown nothing of the test's namespace is left in /dev/shm.
//!
//! Needs the process binaries: `cargo build --workspace --bins` first (see tests/common).

use std::path::Path;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rcmot_ipc::{Inbox, IpcNode, SliceSubscriber, TelemetryReport, TelemetrySubscriber};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReader, BinWriter, FrameRead};
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::{
    C32, CI16, FrameHeader, RadCubeHeader, ServiceSizing, Stage, service_names as names,
};

mod common;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

/// 64 samples, 16 loops, TX0/TX1/TX2, 4 RX, one frame per 100 ms (slow enough for a debug-build
/// FFT on a busy machine, so no frame is dropped).
const CFG: &str = "channelCfg 15 7 0\nadcCfg 2 1\n\
    profileCfg 0 77 7 6 35 0 0 60 1 64 10000 0 0 30\n\
    chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nchirpCfg 2 2 0 0 0 0 0 2\n\
    frameCfg 0 2 16 0 100 1 0\n";
const FFT_TOML: &str = "azimuth_bins = 64\n";
const FRAMES: u64 = 6;

fn write_capture(dir: &Path, cfg: &RadarConfig) -> Vec<Vec<CI16>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut w = BinWriter::create(dir.join("adc.bin"), cfg.adc_frame_len()).expect("bin writer");
    let mut frames = Vec::new();
    for _ in 0..FRAMES {
        let f: Vec<CI16> = (0..cfg.adc_frame_len())
            .map(|_| CI16 {
                re: rng.random_range(-2000..2000),
                im: rng.random_range(-2000..2000),
            })
            .collect();
        w.write_frame(&f).expect("write frame");
        frames.push(f);
    }
    w.finish().expect("finish capture");
    // read back through the reader the ingest uses: the capture round-trips
    let mut r = BinReader::open(dir.join("adc.bin"), cfg.adc_frame_bytes).expect("reader");
    let mut buf = vec![CI16::default(); cfg.adc_frame_len()];
    for f in &frames {
        assert!(matches!(
            r.read_frame(&mut buf).expect("read"),
            FrameRead::Complete { .. }
        ));
        assert_eq!(&buf, f);
    }
    frames
}

fn final_report(tel: &TelemetrySubscriber, process: &str) -> Option<TelemetryReport> {
    let mut last = None;
    while let Ok(Some(r)) = tel.receive() {
        if r.process == process && r.is_final() {
            last = Some(r);
        }
    }
    last
}

#[test]
fn ingest_and_fft_processes_match_the_in_process_fft() {
    let ns = namespace("pipefft");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("radar.cfg"), CFG).expect("cfg");
    std::fs::write(dir.path().join("fft.toml"), FFT_TOML).expect("fft toml");
    let cfg = RadarConfig::parse(CFG, "radar.cfg").expect("cfg parses");
    let frames = write_capture(dir.path(), &cfg);
    let opts: FftOptions = toml::from_str(FFT_TOML).expect("fft options");
    let mut reference = RadFft::new(&cfg, opts).expect("fft");
    let template = reference.header_template();
    let cfg_path = dir.path().join("radar.cfg");
    let cfg_arg = cfg_path.to_str().expect("utf-8 path");
    let fft_path = dir.path().join("fft.toml");
    let adc_path = dir.path().join("adc.bin");

    {
        let node = IpcNode::new("pipeline_fft_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let rad: SliceSubscriber<C32, RadCubeHeader> =
            SliceSubscriber::open(&node, names::RAD, &ServiceSizing::RAD).expect("rad sub");
        let inbox = Inbox::open(&node, &[names::RAD]).expect("inbox");

        let mut fft = Proc::spawn(
            "rcmot-radar-fft",
            &ns,
            &[
                "--cfg",
                cfg_arg,
                "--fft-config",
                fft_path.to_str().expect("utf-8"),
                "--telemetry-ms",
                "50",
            ],
        );
        // Ready = its first telemetry sample, sent after it subscribed to the ADC service.
        wait_until(Duration::from_secs(60), "radar_fft telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            std::iter::from_fn(|| tel.receive().ok().flatten()).find(|r| r.process == "radar_fft")
        });
        let mut ingest = Proc::spawn(
            "rcmot-radar-ingest",
            &ns,
            &[
                "--source",
                "file",
                "--cfg",
                cfg_arg,
                "--adc",
                adc_path.to_str().expect("utf-8"),
                "--pace",
                "realtime",
                "--max-frames",
                &FRAMES.to_string(),
            ],
        );

        let mut expected = vec![C32::default(); reference.output_len()];
        let mut seen = Vec::new();
        wait_until(Duration::from_secs(120), "RAD frames", || {
            let _ = inbox.wait(Duration::from_millis(100));
            while let Some(s) = rad.receive().expect("receive") {
                let h = *s.header();
                let seq = h.frame.seq;
                assert!(seq < FRAMES, "unexpected seq {seq}");
                assert_eq!(
                    (h.range_bins, h.azimuth_bins, h.doppler_bins),
                    (
                        template.range_bins,
                        template.azimuth_bins,
                        template.doppler_bins
                    )
                );
                assert_eq!(h.range_resolution_m, template.range_resolution_m);
                assert_eq!(
                    h.frame.flags & FrameHeader::FLAG_REPLAYED,
                    FrameHeader::FLAG_REPLAYED
                );
                let ingest_t = h.frame.stamp_of(Stage::RadarIngest).expect("ingest stamp");
                let fft_t = h.frame.stamp_of(Stage::RadarFft).expect("fft stamp");
                assert!(h.frame.t_capture_ns <= ingest_t && ingest_t <= fft_t);
                reference
                    .process_into(&frames[seq as usize], &mut expected)
                    .expect("reference fft");
                let got = s.payload();
                assert_eq!(got.len(), expected.len());
                let scale = expected
                    .iter()
                    .map(|c| c.norm_sqr())
                    .fold(0.0f32, f32::max)
                    .sqrt();
                assert!(scale > 0.0);
                let worst = got
                    .iter()
                    .zip(&expected)
                    .map(|(a, b)| ((a.re - b.re).powi(2) + (a.im - b.im).powi(2)).sqrt())
                    .fold(0.0f32, f32::max);
                assert!(
                    worst <= 1e-6 * scale,
                    "frame {seq}: max error {worst} vs scale {scale}"
                );
                seen.push(seq);
            }
            (seen.len() as u64 >= FRAMES).then_some(())
        });
        assert_eq!(
            seen,
            (0..FRAMES).collect::<Vec<_>>(),
            "every frame once, in order"
        );

        // ingest exits by itself after --max-frames; the FFT on SIGINT
        assert!(
            ingest.wait(Duration::from_secs(30)).success(),
            "ingest exit status"
        );
        assert!(
            fft.interrupt_and_wait(Duration::from_secs(30)).success(),
            "fft exit status"
        );
        let report = wait_until(Duration::from_secs(5), "final fft telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            final_report(&tel, "radar_fft")
        });
        let c = report.counters;
        assert_eq!((c.received, c.processed), (FRAMES, FRAMES), "{c:?}");
        assert_eq!((c.dropped_overflow, c.errors), (0, 0), "{c:?}");
    }
    assert_no_leftovers(&ns);
}
