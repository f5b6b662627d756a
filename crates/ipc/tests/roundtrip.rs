//! In-process round trips over real iceoryx2 services, each test in its own namespace; after the
//! nodes are dropped nothing with the namespace's prefix is left in /dev/shm (also when a test
//! panics: [`Cleanup`]). Also: `SlicePublisher::prefault` makes the data segment resident.

use std::os::unix::fs::MetadataExt;
use std::path::PathBuf;
use std::time::Duration;

use rcmot_ipc::{
    Inbox, InputPort, IpcNode, SlicePublisher, SliceSubscriber, TelemetryPublisher,
    TelemetrySubscriber, ValuePublisher, ValueSubscriber, file_prefix,
};
use shm_types::{
    AdcHeader, CI16, Calibration, FrameHeader, RadarDetections, ServiceSizing, Stage,
    service_names as names,
};

fn unique_ns(tag: &str) -> String {
    format!("ipct-{tag}-{}", std::process::id())
}

fn leftovers(ns: &str) -> Vec<std::path::PathBuf> {
    // SAFETY: every node of this test's namespace was dropped above.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(ns) };
    rcmot_ipc::namespace_leftovers(ns)
}

/// Removes the namespace's files when a test panics before its leftovers check (declare it
/// before the namespace's nodes: it drops after them).
struct Cleanup<'a>(&'a str);

impl Drop for Cleanup<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            for p in leftovers(self.0) {
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            }
        }
    }
}

#[test]
fn slice_value_and_wake_round_trip() {
    let ns = unique_ns("rt");
    let _cleanup = Cleanup(&ns);
    {
        let node = IpcNode::new("rt", &ns).expect("node");
        let publisher: SlicePublisher<CI16, AdcHeader> =
            SlicePublisher::open(&node, names::ADC, &ServiceSizing::ADC, 4096).expect("pub");
        let subscriber: SliceSubscriber<CI16, AdcHeader> =
            SliceSubscriber::open(&node, names::ADC, &ServiceSizing::ADC).expect("sub");
        let adc_inbox = Inbox::open(&node, &[names::ADC]).expect("inbox");

        // nothing yet: the wait times out empty
        let w = adc_inbox.wait(Duration::from_millis(10)).expect("wait");
        assert!(w.is_empty());
        assert!(subscriber.receive().expect("rx").is_none());

        for seq in 0..3u64 {
            let mut loan = publisher.loan(4096).expect("loan");
            let (h, p) = loan.parts_mut();
            *h = AdcHeader {
                num_chirps: 4,
                num_rx: 4,
                num_samples: 256,
                ..Default::default()
            };
            h.frame.seq = seq;
            for (i, v) in p.iter_mut().enumerate() {
                *v = CI16 {
                    re: i as i16,
                    im: seq as i16,
                };
            }
            loan.send().expect("send");
        }
        // over-long loans are refused, not panics
        assert!(publisher.loan(4097).is_err());

        let w = adc_inbox.wait(Duration::from_secs(2)).expect("wait");
        assert!(w.contains(names::ADC));
        // buffer 2, safe overflow: the oldest (seq 0) was overwritten
        let mut seen = Vec::new();
        while let Some(s) = subscriber.receive().expect("rx") {
            assert_eq!(s.payload().len(), 4096);
            assert_eq!(s.payload()[4095].re, 4095);
            assert_eq!(s.payload()[0].im as u64, s.header().frame.seq);
            seen.push(s.header().frame.seq);
        }
        assert_eq!(seen, vec![1, 2]);

        // values on the shared detections wake service
        let dets: ValuePublisher<RadarDetections> =
            ValuePublisher::open(&node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
                .expect("dets pub");
        let calib_pub: ValuePublisher<Calibration> =
            ValuePublisher::open(&node, names::CALIBRATION, &ServiceSizing::CALIBRATION)
                .expect("calib pub");
        // history: a late subscriber still gets the calibration
        let mut c = calib_pub.loan().expect("loan");
        assert_eq!(c.payload_mut().epoch, 0, "loans are zero-filled");
        c.payload_mut().epoch = 7;
        c.send().expect("send calib");

        let inbox =
            Inbox::open(&node, &[names::RADAR_DETECTIONS, names::CALIBRATION]).expect("inbox");
        assert!(Inbox::open(&node, &[names::ADC, names::CALIBRATION]).is_err());
        let dets_sub: ValueSubscriber<RadarDetections> =
            ValueSubscriber::open(&node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
                .expect("dets sub");
        let calib_sub: ValueSubscriber<Calibration> =
            ValueSubscriber::open(&node, names::CALIBRATION, &ServiceSizing::CALIBRATION)
                .expect("calib sub");
        calib_pub.update_connections();
        let got = calib_sub.receive().expect("rx").expect("history sample");
        assert_eq!(got.epoch, 7);

        let mut d = dets.loan().expect("loan");
        assert_eq!(d.payload_mut().count, 0);
        d.payload_mut().frame.seq = 11;
        d.payload_mut().count = 1;
        d.payload_mut().detections[0].x_m = 1.5;
        d.send().expect("send dets");
        let w = inbox.wait(Duration::from_secs(2)).expect("wait");
        assert!(w.contains(names::RADAR_DETECTIONS));
        assert!(!w.contains(names::CAMERA_DETECTIONS));
        let r = dets_sub.receive().expect("rx").expect("dets");
        assert_eq!((r.frame.seq, r.count, r.detections[0].x_m), (11, 1, 1.5));
    }
    assert_eq!(leftovers(&ns), Vec::<std::path::PathBuf>::new());
}

#[test]
fn telemetry_round_trip() {
    let ns = unique_ns("tel");
    let _cleanup = Cleanup(&ns);
    {
        let node = IpcNode::new("tel_proc", &ns).expect("node");
        let sup = TelemetrySubscriber::open(&node).expect("sub");
        let mut tp = TelemetryPublisher::open(&node, 0).expect("pub");
        let id = tp.latency.register("proc").expect("reg");
        for i in 0..100 {
            tp.latency.record(id, 1_000 + i);
        }
        tp.counters.received = 98;
        tp.counters.dropped_overflow = 1;
        // Per-input bookkeeping lands in the same counters and histograms: 2 frames received,
        // 1 lost between them, one hop of 250 ns recorded.
        let mut adc_in =
            InputPort::register(&mut tp.latency, "hop.adc", Stage::RadarIngest).expect("reg");
        let mut frame = FrameHeader::default();
        frame.stamp(Stage::RadarIngest, 1_000);
        adc_in.on_receive(&mut tp, &frame, 1_250);
        frame.seq = 2;
        frame.stage_publish_ns = Default::default();
        adc_in.on_receive(&mut tp, &frame, 2_000);
        assert_eq!(tp.due_in_ns(0), u64::MAX);
        tp.publish(shm_types::monotonic_ns(), rcmot_ipc::telemetry::FLAG_FINAL)
            .expect("publish");
        let w = sup.inbox().wait(Duration::from_secs(2)).expect("wait");
        assert!(w.contains(names::TELEMETRY));
        let r = sup.receive().expect("rx").expect("report");
        assert_eq!(r.process, "tel_proc");
        assert_eq!(r.pid, std::process::id());
        assert_eq!(r.counters.received, 100);
        assert_eq!(r.counters.dropped_overflow, 2);
        assert!(r.is_final());
        assert_eq!(r.histogram("proc").map(|h| h.len()), Some(100));
        let hop = r.histogram("hop.adc").expect("hop.adc histogram");
        assert_eq!((hop.len(), hop.max()), (1, 250));
        // histograms are per interval: reset after a send
        assert_eq!(tp.latency.get(id).map(|h| h.len()), Some(0));
    }
    assert_eq!(leftovers(&ns), Vec::<std::path::PathBuf>::new());
}

/// Elements per sample of the prefault test: 1 Mi `CI16` = 4 MiB, several samples per segment.
const PREFAULT_LEN: usize = 1 << 20;

/// The namespace's largest file in /dev/shm (a publisher's data segment) and its size.
fn data_segment(ns: &str) -> (PathBuf, u64) {
    let prefix = file_prefix(ns);
    std::fs::read_dir("/dev/shm")
        .expect("read /dev/shm")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter_map(|e| {
            let m = e.metadata().ok()?;
            m.is_file().then(|| (e.path(), m.size()))
        })
        .max_by_key(|&(_, size)| size)
        .expect("a data segment of the namespace in /dev/shm")
}

/// Bytes of `path` backed by allocated blocks.
fn allocated(path: &PathBuf) -> u64 {
    std::fs::metadata(path).expect("segment metadata").blocks() * 512
}

#[test]
fn prefault_makes_the_data_segment_resident() {
    let ns = unique_ns("prefault");
    let _cleanup = Cleanup(&ns);
    {
        let node = IpcNode::new("prefault", &ns).expect("node");
        let publisher: SlicePublisher<CI16, AdcHeader> =
            SlicePublisher::open(&node, names::ADC, &ServiceSizing::ADC, PREFAULT_LEN)
                .expect("publisher");
        let (path, size) = data_segment(&ns);
        let sample_bytes = (PREFAULT_LEN * size_of::<CI16>()) as u64;
        assert!(
            size >= 2 * sample_bytes,
            "{}: {size} bytes, expected several {sample_bytes}-byte samples",
            path.display()
        );
        // Precondition, or the test would prove nothing: a fresh segment is not resident.
        let before = allocated(&path);
        assert!(
            before < size / 2,
            "{}: {before} of {size} bytes allocated before prefault",
            path.display()
        );

        let bytes = publisher.prefault().expect("prefault") as u64;
        let after = allocated(&path);
        assert!(
            bytes >= sample_bytes,
            "prefault reported {bytes} bytes, less than one sample"
        );
        // The whole mapping (MADV_POPULATE_WRITE: `bytes` covers the segment), or on a kernel
        // without it the one sample slot it touched: at least 95 % of that is allocated now.
        let expected = bytes.min(size);
        assert!(
            after * 100 >= expected * 95,
            "{}: {after} of {size} bytes allocated after prefault (reported {bytes})",
            path.display()
        );

        // A second call is harmless: same report, nothing released.
        let again = publisher.prefault().expect("second prefault") as u64;
        assert_eq!(again, bytes);
        assert!(allocated(&path) >= after);

        // The publisher still delivers, through more samples than one slot.
        let subscriber: SliceSubscriber<CI16, AdcHeader> =
            SliceSubscriber::open(&node, names::ADC, &ServiceSizing::ADC).expect("subscriber");
        let data = vec![CI16 { re: 3, im: -4 }; PREFAULT_LEN];
        for seq in 0..4 {
            let mut header = AdcHeader::default();
            header.frame.seq = seq;
            publisher.publish_copy(&header, &data).expect("publish");
            let sample = subscriber.receive().expect("receive").expect("a sample");
            assert_eq!(sample.header().frame.seq, seq);
            assert_eq!(sample.payload().len(), PREFAULT_LEN);
            assert_eq!(sample.payload()[PREFAULT_LEN - 1], CI16 { re: 3, im: -4 });
        }
    }
    assert_eq!(leftovers(&ns), Vec::<std::path::PathBuf>::new());
}
