//! In-process round trips over real iceoryx2 services, each test in its own namespace; after the
//! nodes are dropped nothing with the namespace's prefix is left in /dev/shm.

use std::time::Duration;

use rcmot_ipc::{
    Inbox, IpcNode, SlicePublisher, SliceSubscriber, TelemetryPublisher, TelemetrySubscriber,
    ValuePublisher, ValueSubscriber,
};
use shm_types::{
    AdcHeader, CI16, Calibration, RadarDetections, ServiceSizing, service_names as names,
};

fn unique_ns(tag: &str) -> String {
    format!("ipct-{tag}-{}", std::process::id())
}

fn leftovers(ns: &str) -> Vec<std::path::PathBuf> {
    // SAFETY: every node of this test's namespace was dropped above.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(ns) };
    rcmot_ipc::namespace_leftovers(ns)
}

#[test]
fn slice_value_and_wake_round_trip() {
    let ns = unique_ns("rt");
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
    {
        let node = IpcNode::new("tel_proc", &ns).expect("node");
        let sup = TelemetrySubscriber::open(&node).expect("sub");
        let mut tp = TelemetryPublisher::open(&node, 0).expect("pub");
        let id = tp.latency.register("proc").expect("reg");
        for i in 0..100 {
            tp.latency.record(id, 1_000 + i);
        }
        tp.counters.received = 100;
        tp.counters.dropped_overflow = 2;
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
        // histograms are per interval: reset after a send
        assert_eq!(tp.latency.get(id).map(|h| h.len()), Some(0));
    }
    assert_eq!(leftovers(&ns), Vec::<std::path::PathBuf>::new());
}
