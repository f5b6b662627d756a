//! The node runtime in one test process over real iceoryx2 services: a toy [`Source`] and a toy
//! [`Stage`] run by the real runners (`SourceRunner::step`, `StageRunner::step`), checking what
//! the runner owns: stamping and sequence numbers, input bookkeeping, the source counters
//! (`produced`, `dropped_*`, `incomplete`, `missing_bytes`, `rejected`), histogram order,
//! `--max-frames`, the max-gap refusal and the heartbeat while a source sleeps.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rcmot_ipc::runtime::{
    BoxError, FrameInfo, Io, Produced, Setup, SliceInput, Source, SourceArgs, SourceRunner, Stage,
    StageArgs, StageRunner, Work,
};
use rcmot_ipc::service::SliceLoan;
use rcmot_ipc::{CommonArgs, IpcNode, SlicePublisher, TelemetrySubscriber};
use shm_types::{FrameHeader, ServiceSizing, Stage as Id, monotonic_ns};

const FRAMES: &str = "test/frames";
const LEN: usize = 64;

fn common(ns: &str, telemetry_ms: u64) -> CommonArgs {
    CommonArgs {
        namespace: Some(ns.to_owned()),
        telemetry_ms,
        ..CommonArgs::default()
    }
}

fn namespace(tag: &str) -> String {
    format!("rt-{}-{tag}", std::process::id())
}

fn cleanup(ns: &str) {
    // SAFETY: every node of the namespace was dropped by the caller.
    unsafe { rcmot_ipc::remove_namespace_segment(ns) }.expect("remove segment");
    assert!(
        rcmot_ipc::namespace_leftovers(ns).is_empty(),
        "leftovers of {ns}"
    );
}

/// A scripted source: each entry is one `produce` result; the payload gets the frame's seq.
#[derive(Debug)]
struct Script(VecDeque<Produced>);

impl Source for Script {
    type Config = Vec<Produced>;
    type Output = SlicePublisher<u8, FrameHeader>;
    const ID: Id = Id::RadarIngest;

    fn new(cfg: Vec<Produced>, setup: &mut Setup<'_>) -> Result<(Self, Self::Output), BoxError> {
        let out = SlicePublisher::open(setup.node(), FRAMES, &ServiceSizing::DETECTIONS, LEN)?;
        Ok((Self(cfg.into()), out))
    }

    fn produce(&mut self, loan: &mut SliceLoan<'_, u8, FrameHeader>) -> Result<Produced, BoxError> {
        let p = self.0.pop_front().unwrap_or(Produced::End);
        if let Produced::Frame(f) = p {
            loan.payload_mut().fill(f.seq as u8);
        }
        Ok(p)
    }
}

/// A stage that checks every payload against its header and counts.
#[derive(Debug)]
struct Check {
    input: SliceInput<u8, FrameHeader>,
    seqs: Vec<u64>,
}

impl Stage for Check {
    type Config = ();
    const ID: Id = Id::RadarFft;
    const WAKE: &'static [&'static str] = &[FRAMES];

    fn new(_: (), setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let input = setup.slice_input(
            FRAMES,
            &ServiceSizing::DETECTIONS,
            "hop.test",
            Id::RadarIngest,
        )?;
        setup.histogram("proc")?;
        Ok(Self {
            input,
            seqs: Vec::new(),
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        let Some((s, _t)) = self.input.receive(io.telemetry())? else {
            return Ok(Work::Idle);
        };
        let h = *s.header();
        assert!(s.payload().iter().all(|&b| b == h.seq as u8));
        assert!(
            h.stamp_of(Id::RadarIngest).is_some(),
            "stamped by the runner"
        );
        self.seqs.push(h.seq);
        io.counters().processed += 1;
        Ok(Work::Done)
    }
}

fn frame(seq: u64, due_ns: u64) -> Produced {
    Produced::Frame(FrameInfo {
        seq,
        due_ns,
        ..FrameInfo::default()
    })
}

#[test]
fn runner_stamps_counts_and_stops_at_max_frames() {
    let ns = namespace("count");
    {
        let now = monotonic_ns();
        let script = vec![
            frame(0, 0),
            Produced::Nothing,
            // Two frames lost upstream, one late; 100 bytes zero-filled.
            Produced::Frame(FrameInfo {
                seq: 3,
                skipped_frames: 2,
                late_frames: 1,
                missing_bytes: 100,
                ..FrameInfo::default()
            }),
            // Due in 20 ms: published then.
            frame(4, now + 20_000_000),
            // Due 1e18 ns later: refused, counted, not waited for.
            frame(5, 1_000_000_000_000_000_000),
            frame(6, 0),
            frame(7, 0),
        ];
        let mut stage =
            StageRunner::<Check>::start((), &common(&ns, 0), &StageArgs::default()).unwrap();
        let args = SourceArgs {
            max_frames: Some(4),
            ..SourceArgs::default()
        };
        let mut source = SourceRunner::<Script>::start(script, &common(&ns, 0), &args).unwrap();
        let t0 = Instant::now();
        let mut steps = 0;
        // The stage drains after every source step (a dropped publisher takes its unread
        // samples with it).
        while source.step().unwrap() {
            stage.step().unwrap();
            steps += 1;
            assert!(steps < 20);
        }
        stage.step().unwrap();
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the 1e18 frame was not slept for"
        );
        let c = source.context().telemetry.counters;
        assert_eq!(c.produced, 4, "{c:?}");
        assert_eq!(c.processed, 4);
        assert_eq!(c.dropped_overflow, 2);
        assert_eq!(c.dropped_late, 1);
        assert_eq!(c.incomplete, 1);
        assert_eq!(c.missing_bytes, 100);
        assert_eq!(c.rejected, 1);
        let names: Vec<_> = source
            .context()
            .telemetry
            .latency
            .iter()
            .map(|(n, _)| n)
            .collect();
        assert_eq!(names, ["produce", "age", "late"]);
        // The stage's bookkeeping saw the gaps 0 → 3 and 4 → 6.
        let deadline = Instant::now() + Duration::from_secs(10);
        while stage.stage().seqs.len() < 4 && Instant::now() < deadline {
            stage.step().unwrap();
        }
        source.finish();
        assert_eq!(stage.stage().seqs, [0, 3, 4, 6]);
        let c = stage.context().telemetry.counters;
        assert_eq!((c.received, c.processed, c.dropped_overflow), (4, 4, 3));
        let names: Vec<_> = stage
            .context()
            .telemetry
            .latency
            .iter()
            .map(|(n, _)| n)
            .collect();
        assert_eq!(names, ["hop.test", "proc"]);
        stage.finish();
    }
    cleanup(&ns);
}

#[test]
fn stage_runner_ends_at_max_frames() {
    let ns = namespace("max");
    {
        let mut stage = StageRunner::<Check>::start(
            (),
            &common(&ns, 0),
            &StageArgs {
                max_frames: Some(2),
            },
        )
        .unwrap();
        let script = (0..5).map(|i| frame(i, 0)).collect();
        let mut source =
            SourceRunner::<Script>::start(script, &common(&ns, 0), &SourceArgs::default()).unwrap();
        let mut running = true;
        while source.step().unwrap() {
            if running {
                running = stage.step().unwrap();
            }
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        while running && Instant::now() < deadline {
            running = stage.step().unwrap();
        }
        assert_eq!(source.context().telemetry.counters.produced, 5);
        source.finish();
        assert!(!running, "stopped by --max-frames");
        assert_eq!(stage.stage().seqs, [0, 1]);
        stage.finish();
    }
    cleanup(&ns);
}

#[test]
fn telemetry_keeps_flowing_while_a_source_sleeps() {
    let ns = namespace("beat");
    {
        // Watcher thread: its own node, counts telemetry samples of the source.
        let ns2 = ns.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let watcher = std::thread::spawn(move || {
            let node = IpcNode::new("watcher", &ns2).unwrap();
            let tel = TelemetrySubscriber::open(&node).unwrap();
            ready_tx.send(()).unwrap();
            let (mut beats, mut final_seen) = (0u32, false);
            let deadline = Instant::now() + Duration::from_secs(20);
            while !final_seen && Instant::now() < deadline {
                tel.inbox().wait(Duration::from_millis(50)).unwrap();
                while let Some(r) = tel.receive().unwrap() {
                    if r.process == Id::RadarIngest.name() {
                        if r.is_final() {
                            final_seen = true;
                        } else {
                            beats += 1;
                        }
                    }
                }
            }
            (beats, final_seen)
        });
        ready_rx.recv().unwrap();
        // One frame due 1.5 s from now; telemetry every 50 ms.
        let script = vec![frame(0, monotonic_ns() + 1_500_000_000)];
        let mut source =
            SourceRunner::<Script>::start(script, &common(&ns, 50), &SourceArgs::default())
                .unwrap();
        while source.step().unwrap() {}
        assert_eq!(source.context().telemetry.counters.produced, 1);
        source.finish();
        let (beats, final_seen) = watcher.join().unwrap();
        assert!(final_seen);
        // ~30 periods passed during the sleep; without the heartbeat there would be 0-1.
        assert!(
            beats >= 5,
            "only {beats} telemetry samples during a 1.5 s sleep"
        );
    }
    cleanup(&ns);
}
