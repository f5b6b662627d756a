//! `rcmot-bridge --config bridge.toml`: exports a rig's iceoryx2 services to Zenoh, imports a
//! remote rig's into local iceoryx2 services, or runs the site's Zenoh router, as the config's
//! `[bridge] direction` says (docs/fleet.md).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_bridge::export::ExportSide;
use rcmot_bridge::import::ImportSide;
use rcmot_bridge::net::{Receiver, Sender};
use rcmot_bridge::{BridgeConfig, Direction, Pool, max_message_len};
use rcmot_ipc::{CommonArgs, ProcessContext};

/// Zenoh bridge process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-bridge", version)]
struct Args {
    /// The bridge config (`[bridge]`, `[zenoh]`).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg: BridgeConfig = rcmot_config::load(&args.config)?;
    match cfg.bridge.direction {
        Direction::Router => router(&cfg, &args.common),
        Direction::Export => export(&cfg, &args.common),
        Direction::Import => import(&cfg, &args.common),
    }
}

/// Runs a Zenoh router until SIGINT/SIGTERM. It is an rcmot process like the others (a node in
/// the namespace, telemetry heartbeat), so the supervisor's stall watch and shutdown apply.
fn router(cfg: &BridgeConfig, common: &CommonArgs) -> Result<()> {
    let mut ctx = ProcessContext::start("zenoh_router", common)?;
    let session = rcmot_net::session::open(&cfg.zenoh).context("starting the zenoh router")?;
    tracing::info!(listen = ?cfg.zenoh.listen, "zenoh router up");
    while ctx.running() {
        std::thread::sleep(ctx.wait_timeout().min(Duration::from_millis(50)));
        ctx.telemetry.counters.processed += 1;
    }
    drop(session);
    tracing::info!("zenoh router stopped");
    ctx.finish();
    Ok(())
}

fn export(cfg: &BridgeConfig, common: &CommonArgs) -> Result<()> {
    let b = &cfg.bridge;
    let channels = cfg.channels();
    let mut ctx = ProcessContext::start("bridge", common)?;
    let pool = Pool::new(b.queue_samples, max_message_len());
    let mut side = ExportSide::open(
        &ctx.node,
        &b.site,
        &b.rig,
        &channels,
        pool.clone(),
        b.clock_offset_ms,
    )
    .context("subscribing the exported services")?;
    let session = rcmot_net::session::open(&cfg.zenoh)?;
    let sender = Sender::start(
        &session,
        &b.site,
        &b.rig,
        &channels,
        pool,
        b.clock_offset_ms,
    )?;
    tracing::info!(site = %b.site, rig = %b.rig, channels = ?channels, "exporting");
    let period = Duration::from_millis(b.health_period_ms);
    let mut next_health = Instant::now() + period;
    let side_channels = side.channels();
    while ctx.running() {
        side.step(ctx.wait_timeout());
        let (received, dropped, _) = side.totals();
        let c = &mut ctx.telemetry.counters;
        c.received = received;
        c.processed = received - dropped;
        c.dropped_overflow = dropped;
        if Instant::now() >= next_health {
            next_health += period;
            let published = sender.published(&side_channels);
            let mut hist = sender
                .stats
                .bridge_hop
                .lock()
                .ok()
                .and_then(|mut g| g.take());
            if let Some(h) = hist.as_mut() {
                side.queue_health(&published, h);
            }
            if let (Some(h), Ok(mut g)) = (hist, sender.stats.bridge_hop.lock()) {
                *g = Some(h);
            }
        }
    }
    side.drain();
    let published = sender.published(&side_channels);
    sender.stop();
    let (received, dropped, missed) = side.totals();
    tracing::info!(
        received,
        dropped_queue = dropped,
        missed_upstream = missed,
        published = published.iter().sum::<u64>(),
        "export bridge stopped"
    );
    drop(session);
    ctx.finish();
    Ok(())
}

fn import(cfg: &BridgeConfig, common: &CommonArgs) -> Result<()> {
    let b = &cfg.bridge;
    let channels = cfg.channels();
    let mut ctx = ProcessContext::start("bridge", common)?;
    let pool = Pool::new(b.queue_samples, max_message_len());
    let mut side = ImportSide::open(&ctx.node, &channels).context("opening the local services")?;
    let session = rcmot_net::session::open(&cfg.zenoh)?;
    let receiver = Receiver::start(&session, &b.site, &b.rig, &channels, pool.clone())?;
    tracing::info!(site = %b.site, rig = %b.rig, channels = ?channels, namespace = %common.namespace(), "importing");
    while ctx.running() {
        if let Some(m) = pool.recv(ctx.wait_timeout()) {
            side.publish(m.channel, &m.bytes);
            pool.give_back(m.bytes);
        }
        let c = &mut ctx.telemetry.counters;
        c.received = receiver.received.load(std::sync::atomic::Ordering::Relaxed);
        c.dropped_overflow = receiver.dropped.load(std::sync::atomic::Ordering::Relaxed);
        c.processed = side.published;
        c.rejected = side.refused;
        c.errors = side.errors;
    }
    drop(receiver);
    let h = &side.hop;
    tracing::info!(
        published = side.published,
        refused = side.refused,
        dropped = ctx.telemetry.counters.dropped_overflow,
        hop_p50_us = h.value_at_quantile(0.5) as f64 * 1e-3,
        hop_p99_us = h.value_at_quantile(0.99) as f64 * 1e-3,
        hop_max_us = h.max() as f64 * 1e-3,
        "import bridge stopped"
    );
    drop(session);
    ctx.finish();
    Ok(())
}
