//! The TCP server: the embedded web page over HTTP and the Foxglove WebSocket protocol on the
//! same port, and the [`Hub`] that fans messages out to the connected clients.
//!
//! One accept thread, one thread per client (at most [`MAX_CLIENTS`]). The receive loop hands
//! every message to [`Hub::publish`], which `try_send`s it into each subscribed client's bounded
//! queue: a full queue (a slow browser, a stalled socket) drops the message and counts it, so
//! the receive loop never waits for a client. Encoding to JSON happens only for channels some
//! client subscribed to ([`Hub::wants`]).

use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::{Message, WebSocket};

use crate::foxglove::{self, Channel, ClientOp};

/// The page served at `/`.
pub const INDEX_HTML: &str = include_str!("../web/index.html");
/// Most clients served at once; further connections are refused with HTTP 503.
pub const MAX_CLIENTS: usize = 16;
/// Longest wait for a request's headers.
const HEADER_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest request head accepted.
const MAX_HEAD: usize = 16 * 1024;
/// Poll period of a client's socket for its subscribe / unsubscribe messages.
const CLIENT_READ_POLL: Duration = Duration::from_millis(5);
/// A write blocked this long counts the client as stalled for this message.
const CLIENT_WRITE_TIMEOUT: Duration = Duration::from_secs(2);

/// One message for the clients.
#[derive(Debug)]
pub struct Outgoing {
    /// Channel.
    pub channel: Channel,
    /// Log time (ns since the epoch).
    pub log_time_ns: u64,
    /// The JSON payload.
    pub payload: Vec<u8>,
}

#[derive(Debug)]
struct ClientSlot {
    id: u64,
    tx: Sender<Arc<Outgoing>>,
    mask: Arc<AtomicU32>,
}

/// Counters of the hub, cumulative.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct HubStats {
    /// Clients connected now.
    pub clients: usize,
    /// Clients that connected since start.
    pub connections: u64,
    /// Messages queued to clients.
    pub queued: u64,
    /// Messages dropped because a client's queue was full.
    pub dropped: u64,
}

/// Fans messages out to the connected clients' bounded queues.
#[derive(Debug)]
pub struct Hub {
    queue_len: usize,
    clients: Mutex<Vec<ClientSlot>>,
    wanted: AtomicU32,
    next_id: AtomicU64,
    queued: AtomicU64,
    dropped: AtomicU64,
}

impl Hub {
    /// A hub whose clients' queues hold `queue_len` messages each.
    pub fn new(queue_len: usize) -> Self {
        Self {
            queue_len: queue_len.max(1),
            clients: Mutex::new(Vec::new()),
            wanted: AtomicU32::new(0),
            next_id: AtomicU64::new(0),
            queued: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Vec<ClientSlot>> {
        // A client thread that panicked while holding the lock leaves a usable list.
        self.clients.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// True if some client subscribed to `channel`.
    pub fn wants(&self, channel: Channel) -> bool {
        self.wanted.load(Ordering::Relaxed) & (1 << channel.index()) != 0
    }

    /// Queues `payload` for every client subscribed to `channel`; full queues drop it.
    pub fn publish(&self, channel: Channel, log_time_ns: u64, payload: Vec<u8>) {
        let bit = 1 << channel.index();
        let msg = Arc::new(Outgoing {
            channel,
            log_time_ns,
            payload,
        });
        let clients = self.lock();
        for c in clients.iter() {
            if c.mask.load(Ordering::Relaxed) & bit == 0 {
                continue;
            }
            match c.tx.try_send(Arc::clone(&msg)) {
                Ok(()) => {
                    self.queued.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Full(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
                // The client thread is ending; it removes itself.
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }

    /// Current counters.
    pub fn stats(&self) -> HubStats {
        HubStats {
            clients: self.lock().len(),
            connections: self.next_id.load(Ordering::Relaxed),
            queued: self.queued.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }

    fn register(&self) -> Option<(u64, Receiver<Arc<Outgoing>>, Arc<AtomicU32>)> {
        let mut clients = self.lock();
        if clients.len() >= MAX_CLIENTS {
            return None;
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let (tx, rx) = crossbeam_channel::bounded(self.queue_len);
        let mask = Arc::new(AtomicU32::new(0));
        clients.push(ClientSlot {
            id,
            tx,
            mask: Arc::clone(&mask),
        });
        Some((id, rx, mask))
    }

    fn recompute_wanted(&self, clients: &[ClientSlot]) {
        let all = clients
            .iter()
            .fold(0, |m, c| m | c.mask.load(Ordering::Relaxed));
        self.wanted.store(all, Ordering::Relaxed);
    }

    fn masks_changed(&self) {
        let clients = self.lock();
        self.recompute_wanted(&clients);
    }

    fn remove(&self, id: u64) {
        let mut clients = self.lock();
        clients.retain(|c| c.id != id);
        self.recompute_wanted(&clients);
    }
}

/// What the server tells clients about itself (`serverInfo` metadata, also read by the page).
#[derive(Debug, Clone, Default)]
pub struct ServerInfo {
    /// Server name.
    pub name: String,
    /// Key-value metadata (`fov_deg`, `max_range_m`, `namespace`).
    pub metadata: Vec<(&'static str, String)>,
}

/// Errors of [`Server::start`].
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The listen address could not be bound.
    #[error("binding {addr}: {source}")]
    Bind {
        /// The address.
        addr: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Setting up the bound socket failed.
    #[error("configuring the listening socket: {0}")]
    Socket(std::io::Error),
}

/// The running server; [`Server::stop`] (or drop) ends it.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Server {
    /// Binds `listen` (e.g. `127.0.0.1:8765`; port 0 picks a free one) and starts serving.
    pub fn start(listen: &str, hub: Arc<Hub>, info: ServerInfo) -> Result<Self, ServerError> {
        let listener = TcpListener::bind(listen).map_err(|source| ServerError::Bind {
            addr: listen.to_owned(),
            source,
        })?;
        let addr = listener.local_addr().map_err(ServerError::Socket)?;
        listener
            .set_nonblocking(true)
            .map_err(ServerError::Socket)?;
        let stop = Arc::new(AtomicBool::new(false));
        let session = format!("{}", shm_types::wall_ns());
        let shared = Arc::new(Shared {
            hub,
            info,
            session,
            stop: Arc::clone(&stop),
        });
        let thread = std::thread::Builder::new()
            .name("viewer-accept".into())
            .spawn(move || accept_loop(listener, shared))
            .map_err(ServerError::Socket)?;
        Ok(Self {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting, tells the client threads to close, and joins the accept thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[derive(Debug)]
struct Shared {
    hub: Arc<Hub>,
    info: ServerInfo,
    session: String,
    stop: Arc<AtomicBool>,
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut clients: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let shared = Arc::clone(&shared);
                match std::thread::Builder::new()
                    .name("viewer-client".into())
                    .spawn(move || serve_connection(stream, peer, &shared))
                {
                    Ok(t) => clients.push(t),
                    Err(e) => tracing::warn!(error = %e, "cannot start a client thread"),
                }
                clients.retain(|t| !t.is_finished());
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!(error = %e, "accept failed");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    for t in clients {
        let _ = t.join();
    }
}

/// The request line and the headers the server looks at.
#[derive(Debug, Default, PartialEq, Eq)]
struct Head {
    method: String,
    path: String,
    upgrade_websocket: bool,
    len: usize,
}

/// Parses a request head (`bytes` up to and including the blank line).
fn parse_head(bytes: &[u8]) -> Option<Head> {
    let end = bytes.windows(4).position(|w| w == b"\r\n\r\n")? + 4;
    let text = std::str::from_utf8(&bytes[..end]).ok()?;
    let mut lines = text.split("\r\n");
    let mut first = lines.next()?.split(' ');
    let method = first.next()?.to_owned();
    let path = first.next()?.to_owned();
    let upgrade_websocket = lines.any(|l| {
        l.split_once(':').is_some_and(|(k, v)| {
            k.trim().eq_ignore_ascii_case("upgrade") && v.trim().eq_ignore_ascii_case("websocket")
        })
    });
    Some(Head {
        method,
        path,
        upgrade_websocket,
        len: end,
    })
}

/// Peeks at the request head without consuming it (the WebSocket handshake reads it again).
fn peek_head(stream: &TcpStream) -> Option<Head> {
    let deadline = Instant::now() + HEADER_TIMEOUT;
    let mut buf = vec![0u8; MAX_HEAD];
    loop {
        let n = stream.peek(&mut buf).ok()?;
        if n == 0 {
            return None;
        }
        if let Some(h) = parse_head(&buf[..n]) {
            return Some(h);
        }
        if n == buf.len() || Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn serve_connection(stream: TcpStream, peer: SocketAddr, shared: &Shared) {
    if stream.set_nonblocking(false).is_err()
        || stream.set_read_timeout(Some(HEADER_TIMEOUT)).is_err()
        || stream
            .set_write_timeout(Some(CLIENT_WRITE_TIMEOUT))
            .is_err()
    {
        return;
    }
    let _ = stream.set_nodelay(true);
    let Some(head) = peek_head(&stream) else {
        tracing::debug!(%peer, "no valid request head");
        return;
    };
    if head.upgrade_websocket {
        serve_websocket(stream, peer, shared);
    } else {
        serve_http(stream, &head);
    }
}

fn serve_http(mut stream: TcpStream, head: &Head) {
    let mut consumed = vec![0u8; head.len];
    if stream.read_exact(&mut consumed).is_err() {
        return;
    }
    let (status, ctype, body): (&str, &str, &[u8]) =
        match (head.method.as_str(), head.path.as_str()) {
            ("GET", "/" | "/index.html") => {
                ("200 OK", "text/html; charset=utf-8", INDEX_HTML.as_bytes())
            }
            ("GET", _) => ("404 Not Found", "text/plain", b"not found\n"),
            _ => ("405 Method Not Allowed", "text/plain", b"only GET\n"),
        };
    // The page loads nothing from anywhere: scripts and styles are inline, images are data:
    // URLs, and the only connection is the WebSocket back to this server.
    let reply = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\
         Content-Security-Policy: default-src 'none'; script-src 'unsafe-inline'; \
         style-src 'unsafe-inline'; img-src data:; connect-src 'self'\r\n\
         Connection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(reply.as_bytes());
    let _ = stream.write_all(body);
    let _ = stream.flush();
}

fn serve_websocket(stream: TcpStream, peer: SocketAddr, shared: &Shared) {
    let Some((id, rx, mask)) = shared.hub.register() else {
        let mut s = stream;
        let _ = s.write_all(
            b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
        );
        tracing::warn!(%peer, "too many viewer clients, refused");
        return;
    };
    let select_protocol = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        let offered = req
            .headers()
            .get_all("sec-websocket-protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == foxglove::SUBPROTOCOL);
        if offered {
            resp.headers_mut().insert(
                "sec-websocket-protocol",
                tungstenite::http::HeaderValue::from_static(foxglove::SUBPROTOCOL),
            );
        }
        Ok(resp)
    };
    match tungstenite::accept_hdr(stream, select_protocol) {
        Ok(mut ws) => {
            tracing::info!(%peer, client = id, "viewer client connected");
            if let Err(e) = client_loop(&mut ws, &rx, &mask, shared) {
                tracing::debug!(%peer, error = %e, "viewer client ended");
            }
            let _ = ws.close(None);
            let _ = ws.flush();
            tracing::info!(%peer, client = id, "viewer client disconnected");
        }
        Err(e) => tracing::debug!(%peer, error = %e, "websocket handshake failed"),
    }
    shared.hub.remove(id);
}

/// Serves one connected client until it closes, fails or the server stops.
fn client_loop(
    ws: &mut WebSocket<TcpStream>,
    rx: &Receiver<Arc<Outgoing>>,
    mask: &AtomicU32,
    shared: &Shared,
) -> Result<(), tungstenite::Error> {
    let info = foxglove::server_info(&shared.info.name, &shared.session, &shared.info.metadata);
    ws.send(Message::text(info))?;
    ws.send(Message::text(foxglove::advertise()))?;
    ws.get_ref()
        .set_read_timeout(Some(CLIENT_READ_POLL))
        .map_err(tungstenite::Error::Io)?;
    // channel index → subscription id
    let mut subs: HashMap<usize, u32> = HashMap::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(t)) => {
                handle_op(ws, t.as_str(), &mut subs)?;
                let m = subs.keys().fold(0u32, |m, i| m | (1 << i));
                mask.store(m, Ordering::Relaxed);
                shared.hub.masks_changed();
            }
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(e),
        }
        let mut wrote = false;
        while let Ok(msg) = rx.try_recv() {
            let Some(&sub) = subs.get(&msg.channel.index()) else {
                continue;
            };
            let frame = foxglove::message_data(sub, msg.log_time_ns, &msg.payload);
            match ws.write(Message::binary(frame)) {
                Ok(()) => wrote = true,
                Err(tungstenite::Error::WriteBufferFull(_)) => {
                    shared.hub.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => return Err(e),
            }
        }
        if wrote {
            match ws.flush() {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

fn handle_op(
    ws: &mut WebSocket<TcpStream>,
    text: &str,
    subs: &mut HashMap<usize, u32>,
) -> Result<(), tungstenite::Error> {
    match foxglove::parse_client_op(text) {
        Ok(ClientOp::Subscribe { subscriptions }) => {
            for s in subscriptions {
                match Channel::from_id(s.channel_id) {
                    Some(c) if subs.values().all(|&id| id != s.id) => {
                        subs.insert(c.index(), s.id);
                    }
                    Some(_) => ws.send(Message::text(foxglove::status(
                        1,
                        &format!("subscription id {} is already in use", s.id),
                    )))?,
                    None => ws.send(Message::text(foxglove::status(
                        1,
                        &format!("no channel with id {}", s.channel_id),
                    )))?,
                }
            }
        }
        Ok(ClientOp::Unsubscribe { subscription_ids }) => {
            subs.retain(|_, id| !subscription_ids.contains(id));
        }
        Err(e) => ws.send(Message::text(foxglove::status(1, &e.to_string())))?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_heads_parse() {
        let h =
            parse_head(b"GET /index.html HTTP/1.1\r\nHost: x\r\nUpgrade: WebSocket\r\n\r\nrest")
                .unwrap();
        assert_eq!(h.method, "GET");
        assert_eq!(h.path, "/index.html");
        assert!(h.upgrade_websocket);
        assert_eq!(h.len, 57);
        assert!(parse_head(b"GET / HTTP/1.1\r\nHost: x\r\n").is_none());
        assert!(
            !parse_head(b"GET / HTTP/1.1\r\n\r\n")
                .unwrap()
                .upgrade_websocket
        );
    }

    #[test]
    fn hub_sends_only_what_a_client_subscribed_and_drops_when_full() {
        let hub = Hub::new(2);
        assert!(!hub.wants(Channel::TracksFusion));
        let (id, rx, mask) = hub.register().unwrap();
        mask.store(1 << Channel::TracksFusion.index(), Ordering::Relaxed);
        hub.masks_changed();
        assert!(hub.wants(Channel::TracksFusion));
        assert!(!hub.wants(Channel::CameraImage));
        hub.publish(Channel::CameraImage, 0, b"x".to_vec());
        for i in 0..3 {
            hub.publish(Channel::TracksFusion, i, b"y".to_vec());
        }
        let got: Vec<u64> = rx.try_iter().map(|m| m.log_time_ns).collect();
        assert_eq!(got, [0, 1]);
        let s = hub.stats();
        assert_eq!((s.clients, s.queued, s.dropped), (1, 2, 1));
        hub.remove(id);
        assert!(!hub.wants(Channel::TracksFusion));
        assert_eq!(hub.stats().clients, 0);
    }
}
