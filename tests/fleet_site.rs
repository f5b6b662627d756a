//! The site picture on the multi-rig preset (feature `zenoh`; docs/fleet.md): a full rcmot
//! pipeline per rig on its own recording of `site-intersection` (rigs `w` and `e`, opposite
//! approaches with overlapping views), each in its own iceoryx2 namespace, an export bridge per
//! rig, a Zenoh router, an import bridge per rig and `rcmot-fleet` on the "server" namespaces,
//! all on 127.0.0.1. The test reads the site tracks and the imported rig tracks from the
//! server's iceoryx2 services and scores them against the site ground truth.
//!
//! The two tests run one after the other (each runs two radar pipelines in real time).

mod common;
mod fleet_support;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

use common::{CleanupOnDrop, assert_no_leftovers, namespace, wait_until};
use fleet_support::*;
use rcmot_eval::{EvalConfig, Object, evaluate};
use rcmot_fleet::RigSection;
use rcmot_ipc::{IpcNode, ValueSubscriber};
use rcmot_recording::GtRow;
use shm_types::{
    ObjectClass, ServiceSizing, SiteTracks, TrackState, Tracks, monotonic_ns,
    service_names as names, wall_ns,
};

/// One pipeline set at a time on a 2-core machine.
static SERIAL: Mutex<()> = Mutex::new(());

/// Tuning seed (1–10): the numbers this test asserts are tuned on it. `FLEET_SITE_SEED`
/// overrides it (the held-out seeds 101–120 for reported numbers, docs/benchmarks.md).
fn seed() -> u64 {
    std::env::var("FLEET_SITE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3)
}
const SECONDS: f64 = 18.0;
const RIGS: [&str; 2] = ["w", "e"];
const SITE: &str = "x19";

/// A hypothesis list at a scenario time (ns): objects in the site frame with velocity.
#[derive(Debug, Clone)]
struct Snapshot {
    t_ns: i64,
    objects: Vec<(u64, [f64; 2], [f64; 2], bool)>,
}

struct Run {
    _dir: tempfile::TempDir,
    rec: std::path::PathBuf,
    site: rcmot_sim::site::Site,
    /// The fleet's site tracks.
    site_lists: Vec<Snapshot>,
    /// Per rig: its fusion tracks, imported on the server, in the site frame.
    rig_lists: Vec<Vec<Snapshot>>,
    /// Raw site lists (rig bits, states).
    raw_site: Vec<Box<SiteTracks>>,
    period_ns: u64,
}

fn rig_section(site: &rcmot_sim::site::Site, name: &str) -> RigSection {
    let r = site.rigs.iter().find(|r| r.name == name).unwrap();
    RigSection::at(name, r.x_m, r.y_m, r.yaw_deg)
}

/// Faults to inject during a run, at scenario seconds.
#[derive(Default)]
struct Faults {
    /// Kill rig e's export bridge at .0, restart it at .1.
    bridge_e: Option<(f64, f64)>,
    /// Kill the router at .0, restart it at .1.
    router: Option<(f64, f64)>,
}

fn run(tag: &str, faults: Faults) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_path_buf();
    let rec = d.join("rec");
    let site = rcmot_sim::site::Site::load("site-intersection").unwrap();
    rcmot_sim::site::write_site_recording(&site, &RIGS, &rec, Some(SECONDS), Some(seed())).unwrap();
    let meta = rcmot_recording::read_meta(&rec.join("w").join("meta.json")).unwrap();

    let ns_rig: Vec<String> = RIGS
        .iter()
        .map(|r| namespace(&format!("{tag}{r}")))
        .collect();
    let ns_imp: Vec<String> = RIGS
        .iter()
        .map(|r| namespace(&format!("{tag}i{r}")))
        .collect();
    let ns_srv = namespace(&format!("{tag}srv"));
    let _cleanup: Vec<CleanupOnDrop> = ns_rig
        .iter()
        .chain(&ns_imp)
        .chain([&ns_srv])
        .map(|n| CleanupOnDrop::new(n))
        .collect();
    let port = free_port();
    let router_cfg = router_config(&d, "router.toml", port);
    let mut router = Logged::spawn(
        &d,
        "router",
        "rcmot-bridge",
        &[
            "--config",
            router_cfg.to_str().unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    let rigs: Vec<(&str, f64, f64, f64)> = RIGS
        .iter()
        .map(|n| {
            let r = rig_section(&site, n);
            (*n, r.x_m, r.y_m, r.yaw_deg)
        })
        .collect();
    let fleet_cfg = fleet_config(&d, SITE, port, &rigs);
    let mut procs = vec![Logged::spawn(
        &d,
        "fleet",
        "rcmot-fleet",
        &[
            "--config",
            fleet_cfg.to_str().unwrap(),
            "--namespace",
            &ns_srv,
        ],
    )];
    for (i, r) in RIGS.iter().enumerate() {
        let c = import_config(&d, SITE, r, port);
        procs.push(Logged::spawn(
            &d,
            &format!("import-{r}"),
            "rcmot-bridge",
            &["--config", c.to_str().unwrap(), "--namespace", &ns_imp[i]],
        ));
    }
    let mut exports: Vec<Logged> = RIGS
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let c = export_config(&d, SITE, r, port, "");
            Logged::spawn(
                &d,
                &format!("export-{r}"),
                "rcmot-bridge",
                &["--config", c.to_str().unwrap(), "--namespace", &ns_rig[i]],
            )
        })
        .collect();
    // Every rig's frame k is due at the same instant.
    let epoch = monotonic_ns() + 5_000_000_000;
    for (i, r) in RIGS.iter().enumerate() {
        procs.extend(rig_pipeline(&d, r, &ns_rig[i], &rec.join(r), epoch));
    }

    let srv = IpcNode::new("test-consumer", &ns_srv).unwrap();
    let site_sub = wait_until(Duration::from_secs(30), "site/tracks", || {
        ValueSubscriber::<SiteTracks>::open(&srv, names::SITE_TRACKS, &ServiceSizing::SITE_TRACKS)
            .ok()
    });
    let imp_nodes: Vec<IpcNode> = ns_imp
        .iter()
        .map(|n| IpcNode::new("test-consumer", n).unwrap())
        .collect();
    let rig_subs: Vec<ValueSubscriber<Tracks>> = imp_nodes
        .iter()
        .map(|n| {
            wait_until(Duration::from_secs(30), "imported tracks/fusion", || {
                ValueSubscriber::<Tracks>::open(n, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
                    .ok()
            })
        })
        .collect();
    let poses: Vec<RigSection> = RIGS.iter().map(|r| rig_section(&site, r)).collect();
    let wall_minus_mono = wall_ns() as i64 - monotonic_ns() as i64;
    let mut site_lists = Vec::new();
    let mut raw_site = Vec::new();
    let mut rig_lists = vec![Vec::new(); RIGS.len()];
    let end = epoch + (SECONDS * 1e9) as u64 + 500_000_000;
    let at = |s: f64| epoch + (s * 1e9) as u64;
    let mut bridge_killed = false;
    let mut bridge_restarted = false;
    let mut router_killed = false;
    let mut router_restarted = false;
    while monotonic_ns() < end {
        let now = monotonic_ns();
        if let Some((k, r)) = faults.bridge_e {
            if !bridge_killed && now >= at(k) {
                exports[1].kill();
                bridge_killed = true;
            }
            if bridge_killed && !bridge_restarted && now >= at(r) {
                let c = d.join("export-e.toml");
                exports[1] = Logged::spawn(
                    &d,
                    "export-e",
                    "rcmot-bridge",
                    &["--config", c.to_str().unwrap(), "--namespace", &ns_rig[1]],
                );
                bridge_restarted = true;
            }
        }
        if let Some((k, r)) = faults.router {
            if !router_killed && now >= at(k) {
                router.kill();
                router_killed = true;
            }
            if router_killed && !router_restarted && now >= at(r) {
                router = Logged::spawn(
                    &d,
                    "router",
                    "rcmot-bridge",
                    &[
                        "--config",
                        router_cfg.to_str().unwrap(),
                        "--namespace",
                        &ns_srv,
                    ],
                );
                router_restarted = true;
            }
        }
        while let Ok(Some(s)) = site_sub.receive() {
            let t_ns = s.t_site_ns as i64 - wall_minus_mono - epoch as i64;
            site_lists.push(Snapshot {
                t_ns,
                objects: s
                    .as_slice()
                    .iter()
                    .map(|t| {
                        (
                            t.global_id,
                            [f64::from(t.x_m), f64::from(t.y_m)],
                            [f64::from(t.vx_mps), f64::from(t.vy_mps)],
                            t.state == TrackState::Coasting as u8,
                        )
                    })
                    .collect(),
            });
            raw_site.push(Box::new(*s));
        }
        for (i, sub) in rig_subs.iter().enumerate() {
            while let Ok(Some(l)) = sub.receive() {
                let pose = poses[i].pose();
                rig_lists[i].push(Snapshot {
                    t_ns: l.t_update_ns as i64 - epoch as i64,
                    objects: l
                        .as_slice()
                        .iter()
                        .map(|t| {
                            (
                                t.id,
                                pose.site_from_rig(f64::from(t.x_m), f64::from(t.y_m)),
                                pose.site_vec_from_rig(f64::from(t.vx_mps), f64::from(t.vy_mps)),
                                false,
                            )
                        })
                        .collect(),
                });
            }
        }
        std::thread::sleep(Duration::from_millis(3));
    }
    for p in exports.iter_mut().chain(procs.iter_mut()) {
        let s = p.stop(Duration::from_secs(15));
        assert!(
            s.success() || p.name.ends_with("radar-ingest") || p.name.ends_with("camera-detect"),
            "{} exited with {s}:\n{}",
            p.name,
            p.log_text()
        );
    }
    router.stop(Duration::from_secs(10));
    drop((site_sub, rig_subs, srv, imp_nodes));
    for ns in ns_rig.iter().chain(&ns_imp).chain([&ns_srv]) {
        assert_no_leftovers(ns);
    }
    Run {
        _dir: dir,
        rec,
        site,
        site_lists,
        rig_lists,
        raw_site,
        period_ns: meta.radar_period_ns,
    }
}

fn read_gt(p: &Path) -> Vec<GtRow> {
    rcmot_recording::read_gt_csv(p).unwrap()
}

/// The hypotheses of radar frame `k`: the newest list at most one frame old, predicted to the
/// frame time.
fn hyp_at(lists: &[Snapshot], t_ns: i64, period: i64) -> Vec<(u64, [f64; 2])> {
    let i = lists.partition_point(|s| s.t_ns <= t_ns + period / 4);
    if i == 0 {
        return Vec::new();
    }
    let s = &lists[i - 1];
    if t_ns - s.t_ns > 3 * period {
        return Vec::new();
    }
    let dt = (t_ns - s.t_ns) as f64 * 1e-9;
    s.objects
        .iter()
        .map(|(id, p, v, _)| (*id, [p[0] + v[0] * dt, p[1] + v[1] * dt]))
        .collect()
}

fn object(frame: u64, id: u64, p: [f64; 2]) -> Object {
    Object {
        frame,
        id,
        class: ObjectClass::Unknown,
        x: p[0],
        y: p[1],
    }
}

/// MOTA over the frames in `[from_s, to_s)` of the area `area` sees: ground truth = the area
/// rig's own gt.csv placed in the site frame; hypotheses inside the area.
fn mota(
    run: &Run,
    lists: &[Snapshot],
    area: &RigSection,
    from_s: f64,
    to_s: f64,
) -> (f64, rcmot_eval::Counts) {
    let gt_rows = read_gt(&run.rec.join(&area.name).join("gt.csv"));
    let period = run.period_ns as i64;
    let mut gt = Vec::new();
    let mut hyp = Vec::new();
    let frames: BTreeSet<u64> = gt_rows.iter().map(|r| r.frame).collect();
    for k in frames {
        let t = k as i64 * period;
        if (t as f64) < from_s * 1e9 || (t as f64) >= to_s * 1e9 {
            continue;
        }
        for r in gt_rows.iter().filter(|r| r.frame == k) {
            gt.push(object(
                k,
                r.id,
                area.pose().site_from_rig(f64::from(r.x), f64::from(r.y)),
            ));
        }
        for (id, p) in hyp_at(lists, t, period) {
            if area.sees(p[0], p[1]) {
                hyp.push(object(k, id, p));
            }
        }
    }
    let m = evaluate(&gt, &hyp, &EvalConfig { max_dist_m: 2.5 }).unwrap();
    (m.total.mota(), m.total)
}

/// Per ground-truth object and frame, the site id within 2.5 m (nearest), over `[from_s, to_s)`.
/// Per ground-truth object: (frame, matched track id) for each of its frames.
type IdsPerObject = BTreeMap<u64, Vec<(u64, Option<u64>)>>;

fn site_ids(run: &Run, from_s: f64, to_s: f64) -> IdsPerObject {
    ids_in(run, &run.site_lists, from_s, to_s)
}

/// Per ground-truth object and frame, the id of `lists` within 2.5 m (nearest).
fn ids_in(
    run: &Run,
    lists: &[Snapshot],
    from_s: f64,
    to_s: f64,
) -> BTreeMap<u64, Vec<(u64, Option<u64>)>> {
    let gt = read_gt(&run.rec.join("site_gt.csv"));
    let period = run.period_ns as i64;
    let mut out: IdsPerObject = BTreeMap::new();
    for r in &gt {
        let t = r.frame as i64 * period;
        if (t as f64) < from_s * 1e9 || (t as f64) >= to_s * 1e9 {
            continue;
        }
        let h = hyp_at(lists, t, period);
        let best = h
            .iter()
            .map(|(id, p)| (*id, (p[0] - f64::from(r.x)).hypot(p[1] - f64::from(r.y))))
            .filter(|(_, d)| *d < 2.5)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id);
        out.entry(r.id).or_default().push((r.frame, best));
    }
    out
}

fn dominant(ids: &[(u64, Option<u64>)]) -> Option<(u64, usize, usize)> {
    let mut count: BTreeMap<u64, usize> = BTreeMap::new();
    let matched = ids
        .iter()
        .filter_map(|(_, g)| *g)
        .inspect(|g| *count.entry(*g).or_default() += 1)
        .count();
    count
        .into_iter()
        .max_by_key(|(_, n)| *n)
        .map(|(g, n)| (g, n, matched))
}

/// Site tracks for the objects, one global id per object through the hand-off from one rig's
/// view into the other's, and site MOTA at least the best single rig's over that rig's area.
#[test]
fn site_tracks_keep_ids_through_hand_offs_and_beat_the_best_rig() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = run("st", Faults::default());
    assert!(
        run.site_lists.len() > 300,
        "{} site lists",
        run.site_lists.len()
    );
    // Start-up: the pipelines need a few frames; score from 2 s.
    let (from, to) = (2.0, SECONDS - 0.5);
    let ids = site_ids(&run, from, to);
    // Coverage per object: the share of its frames with a track within 2.5 m, by each rig's
    // own tracks and by the site tracks.
    let rig_ids: Vec<IdsPerObject> = (0..RIGS.len())
        .map(|i| ids_in(&run, &run.rig_lists[i], from, to))
        .collect();
    let rig_cov: Vec<BTreeMap<u64, f64>> = rig_ids
        .iter()
        .map(|m| {
            m.iter()
                .map(|(id, f)| {
                    (
                        *id,
                        f.iter().filter(|(_, g)| g.is_some()).count() as f64 / f.len() as f64,
                    )
                })
                .collect()
        })
        .collect();
    let mut best: Option<(String, f64, f64)> = None;
    for (i, r) in RIGS.iter().enumerate() {
        let area = rig_section(&run.site, r);
        let (rig_m, rc) = mota(&run, &run.rig_lists[i], &area, from, to);
        let (site_m, sc) = mota(&run, &run.site_lists, &area, from, to);
        eprintln!("area {r}: rig MOTA {rig_m:.3} ({rc:?}), site MOTA {site_m:.3} ({sc:?})");
        if best.as_ref().is_none_or(|b| rig_m > b.1) {
            best = Some((r.to_string(), rig_m, site_m));
        }
    }
    let mut covered = 0;
    let mut long = 0;
    for (gt_id, frames) in &ids {
        if frames.len() < 60 {
            continue;
        }
        long += 1;
        let matched = frames.iter().filter(|(_, g)| g.is_some()).count();
        let coverage = matched as f64 / frames.len() as f64;
        let best_rig = rig_cov
            .iter()
            .filter_map(|c| c.get(gt_id))
            .copied()
            .fold(0.0, f64::max);
        eprintln!(
            "object {gt_id}: {} frames, site coverage {coverage:.2}, best rig {best_rig:.2}",
            frames.len()
        );
        // Site tracks exist for the object wherever a rig tracks it: 10 points of slack, plus
        // the frames a new global track waits before it is published (`min_updates` site
        // updates, one per radar frame), which weigh on a short object (tuning seed 4's object
        // 5, a fast car seen for 64 frames: site 0.31 against the rig's 0.42, 8 of its frames
        // being that wait).
        let wait = f64::from(rcmot_fleet::FleetSection::default().min_updates);
        if coverage + 0.1 + wait / frames.len() as f64 >= best_rig {
            covered += 1;
        }
    }
    assert!(
        covered == long,
        "site tracks cover only {covered} of {long} objects as well as the best rig does"
    );
    // Hand-offs seen from the site tracks: a global id carried first by one rig alone, then
    // by the other alone (or the other way round). Each such track must follow one ground-truth
    // object on both sides (nearest object within 2.5 m at the frame time).
    let gt = read_gt(&run.rec.join("site_gt.csv"));
    let mut by_frame: BTreeMap<u64, Vec<&GtRow>> = BTreeMap::new();
    for r in &gt {
        by_frame.entry(r.frame).or_default().push(r);
    }
    let period = run.period_ns as i64;
    // global id -> (rig bits, matched gt id) per published list
    let mut history: BTreeMap<u64, Vec<(u32, Option<u64>)>> = BTreeMap::new();
    for (raw, snap) in run.raw_site.iter().zip(&run.site_lists) {
        if (snap.t_ns as f64) < from * 1e9 || (snap.t_ns as f64) >= to * 1e9 {
            continue;
        }
        let k = ((snap.t_ns + period / 2) / period) as u64;
        let dt = (k as i64 * period - snap.t_ns) as f64 * 1e-9;
        for t in raw.as_slice() {
            let p = [
                f64::from(t.x_m) + f64::from(t.vx_mps) * dt,
                f64::from(t.y_m) + f64::from(t.vy_mps) * dt,
            ];
            let m = by_frame.get(&k).and_then(|rows| {
                rows.iter()
                    .map(|r| (r.id, (p[0] - f64::from(r.x)).hypot(p[1] - f64::from(r.y))))
                    .filter(|(_, d)| *d < 2.5)
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(id, _)| id)
            });
            history.entry(t.global_id).or_default().push((t.rigs, m));
        }
    }
    let mode = |v: &[Option<u64>]| -> Option<(u64, usize, usize)> {
        let mut c: BTreeMap<u64, usize> = BTreeMap::new();
        let n = v
            .iter()
            .flatten()
            .inspect(|g| *c.entry(**g).or_default() += 1)
            .count();
        c.into_iter()
            .max_by_key(|(_, k)| *k)
            .map(|(g, k)| (g, k, n))
    };
    let mut handoffs = 0;
    for (gid, h) in &history {
        let only = |bits: u32| {
            h.iter()
                .filter(|(r, _)| *r == bits)
                .map(|(_, m)| *m)
                .collect::<Vec<_>>()
        };
        let (w_only, e_only) = (only(0b01), only(0b10));
        let (Some((gw, kw, nw)), Some((ge, ke, ne))) = (mode(&w_only), mode(&e_only)) else {
            continue;
        };
        if nw < 10 || ne < 10 {
            continue;
        }
        eprintln!(
            "global {gid}: w alone -> object {gw} ({kw} of {nw} matched), e alone -> object {ge} ({ke} of {ne})"
        );
        assert_eq!(
            gw, ge,
            "global id {gid} followed object {gw} with rig w and object {ge} with rig e"
        );
        assert!(
            kw * 10 >= nw * 8 && ke * 10 >= ne * 8,
            "global id {gid} is not one object on both sides"
        );
        handoffs += 1;
    }
    assert!(
        handoffs >= 2,
        "{handoffs} hand-offs between the rigs in the site tracks"
    );
    // Site vs each rig over that rig's area (computed above).
    let (r, rig_m, site_m) = best.unwrap();
    assert!(rig_m > 0.3, "the rigs track: best rig {r} MOTA {rig_m}");
    assert!(
        site_m >= rig_m,
        "site MOTA {site_m:.3} < rig {r}'s {rig_m:.3} over its area"
    );
}

/// Faults: rig e's export bridge is killed and restarted (its objects keep their global ids:
/// rig w's view and coasting carry them; rig e contributes again after the restart), then the
/// router is killed and restarted (every bridge and the fleet reconnect; ids of objects in
/// view across the outage persist).
#[test]
fn site_survives_a_bridge_and_a_router_restart() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (bk, br, rk, rr) = (6.0, 7.5, 11.0, 12.0);
    let run = run(
        "sf",
        Faults {
            bridge_e: Some((bk, br)),
            router: Some((rk, rr)),
        },
    );
    let period = run.period_ns as i64;
    let secs = |t: i64| t as f64 * 1e-9;
    let bit_e = 1u32 << 1;
    // raw_site[i] and site_lists[i] are the same list.
    let times: Vec<f64> = run.site_lists.iter().map(|s| secs(s.t_ns)).collect();
    let e_live = |from: f64, to: f64| {
        run.raw_site
            .iter()
            .zip(&times)
            .filter(|(_, t)| (from..to).contains(*t))
            .map(|(s, _)| s.rigs_live & bit_e != 0)
            .collect::<Vec<_>>()
    };
    // While its bridge is down, rig e drops out of the site (after the 1 s liveness window) ...
    let down = e_live(bk + 1.1, br);
    assert!(
        !down.is_empty() && down.iter().all(|l| !l),
        "rig e still live during its outage"
    );
    // ... and contributes again after the restart, before the router outage.
    assert!(
        e_live(br + 1.5, rk).iter().any(|l| *l),
        "rig e never came back"
    );
    // After the router restart both rigs are live again.
    assert!(
        e_live(rr + 2.0, SECONDS).iter().any(|l| *l),
        "no data after the router restart"
    );
    let rig_tracks_after = run
        .raw_site
        .iter()
        .zip(&times)
        .filter(|(_, t)| **t > rr + 2.0)
        .any(|(s, _)| s.as_slice().iter().any(|t| t.rigs & bit_e != 0));
    assert!(
        rig_tracks_after,
        "no site track carries rig e after the router restart"
    );
    // Global ids across each outage: objects in view before and after keep the dominant id.
    let ids = site_ids(&run, 2.0, SECONDS - 0.5);
    let mut checked = 0;
    for (gt_id, frames) in &ids {
        for (from, to) in [(bk, br), (rk, rr)] {
            let before: Vec<(u64, Option<u64>)> = frames
                .iter()
                .copied()
                .filter(|(f, _)| (from - 1.0..from).contains(&secs(*f as i64 * period)))
                .collect();
            // From 1 s after the restart: the bridge or router reconnects, and a duplicate
            // global track that a re-associated rig track may start is merged into the older
            // id within `merge_updates` (on seed 3, object 9 is occluded by a passing car at
            // 8.1 s and carries a transient second id until the merge at 8.9 s).
            let after: Vec<(u64, Option<u64>)> = frames
                .iter()
                .copied()
                .filter(|(f, _)| (to + 1.0..to + 2.0).contains(&secs(*f as i64 * period)))
                .collect();
            let (Some((gb, nb, mb)), Some((ga, na, ma))) = (dominant(&before), dominant(&after))
            else {
                continue;
            };
            if mb < 20 || ma < 20 || nb < mb * 8 / 10 || na < ma * 8 / 10 {
                eprintln!(
                    "object {gt_id} across the outage at {from} s: not tracked steadily \
                     (before id {gb} {nb}/{mb} of {} frames, after id {ga} {na}/{ma} of {})",
                    before.len(),
                    after.len()
                );
                continue; // not tracked steadily on one side: nothing to compare
            }
            eprintln!("object {gt_id} across the outage at {from} s: id {gb} before, {ga} after");
            assert_eq!(
                gb, ga,
                "object {gt_id}: global id changed across the outage at {from} s"
            );
            checked += 1;
        }
    }
    assert!(
        checked >= 2,
        "only {checked} object/outage pairs were tracked on both sides"
    );
    // The fleet coasted objects while a rig was away.
    let coasting = run
        .site_lists
        .iter()
        .filter(|s| (bk..br).contains(&secs(s.t_ns)) || (rk..rr).contains(&secs(s.t_ns)))
        .any(|s| s.objects.iter().any(|o| o.3));
    assert!(coasting, "no coasting site track during the outages");
}
