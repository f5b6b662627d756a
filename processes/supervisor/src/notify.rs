//! systemd's notify protocol (`sd_notify(3)`), the few lines of it the supervisor needs: one
//! datagram per state change on the Unix socket named by `NOTIFY_SOCKET` (a path, or `@name` for
//! the abstract namespace), and watchdog pings at half of `WATCHDOG_USEC`.
//!
//! ```no_run
//! let mut n = rcmot_supervisor::notify::SdNotify::from_env();
//! n.ready();
//! loop {
//!     n.watchdog_if_due(std::time::Instant::now());
//!     # break;
//! }
//! n.stopping();
//! ```
//!
//! Without `NOTIFY_SOCKET` every call is a no-op. A failed send is logged at debug level and
//! otherwise ignored (systemd then times the service out, which is the point of the watchdog).

use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::{Duration, Instant};

/// The supervisor's connection to systemd (or nothing).
#[derive(Debug)]
pub struct SdNotify {
    target: Option<(UnixDatagram, SocketAddr)>,
    watchdog_period: Option<Duration>,
    next_ping: Option<Instant>,
    pings: u64,
}

/// Socket address of a `NOTIFY_SOCKET` value (`/path` or `@abstract`).
fn address(value: &str) -> std::io::Result<SocketAddr> {
    if let Some(name) = value.strip_prefix('@') {
        use std::os::linux::net::SocketAddrExt;
        SocketAddr::from_abstract_name(name.as_bytes())
    } else {
        SocketAddr::from_pathname(value)
    }
}

/// The watchdog ping period: half of `WATCHDOG_USEC`, when it is set for this process
/// (`WATCHDOG_PID` absent or equal to `pid`).
pub fn watchdog_period(
    usec: Option<&str>,
    watchdog_pid: Option<&str>,
    pid: u32,
) -> Option<Duration> {
    if let Some(p) = watchdog_pid
        && p.trim().parse::<u32>().ok() != Some(pid)
    {
        return None;
    }
    let usec: u64 = usec?.trim().parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec / 2))
}

impl SdNotify {
    /// From `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID`.
    pub fn from_env() -> Self {
        let socket = std::env::var("NOTIFY_SOCKET")
            .ok()
            .filter(|s| !s.is_empty());
        let target = socket.and_then(|s| {
            let addr = address(&s)
                .map_err(|e| tracing::warn!("NOTIFY_SOCKET={s:?} is not usable: {e}"))
                .ok()?;
            let sock = UnixDatagram::unbound()
                .map_err(|e| tracing::warn!("cannot create the notify socket: {e}"))
                .ok()?;
            Some((sock, addr))
        });
        let watchdog_period = target.as_ref().and_then(|_| {
            watchdog_period(
                std::env::var("WATCHDOG_USEC").ok().as_deref(),
                std::env::var("WATCHDOG_PID").ok().as_deref(),
                std::process::id(),
            )
        });
        Self {
            target,
            watchdog_period,
            next_ping: None,
            pings: 0,
        }
    }

    /// True when `NOTIFY_SOCKET` was set and usable.
    pub fn enabled(&self) -> bool {
        self.target.is_some()
    }

    /// Watchdog pings sent so far.
    pub fn pings(&self) -> u64 {
        self.pings
    }

    fn send(&self, msg: &str) {
        if let Some((sock, addr)) = &self.target
            && let Err(e) = sock.send_to_addr(msg.as_bytes(), addr)
        {
            tracing::debug!("sd_notify {msg:?}: {e}");
        }
    }

    /// `READY=1`: every child is started. Starts the watchdog schedule.
    pub fn ready(&mut self) {
        self.send(&format!(
            "READY=1\nSTATUS=running\nMAINPID={}",
            std::process::id()
        ));
        if let Some(p) = self.watchdog_period {
            self.send("WATCHDOG=1");
            self.pings += 1;
            self.next_ping = Some(Instant::now() + p);
        }
    }

    /// `WATCHDOG=1` when half of `WATCHDOG_USEC` passed since the last ping.
    pub fn watchdog_if_due(&mut self, now: Instant) {
        if let (Some(p), Some(at)) = (self.watchdog_period, self.next_ping)
            && now >= at
        {
            self.send("WATCHDOG=1");
            self.pings += 1;
            self.next_ping = Some(now + p);
        }
    }

    /// `STOPPING=1`: shutdown begins.
    pub fn stopping(&mut self) {
        self.send("STOPPING=1\nSTATUS=stopping");
        self.next_ping = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_period_is_half_and_honours_the_pid() {
        assert_eq!(
            watchdog_period(Some("2000000"), None, 7),
            Some(Duration::from_secs(1))
        );
        assert_eq!(
            watchdog_period(Some("2000000"), Some("7"), 7),
            Some(Duration::from_secs(1))
        );
        assert_eq!(watchdog_period(Some("2000000"), Some("8"), 7), None);
        assert_eq!(watchdog_period(Some("x"), None, 7), None);
        assert_eq!(watchdog_period(Some("0"), None, 7), None);
        assert_eq!(watchdog_period(None, None, 7), None);
    }

    #[test]
    fn messages_reach_an_abstract_socket() {
        use std::os::linux::net::SocketAddrExt;
        let name = format!("rcmot-notify-unit-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let server = UnixDatagram::bind_addr(&addr).unwrap();
        server
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let mut n = SdNotify {
            target: Some((
                UnixDatagram::unbound().unwrap(),
                address(&format!("@{name}")).unwrap(),
            )),
            watchdog_period: Some(Duration::ZERO),
            next_ping: None,
            pings: 0,
        };
        n.ready();
        n.watchdog_if_due(Instant::now() + Duration::from_millis(1));
        n.stopping();
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        for _ in 0..4 {
            let len = server.recv(&mut buf).unwrap();
            got.push(String::from_utf8_lossy(&buf[..len]).into_owned());
        }
        assert!(got[0].starts_with("READY=1"), "{got:?}");
        assert_eq!(got[1], "WATCHDOG=1");
        assert_eq!(got[2], "WATCHDOG=1");
        assert!(got[3].starts_with("STOPPING=1"), "{got:?}");
        assert_eq!(n.pings(), 2);
    }
}
