//! The bridge's per-sample path on the iceoryx2 side allocates nothing. Over real iceoryx2
//! services in two namespaces (a rig's and a server's), a test tracker publishes track lists;
//! `rcmot-bridge`'s export side ([`ExportSide::drain`]) encodes each into a pooled buffer and
//! queues it; the test then plays the network hand-over (takes the queued message and gives
//! its bytes to the import side, [`ImportSide::publish`], which decodes them straight into a
//! loaned sample of the server's `tracks/fusion`) and gives the buffer back to the pool. After
//! warm-up a counting allocator sees no allocation over 300 lists of 0–64 tracks, a full pool
//! (drops counted) included.
//!
//! Not covered, by design: the Zenoh thread between the two sides. Zenoh owns its payloads, so
//! publishing copies the pooled bytes into one Zenoh buffer per message, and receiving hands
//! over Zenoh's own sample (docs/fleet.md, "Never back-pressuring the pipeline").
//!
//! Known upstream exception, pinned exactly: iceoryx2 0.10's 48-byte `Rc` per loaned sample
//! (`tests/alloc_counter`): two per list here (the test tracker's publish, the import's loan).

mod alloc_counter;
mod common;

use std::time::Duration;

use common::{CleanupOnDrop, assert_no_leftovers, namespace};
use rcmot_bridge::export::ExportSide;
use rcmot_bridge::import::ImportSide;
use rcmot_bridge::{Pool, max_message_len};
use rcmot_ipc::{IpcNode, ValuePublisher, ValueSubscriber};
use rcmot_net::Channel;
use shm_types::{
    FrameHeader, ServiceSizing, Stage, Track, Tracks, monotonic_ns, service_names as names,
};

/// Fills `t` as the rig's tracker would: `n` tracks whose content depends on `seq`.
fn fill(t: &mut Tracks, seq: u64, n: usize) {
    *t = Tracks::EMPTY;
    let now = monotonic_ns();
    t.frame = FrameHeader {
        seq,
        t_capture_ns: now - 10_000_000,
        ..Default::default()
    };
    t.frame.stamp(Stage::Track, now);
    for i in 0..n {
        t.push(Track {
            id: 1 + i as u64,
            x_m: seq as f32 * 0.01 + i as f32,
            y_m: 5.0 + i as f32,
            pos_std_m: 0.4,
            hits: seq as u32,
            state: 1,
            ..Default::default()
        });
    }
}

/// Everything of one bridge hop but the network: tracker → export → (hand-over) → import →
/// server consumer.
struct Hop {
    tracker: ValuePublisher<Tracks>,
    export: ExportSide,
    pool: Pool,
    import: ImportSide,
    consumer: ValueSubscriber<Tracks>,
    list: Box<Tracks>,
    seq: u64,
    received: u64,
}

impl Hop {
    /// Publishes `lists` lists, drains the export side after every `burst` of them, hands every
    /// queued message to the import side and reads the server's service empty.
    fn run(&mut self, lists: u64, burst: u64) {
        for k in 0..lists {
            fill(&mut self.list, self.seq, (self.seq as usize * 7) % 65);
            self.tracker.publish_copy(&self.list).unwrap();
            self.seq += 1;
            if (k + 1) % burst != 0 {
                continue;
            }
            self.export.drain();
            while let Some(m) = self.pool.recv(Duration::ZERO) {
                self.import.publish(m.channel, &m.bytes);
                self.pool.give_back(m.bytes);
            }
            while let Ok(Some(s)) = self.consumer.receive() {
                // What arrives is what the tracker published for that seq.
                let n = (s.frame.seq as usize * 7) % 65;
                assert_eq!(s.as_slice().len(), n, "list {}", s.frame.seq);
                assert!(s.as_slice().last().is_none_or(|t| t.id == n as u64));
                self.received += 1;
            }
        }
    }
}

#[test]
fn export_and_import_sides_allocate_nothing_per_sample() {
    let (ns_rig, ns_srv) = (namespace("balloc-rig"), namespace("balloc-srv"));
    let _c1 = CleanupOnDrop::new(&ns_rig);
    let _c2 = CleanupOnDrop::new(&ns_srv);
    {
        let rig = IpcNode::new("test-rig", &ns_rig).unwrap();
        let srv = IpcNode::new("test-srv", &ns_srv).unwrap();
        let tracker =
            ValuePublisher::open(&rig, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
        // A pool of 4: a burst of 6 lists overflows it, so the drop path runs too.
        let pool = Pool::new(4, max_message_len());
        let export =
            ExportSide::open(&rig, "s", "r", &[Channel::TracksFusion], pool.clone(), 0).unwrap();
        let import = ImportSide::open(&srv, &[Channel::TracksFusion]).unwrap();
        let consumer =
            ValueSubscriber::open(&srv, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
        let mut hop = Hop {
            tracker,
            export,
            pool,
            import,
            consumer,
            list: Box::new(Tracks::EMPTY),
            seq: 0,
            received: 0,
        };

        // Warm-up: first touch of every pool buffer and histogram bucket range.
        hop.run(100, 1);
        hop.run(60, 6);
        let (received_before, published_before) = (hop.received, hop.import.published);
        let (_, dropped_before, _) = hop.export.totals();

        let one_by_one = alloc_counter::count_this_thread(|| hop.run(300, 1));
        let bursts = alloc_counter::count_this_thread(|| hop.run(300, 6));

        let (received, dropped, missed) = hop.export.totals();
        assert_eq!(received, 760, "the export side saw every list");
        assert_eq!(missed, 0);
        assert!(
            dropped - dropped_before >= 100,
            "bursts of 6 into a pool of 4 must drop (and count): {}",
            dropped - dropped_before
        );
        let published = hop.import.published - published_before;
        assert_eq!(
            published + (dropped - dropped_before),
            600,
            "every list was either published on the server or counted dropped"
        );
        assert_eq!(hop.received - received_before, published);
        assert_eq!((hop.import.refused, hop.import.errors), (0, 0));

        for (what, c, loans) in [
            ("one list per drain", one_by_one, 600),
            ("bursts of 6 (pool full)", bursts, 300 + (published - 300)),
        ] {
            assert_eq!(
                (c.allocs, c.bytes),
                (0, 0),
                "{what}: the bridge's iceoryx2 side allocated"
            );
            assert_eq!(
                c.loan_rcs, loans,
                "{what}: iceoryx2's per-loan Rc, one per publish and one per import"
            );
        }
        drop(hop);
        drop((rig, srv));
    }
    assert_no_leftovers(&ns_rig);
    assert_no_leftovers(&ns_srv);
}
