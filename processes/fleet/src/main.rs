//! `rcmot-fleet --config fleet.toml`: the site picture. Subscribes to every rig's fusion tracks
//! and health on Zenoh (`rcmot/<site>/*/tracks/fusion`), runs the [`FleetTracker`] every
//! `update_period_ms`, and publishes the site tracks on Zenoh (`rcmot/<site>/fleet/site/tracks`)
//! and on the local iceoryx2 service `site/tracks` (docs/fleet.md).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_fleet::{FleetConfig, FleetTracker};
use rcmot_ipc::{CommonArgs, ProcessContext, ValuePublisher};
use rcmot_net::health::RigHealth;
use rcmot_net::{Channel, keys, wire};
use shm_types::{ServiceSizing, SiteTracks, Tracks, service_names as names, wall_ns};
use zenoh::Wait;

/// Fleet process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-fleet", version)]
struct Args {
    /// The fleet config (`[fleet]`, `[[rigs]]`, `[zenoh]`).
    #[arg(long)]
    config: PathBuf,
    /// Messages in flight between Zenoh's threads and the tracker; more are dropped (counted).
    #[arg(long, default_value_t = 256)]
    queue_messages: usize,
    #[command(flatten)]
    common: CommonArgs,
}

struct Inbound {
    rig: usize,
    channel: Channel,
    t_rx_ns: u64,
    bytes: Vec<u8>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg: FleetConfig = rcmot_config::load(&args.config)?;
    let site = cfg.fleet.site.clone();
    let mut ctx = ProcessContext::start("fleet", &args.common)?;
    let h_update = ctx.telemetry.latency.register("update")?;
    let h_age = ctx.telemetry.latency.register("age")?;
    let publisher: ValuePublisher<SiteTracks> =
        ValuePublisher::open(&ctx.node, names::SITE_TRACKS, &ServiceSizing::SITE_TRACKS)
            .context("opening the site tracks service")?;
    let session = rcmot_net::session::open(&cfg.zenoh)?;
    let zpub = session
        .declare_publisher(keys::site_tracks_key(&site))
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the site tracks publisher: {e}"))?;

    let n = args.queue_messages.max(4);
    let buf_len = wire::max_message_len::<Tracks>().max(16 * 1024);
    let (free_tx, free_rx) = crossbeam_channel::bounded::<Vec<u8>>(n);
    let (full_tx, full_rx) = crossbeam_channel::bounded::<Inbound>(n);
    for _ in 0..n {
        let _ = free_tx.try_send(Vec::with_capacity(buf_len));
    }
    let dropped = Arc::new(AtomicU64::new(0));
    let rig_names: Vec<String> = cfg.rigs.iter().map(|r| r.name.clone()).collect();
    let mut subs = Vec::new();
    for channel in [Channel::TracksFusion, Channel::Health] {
        let free_back = free_tx.clone();
        let (free_rx, full_tx, dropped, rig_names, site) = (
            free_rx.clone(),
            full_tx.clone(),
            dropped.clone(),
            rig_names.clone(),
            site.clone(),
        );
        let key = keys::all_rigs_key(&site, channel);
        let s = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let t_rx_ns = wall_ns();
                let Some(rig) = keys::rig_of(sample.key_expr().as_str(), &site)
                    .and_then(|r| rig_names.iter().position(|n| n == r))
                else {
                    return; // a rig this site's config does not list
                };
                let bytes = sample.payload().to_bytes();
                let Ok(mut buf) = free_rx.try_recv() else {
                    dropped.fetch_add(1, Ordering::Relaxed);
                    return;
                };
                if bytes.len() > buf.capacity() {
                    // Larger than any rcmot message: refused without allocating.
                    dropped.fetch_add(1, Ordering::Relaxed);
                    let _ = free_back.try_send(buf);
                    return;
                }
                buf.extend_from_slice(&bytes);
                if let Err(e) = full_tx.try_send(Inbound {
                    rig,
                    channel,
                    t_rx_ns,
                    bytes: buf,
                }) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                    let mut b = e.into_inner().bytes;
                    b.clear();
                    let _ = free_back.try_send(b);
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing {key}: {e}"))?;
        subs.push(s);
    }
    tracing::info!(%site, rigs = ?rig_names, "fleet running");

    let mut tracker = FleetTracker::new(cfg.fleet.clone(), &cfg.rigs);
    let mut scratch = Box::new(Tracks::EMPTY);
    let mut wire_buf = Vec::with_capacity(wire::max_message_len::<SiteTracks>());
    let period_ns = cfg.fleet.update_period_ms * 1_000_000;
    let mut next_update = wall_ns() + period_ns;
    let mut next_status = wall_ns() + 1_000_000_000;
    let mut refused = 0u64;
    let mut refused_logged = vec![false; rig_names.len()];
    let mut health: Vec<Option<RigHealth>> = vec![None; rig_names.len()];
    let mut newest_stamp = 0u64;
    while ctx.running() {
        let now = wall_ns();
        let wait = Duration::from_nanos(next_update.saturating_sub(now)).min(ctx.wait_timeout());
        if let Ok(m) = full_rx.recv_timeout(wait) {
            match m.channel {
                Channel::Health => match RigHealth::parse(&m.bytes) {
                    Ok(h) => health[m.rig] = Some(h),
                    Err(e) => tracing::debug!(rig = %rig_names[m.rig], "{e}"),
                },
                _ => match wire::decode(&m.bytes, &mut *scratch) {
                    Ok(env) => {
                        ctx.telemetry.counters.received += 1;
                        let stamp = scratch
                            .t_update_ns
                            .saturating_add_signed(env.clock_offset_ns);
                        newest_stamp = newest_stamp.max(stamp);
                        tracker.on_tracks(m.rig, &scratch, stamp, m.t_rx_ns);
                    }
                    Err(e) => {
                        refused += 1;
                        ctx.telemetry.counters.rejected = refused;
                        if !refused_logged[m.rig] {
                            refused_logged[m.rig] = true;
                            tracing::warn!(rig = %rig_names[m.rig], "refused: {e}");
                        }
                    }
                },
            }
            let _ = free_tx.try_send({
                let mut b = m.bytes;
                b.clear();
                b
            });
        }
        let now = wall_ns();
        if now >= next_update {
            next_update += period_ns;
            if next_update < now {
                next_update = now + period_ns;
            }
            let t0 = shm_types::monotonic_ns();
            match publisher.loan() {
                Ok(mut loan) => {
                    tracker.update(now, loan.payload_mut());
                    ctx.telemetry
                        .latency
                        .record(h_update, shm_types::monotonic_ns() - t0);
                    let site_list = loan.payload_mut();
                    let env = wire::Envelope {
                        seq: site_list.frame.seq,
                        t_sent_ns: wall_ns(),
                        clock_offset_ns: 0,
                    };
                    wire::encode(&*site_list, &env, &mut wire_buf);
                    if newest_stamp > 0 {
                        ctx.telemetry
                            .latency
                            .record(h_age, now.saturating_sub(newest_stamp));
                    }
                    if let Err(e) = loan.send() {
                        ctx.telemetry.counters.errors += 1;
                        tracing::warn!(error = %e, "publishing the site tracks failed");
                    }
                    if let Err(e) = zpub.put(wire_buf.as_slice()).wait() {
                        tracing::debug!(error = %e, "zenoh put of the site tracks failed");
                    }
                    ctx.telemetry.counters.processed += 1;
                    ctx.telemetry.counters.produced += 1;
                }
                Err(e) => rcmot_ipc::runtime::loan_failed(&mut ctx.telemetry, &e, 0),
            }
            ctx.telemetry.counters.dropped_overflow = dropped.load(Ordering::Relaxed);
        }
        if now >= next_status {
            next_status += 1_000_000_000;
            if let Some(path) = &cfg.status_file {
                write_status(
                    path,
                    &tracker,
                    &health,
                    dropped.load(Ordering::Relaxed),
                    refused,
                );
            }
        }
    }
    if let Some(path) = &cfg.status_file {
        write_status(
            path,
            &tracker,
            &health,
            dropped.load(Ordering::Relaxed),
            refused,
        );
    }
    drop(subs);
    drop(zpub);
    drop(session);
    tracing::info!(
        live_tracks = tracker.live_tracks(),
        refused,
        "fleet stopped"
    );
    ctx.finish();
    Ok(())
}

/// The status report (JSON), written to a temporary file and renamed.
fn write_status(
    path: &std::path::Path,
    tracker: &FleetTracker,
    health: &[Option<RigHealth>],
    dropped: u64,
    refused: u64,
) {
    let v = serde_json::json!({
        "t_wall_ns": wall_ns(),
        "live_tracks": tracker.live_tracks(),
        "dropped": dropped,
        "refused": refused,
        "rigs": tracker.status(),
        "health": health,
    });
    let tmp = path.with_extension("tmp");
    let ok = std::fs::write(&tmp, v.to_string()).and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = ok {
        tracing::warn!(path = %path.display(), error = %e, "writing the status file failed");
    }
}
