//! `rcmot bench ipc`: publish→receive latency of a RadCube-sized `[C32]` sample over iceoryx2
//! between two pinned processes, and of the same payload copied through a Unix domain socket, in
//! the same run; plus a small payload to show that the shared-memory hop does not depend on size.
//!
//! One hop = sender stamps `CLOCK_MONOTONIC` into the header right before `send()` (the payload
//! is already in the loaned sample, as in `radar_fft`) → receiver wakes on its Listener, takes
//! the sample, touches (checks) the first and the last element and stamps again. For the socket
//! the sender stamps, then `write_all`s header + payload; the receiver `read_exact`s it into its
//! own buffer and touches first/last. Each hop is acknowledged before the next one starts, so
//! nothing queues. The receiver is this executable re-started with a hidden `--role`.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use rcmot_ipc::{Inbox, IpcNode, SlicePublisher, SliceSubscriber, ValuePublisher, ValueSubscriber};
use shm_types::{C32, RadCubeHeader, ServiceSizing, monotonic_ns};

/// Arguments of `rcmot bench ipc`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Payload sizes in bytes (rounded down to whole C32 elements); default: 512 B, one ADC
    /// frame (768 KiB) and one default RadCube (32 MiB).
    #[arg(long, value_delimiter = ',', default_values_t = [512usize, 786_432, 33_554_432])]
    sizes: Vec<usize>,
    /// Measured hops per size and transport (after the warm-up).
    #[arg(long, default_value_t = 2000)]
    iterations: u32,
    /// Measured hops per size over the Unix socket (slower, 32 MiB copies).
    #[arg(long, default_value_t = 500)]
    socket_iterations: u32,
    /// Un-measured hops first.
    #[arg(long, default_value_t = 50)]
    warmup: u32,
    /// Pause between hops in microseconds (a sensor does not send back to back).
    #[arg(long, default_value_t = 200)]
    gap_us: u64,
    /// Core of the sender (this process).
    #[arg(long, default_value_t = 0)]
    sender_core: usize,
    /// Core of the receiver process.
    #[arg(long, default_value_t = 1)]
    receiver_core: usize,
    /// Skip the Unix-socket comparison.
    #[arg(long)]
    no_socket: bool,
    /// Internal: run as the receiver (`shm` or `uds`).
    #[arg(long, hide = true)]
    role: Option<String>,
    /// Internal: namespace / socket path / histogram output of the receiver.
    #[arg(long, hide = true)]
    endpoint: Option<String>,
    /// Internal: receiver's histogram file.
    #[arg(long, hide = true)]
    hist_out: Option<PathBuf>,
    /// Internal: payload elements for the receiver.
    #[arg(long, hide = true, default_value_t = 0)]
    elements: usize,
    /// Internal: hops the receiver expects (warm-up included).
    #[arg(long, hide = true, default_value_t = 0)]
    total: u32,
}

const DATA: &str = "bench/ipc/data";
const ACK: &str = "bench/ipc/ack";
/// Sizing of the benchmark's data service: one subscriber, one sample in flight.
const DATA_SIZING: ServiceSizing = ServiceSizing {
    max_publishers: 1,
    max_subscribers: 1,
    subscriber_max_buffer_size: 1,
    subscriber_max_borrowed_samples: 1,
    history_size: 0,
    max_loaned_samples: 1,
    max_nodes: 2,
};
const ACK_SIZING: ServiceSizing = ServiceSizing {
    max_publishers: 1,
    max_subscribers: 1,
    subscriber_max_buffer_size: 4,
    subscriber_max_borrowed_samples: 1,
    history_size: 0,
    max_loaned_samples: 1,
    max_nodes: 2,
};
const HOP_TIMEOUT: Duration = Duration::from_secs(5);

fn new_hist() -> Result<Histogram<u64>> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).context("creating histogram")
}

fn pin(core: usize) {
    if let Err(e) = rcmot_ipc::pin_to_core(core) {
        tracing::warn!(error = %e, "not pinned");
    }
}

fn write_hist(h: &Histogram<u64>, path: &Path) -> Result<()> {
    let mut buf = Vec::new();
    V2Serializer::new()
        .serialize(h, &mut buf)
        .map_err(|e| anyhow::anyhow!("serializing histogram: {e:?}"))?;
    std::fs::write(path, buf).with_context(|| format!("writing {}", path.display()))
}

fn read_hist(path: &Path) -> Result<Histogram<u64>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Deserializer::new()
        .deserialize(&mut std::io::Cursor::new(bytes))
        .map_err(|e| anyhow::anyhow!("decoding histogram {}: {e:?}", path.display()))
}

fn marker(i: u32, last: bool) -> C32 {
    C32::new(i as f32, if last { -1.0 } else { 1.0 })
}

/// Runs the benchmark (or the receiver role).
pub fn run(args: Args) -> Result<()> {
    match args.role.as_deref() {
        Some("shm") => return shm_receiver(&args),
        Some("uds") => return uds_receiver(&args),
        Some(other) => bail!("unknown --role {other}"),
        None => {}
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "rcmot bench ipc: sender on core {}, receiver on core {} ({} cores), {} + {} hops per size, gap {} µs",
        args.sender_core, args.receiver_core, cores, args.warmup, args.iterations, args.gap_us
    );
    pin(args.sender_core);
    let mut rows = Vec::new();
    for &bytes in &args.sizes {
        let elements = (bytes / std::mem::size_of::<C32>()).max(1);
        let shm = run_shm(&args, elements)?;
        rows.push(("iceoryx2", elements * 8, shm));
        if !args.no_socket {
            let uds = run_uds(&args, elements)?;
            rows.push(("unix-socket", elements * 8, uds));
        }
    }
    print_table(&rows);
    Ok(())
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn print_table(rows: &[(&str, usize, Histogram<u64>)]) {
    println!();
    println!(
        "{:<12} {:>12} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "transport", "bytes", "n", "p50 µs", "p99 µs", "p99.9 µs", "max µs"
    );
    for (t, b, h) in rows {
        println!(
            "{:<12} {:>12} {:>8} {:>10.1} {:>10.1} {:>10.1} {:>10.1}",
            t,
            b,
            h.len(),
            us(h.value_at_quantile(0.5)),
            us(h.value_at_quantile(0.99)),
            us(h.value_at_quantile(0.999)),
            us(h.max())
        );
    }
    let find = |t: &str, b: usize| rows.iter().find(|r| r.0 == t && r.1 == b).map(|r| &r.2);
    let largest = rows.iter().map(|r| r.1).max().unwrap_or(0);
    let smallest = rows.iter().map(|r| r.1).min().unwrap_or(0);
    println!();
    if let (Some(s), Some(u)) = (find("iceoryx2", largest), find("unix-socket", largest)) {
        println!(
            "{largest} B: unix-socket / iceoryx2 = {:.0}× at p50, {:.0}× at p99",
            u.value_at_quantile(0.5) as f64 / s.value_at_quantile(0.5).max(1) as f64,
            u.value_at_quantile(0.99) as f64 / s.value_at_quantile(0.99).max(1) as f64
        );
    }
    if let (Some(big), Some(small)) = (find("iceoryx2", largest), find("iceoryx2", smallest))
        && largest != smallest
    {
        println!(
            "iceoryx2 {largest} B / {smallest} B = {:.2}× at p50, {:.2}× at p99 (size independence)",
            big.value_at_quantile(0.5) as f64 / small.value_at_quantile(0.5).max(1) as f64,
            big.value_at_quantile(0.99) as f64 / small.value_at_quantile(0.99).max(1) as f64
        );
    }
}

struct Receiver {
    child: Option<Child>,
}

impl Receiver {
    fn spawn(
        args: &Args,
        role: &str,
        endpoint: &str,
        hist: &Path,
        elements: usize,
        total: u32,
    ) -> Result<Self> {
        let exe = std::env::current_exe().context("locating the rcmot executable")?;
        let child = Command::new(exe)
            .args(["bench", "ipc", "--role", role, "--endpoint", endpoint])
            .arg("--hist-out")
            .arg(hist)
            .args([
                "--elements",
                &elements.to_string(),
                "--total",
                &total.to_string(),
            ])
            .args(["--receiver-core", &args.receiver_core.to_string()])
            .args(["--warmup", &args.warmup.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting the receiver process")?;
        Ok(Self { child: Some(child) })
    }

    fn finish(mut self) -> Result<()> {
        let Some(mut c) = self.child.take() else {
            return Ok(());
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(s) = c.try_wait()? {
                if s.success() {
                    return Ok(());
                }
                bail!("receiver exited with {s}");
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                bail!("receiver did not exit");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn hist_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("rcmot-bench-ipc-{}-{tag}.hgrm", std::process::id()))
}

fn run_shm(args: &Args, elements: usize) -> Result<Histogram<u64>> {
    let ns = format!("bipc-{}-{}", std::process::id(), elements);
    let total = args.warmup + args.iterations;
    let hist = hist_path(&format!("shm-{elements}"));
    {
        let node = IpcNode::new("bench_ipc_tx", &ns)?;
        let data: SlicePublisher<C32, RadCubeHeader> =
            SlicePublisher::open(&node, DATA, &DATA_SIZING, elements)?;
        let ack: ValueSubscriber<shm_types::FrameHeader> =
            ValueSubscriber::open(&node, ACK, &ACK_SIZING)?;
        let ack_inbox = Inbox::open(&node, &[ACK])?;
        let rx = Receiver::spawn(args, "shm", &ns, &hist, elements, total)?;
        // wait for the receiver's ready ack (seq u64::MAX)
        wait_ack(&ack, &ack_inbox, u64::MAX)?;
        for i in 0..total {
            let mut loan = data.loan(elements)?;
            let (h, p) = loan.parts_mut();
            // the payload is produced before the clock starts, as in radar_fft
            if let Some(f) = p.first_mut() {
                *f = marker(i, false);
            }
            if let Some(l) = p.last_mut() {
                *l = marker(i, true);
            }
            *h = RadCubeHeader::default();
            h.frame.seq = i as u64;
            h.frame.t_capture_ns = monotonic_ns();
            loan.send()?;
            wait_ack(&ack, &ack_inbox, i as u64)?;
            spin_gap(args.gap_us);
        }
        rx.finish()?;
    }
    // SAFETY: both processes of the namespace have exited / dropped their nodes.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(&ns) };
    let h = read_hist(&hist)?;
    let _ = std::fs::remove_file(&hist);
    Ok(h)
}

fn spin_gap(gap_us: u64) {
    if gap_us > 0 {
        std::thread::sleep(Duration::from_micros(gap_us));
    }
}

fn wait_ack(ack: &ValueSubscriber<shm_types::FrameHeader>, inbox: &Inbox, seq: u64) -> Result<()> {
    let deadline = Instant::now() + HOP_TIMEOUT;
    loop {
        while let Some(a) = ack.receive()? {
            if a.seq == seq {
                return Ok(());
            }
        }
        if Instant::now() > deadline {
            bail!("no ack for hop {seq} within {HOP_TIMEOUT:?}");
        }
        inbox.wait(Duration::from_millis(50))?;
    }
}

fn shm_receiver(args: &Args) -> Result<()> {
    pin(args.receiver_core);
    let ns = args.endpoint.clone().context("--endpoint")?;
    let hist_out = args.hist_out.clone().context("--hist-out")?;
    let node = IpcNode::new("bench_ipc_rx", &ns)?;
    let data: SliceSubscriber<C32, RadCubeHeader> =
        SliceSubscriber::open(&node, DATA, &DATA_SIZING)?;
    let inbox = Inbox::open(&node, &[DATA])?;
    let ack: ValuePublisher<shm_types::FrameHeader> =
        ValuePublisher::open(&node, ACK, &ACK_SIZING)?;
    let mut h = new_hist()?;
    let send_ack = |seq: u64| -> Result<()> {
        let mut l = ack.loan()?;
        l.payload_mut().seq = seq;
        l.send()?;
        Ok(())
    };
    send_ack(u64::MAX)?;
    let mut got = 0u32;
    let deadline_per_hop = HOP_TIMEOUT;
    let mut last = Instant::now();
    while got < args.total {
        inbox.wait(Duration::from_millis(50))?;
        while let Some(s) = data.receive()? {
            let p = s.payload();
            let i = s.header().frame.seq as u32;
            let ok = p.len() == args.elements
                && p.first() == Some(&marker(i, false))
                && p.last() == Some(&marker(i, true));
            let t = monotonic_ns();
            if !ok {
                bail!("hop {i}: payload markers wrong");
            }
            if got >= args.warmup {
                h.saturating_record(t.saturating_sub(s.header().frame.t_capture_ns).max(1));
            }
            drop(s);
            send_ack(i as u64)?;
            got += 1;
            last = Instant::now();
        }
        if last.elapsed() > deadline_per_hop {
            bail!("receiver: no data for {deadline_per_hop:?}");
        }
    }
    write_hist(&h, &hist_out)
}

fn run_uds(args: &Args, elements: usize) -> Result<Histogram<u64>> {
    let total = args.warmup + args.socket_iterations;
    let path = std::env::temp_dir().join(format!("rcmot-bench-ipc-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener =
        UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
    let hist = hist_path(&format!("uds-{elements}"));
    let endpoint = path.display().to_string();
    let rx = Receiver::spawn(args, "uds", &endpoint, &hist, elements, total)?;
    let (mut sock, _) = listener.accept().context("accepting the receiver")?;
    let _ = std::fs::remove_file(&path);
    sock.set_read_timeout(Some(HOP_TIMEOUT))?;
    let mut payload = vec![0u8; elements * 8];
    let mut ack = [0u8; 1];
    for i in 0..total {
        // produce the payload before the clock starts
        let first = marker(i, false);
        let last = marker(i, true);
        payload[..4].copy_from_slice(&first.re.to_le_bytes());
        payload[4..8].copy_from_slice(&first.im.to_le_bytes());
        let n = payload.len();
        payload[n - 8..n - 4].copy_from_slice(&last.re.to_le_bytes());
        payload[n - 4..].copy_from_slice(&last.im.to_le_bytes());
        let t = monotonic_ns();
        let mut header = [0u8; 16];
        header[..8].copy_from_slice(&t.to_le_bytes());
        header[8..12].copy_from_slice(&i.to_le_bytes());
        sock.write_all(&header)?;
        sock.write_all(&payload)?;
        sock.read_exact(&mut ack)
            .context("waiting for the socket ack")?;
        spin_gap(args.gap_us);
    }
    drop(sock);
    rx.finish()?;
    let h = read_hist(&hist)?;
    let _ = std::fs::remove_file(&hist);
    Ok(h)
}

fn uds_receiver(args: &Args) -> Result<()> {
    pin(args.receiver_core);
    let path = args.endpoint.clone().context("--endpoint")?;
    let hist_out = args.hist_out.clone().context("--hist-out")?;
    let mut sock = UnixStream::connect(&path).with_context(|| format!("connecting {path}"))?;
    sock.set_read_timeout(Some(HOP_TIMEOUT))?;
    let mut buf = vec![0u8; args.elements * 8];
    let mut header = [0u8; 16];
    let mut h = new_hist()?;
    for n in 0..args.total {
        sock.read_exact(&mut header)?;
        sock.read_exact(&mut buf)?;
        let mut t_send = [0u8; 8];
        t_send.copy_from_slice(&header[..8]);
        let mut iv = [0u8; 4];
        iv.copy_from_slice(&header[8..12]);
        let i = u32::from_le_bytes(iv);
        let f = f32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]);
        let l = buf.len();
        let li = f32::from_le_bytes([buf[l - 4], buf[l - 3], buf[l - 2], buf[l - 1]]);
        let t = monotonic_ns();
        if f != i as f32 || li != -1.0 {
            bail!("socket hop {i}: payload markers wrong");
        }
        if n >= args.warmup {
            h.saturating_record(t.saturating_sub(u64::from_le_bytes(t_send)).max(1));
        }
        sock.write_all(&[1])?;
    }
    write_hist(&h, &hist_out)
}
