//! Service sizing overrides (`RCMOT_SERVICE_SIZING`, a pipeline's `[services.*]`) take effect:
//! a subscriber queue sized by an override holds that many samples, and a node opening the
//! service without the override fails loudly instead of silently using other limits.

use rcmot_ipc::{IpcNode, SizingOverrides, SlicePublisher, SliceSubscriber};
use shm_types::{AdcHeader, CI16, ServiceSizing, service_names as names};

fn unique_ns(tag: &str) -> String {
    format!("ipcsz-{tag}-{}", std::process::id())
}

fn leftovers(ns: &str) -> Vec<std::path::PathBuf> {
    // SAFETY: every node of this test's namespace was dropped before.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(ns) };
    rcmot_ipc::namespace_leftovers(ns)
}

/// Publishes `n` frames without receiving, then counts what the subscriber's queue kept.
fn queued_after_burst(node: &IpcNode, n: u64) -> (usize, Vec<u64>) {
    let publisher: SlicePublisher<CI16, AdcHeader> =
        SlicePublisher::open(node, names::ADC, &ServiceSizing::ADC, 64).expect("pub");
    let subscriber: SliceSubscriber<CI16, AdcHeader> =
        SliceSubscriber::open(node, names::ADC, &ServiceSizing::ADC).expect("sub");
    for seq in 0..n {
        let mut loan = publisher.loan(64).expect("loan");
        loan.header_mut().frame.seq = seq;
        loan.send().expect("send");
    }
    let mut seqs = Vec::new();
    while let Some(s) = subscriber.receive().expect("receive") {
        seqs.push(s.header().frame.seq);
    }
    (seqs.len(), seqs)
}

#[test]
fn an_override_changes_the_queue_depth() {
    let default_depth = ServiceSizing::ADC.subscriber_max_buffer_size;
    let wanted = default_depth + 3;

    let ns = unique_ns("default");
    {
        let node = IpcNode::with_sizing("p", &ns, SizingOverrides::none()).expect("node");
        let (n, seqs) = queued_after_burst(&node, 8);
        assert_eq!(n, default_depth, "{seqs:?}");
        assert_eq!(seqs.last(), Some(&7), "safe overflow keeps the newest");
    }
    assert!(leftovers(&ns).is_empty(), "{:?}", leftovers(&ns));

    let ns = unique_ns("override");
    {
        let overrides = SizingOverrides::parse(&format!("adc:subscriber_max_buffer_size={wanted}"))
            .expect("parse");
        let node = IpcNode::with_sizing("p", &ns, overrides).expect("node");
        assert_eq!(
            node.sizing(names::ADC, &ServiceSizing::ADC)
                .subscriber_max_buffer_size,
            wanted
        );
        let (n, seqs) = queued_after_burst(&node, 8);
        assert_eq!(n, wanted, "the override took effect: {seqs:?}");
        assert_eq!(seqs, (8 - wanted as u64..8).collect::<Vec<_>>());
    }
    assert!(leftovers(&ns).is_empty(), "{:?}", leftovers(&ns));
}

#[test]
fn a_process_without_the_override_cannot_silently_disagree() {
    // A run's processes all get the same RCMOT_SERVICE_SIZING; one that asks for more than the
    // service was created with (here a larger history) gets an error naming the service.
    let ns = unique_ns("mismatch");
    {
        let small = IpcNode::with_sizing("small", &ns, SizingOverrides::none()).expect("node");
        let _p: SlicePublisher<CI16, AdcHeader> =
            SlicePublisher::open(&small, names::ADC, &ServiceSizing::ADC, 64).expect("pub");
        let big = IpcNode::with_sizing(
            "big",
            &ns,
            SizingOverrides::parse("adc:history_size=4").expect("parse"),
        )
        .expect("node");
        let e = SliceSubscriber::<CI16, AdcHeader>::open(&big, names::ADC, &ServiceSizing::ADC)
            .expect_err("incompatible sizing must not open");
        assert!(e.to_string().contains("adc"), "{e}");
    }
    assert!(leftovers(&ns).is_empty(), "{:?}", leftovers(&ns));
}

#[test]
fn a_malformed_environment_value_is_a_node_error() {
    let e = SizingOverrides::parse("adc:subscriber_max_buffer_size=lots").expect_err("bad");
    let node_err = rcmot_ipc::NodeError::from(e);
    let msg = node_err.to_string();
    assert!(msg.contains("RCMOT_SERVICE_SIZING"), "{msg}");
    assert!(msg.contains("subscriber_max_buffer_size"), "{msg}");
}
