//! The server's threads: one accepts, one per client reads its requests and
//! writes its queue out. The logger's loop only ever calls
//! [`LiveServer::publish`], which puts a message on each subscribed client's
//! bounded queue without waiting: a full queue drops the message and counts
//! it, so a client that is slow, stalled or gone costs the loop a failed
//! `try_send` and nothing more.

use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tungstenite::handshake::server::{ErrorResponse, Request as HttpRequest, Response};
use tungstenite::http::{HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

use super::protocol::{self, Advertised, Level, Request};

/// Connections served at once (handshakes included); one more is closed
/// at once and counted as refused.
pub const MAX_CLIENTS: usize = 16;

/// A connection must finish its WebSocket handshake within this.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// The largest message or frame a client may send: a subscription to
/// every channel is well under 1 KiB.
const MAX_CLIENT_MESSAGE: usize = 64 * 1024;

/// How long a client's thread waits for a request before it writes out its
/// queue: the most a message waits on a quiet connection.
const POLL: Duration = Duration::from_millis(5);

/// A client that accepts no bytes for this long is disconnected.
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);

/// The kernel's send buffer for each client. Small, so that what a client
/// has not read waits in its bounded queue, where it is dropped and
/// counted, rather than in megabytes of socket buffer that hide a stall.
const SEND_BUFFER: libc::c_int = 64 * 1024;

/// No subscription on a channel.
const NONE: u64 = u64::MAX;

#[derive(Debug, thiserror::Error)]
#[error("pipeline.live.listen {addr}: cannot listen ({source}); choose another address or port (supervisor run --live HOST:PORT)")]
pub struct ListenError {
    pub addr: String,
    pub source: std::io::Error,
}

/// What the server did, for the logger's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LiveReport {
    pub listen: String,
    pub clients: Vec<ClientReport>,
    /// Connections refused (too many clients, no Foxglove subprotocol,
    /// bad decimation, failed handshake).
    pub refused: u64,
}

/// One client's connection.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClientReport {
    pub addr: String,
    /// Every n-th message of each sample channel (`?every=n`).
    pub every: u64,
    pub sent: u64,
    /// Messages dropped because the client's queue was full.
    pub dropped: u64,
    /// Requests refused (malformed, unknown channel, not allowed).
    pub rejected: u64,
    pub connected_s: f64,
    /// Why the connection ended; empty while connected.
    pub ended: String,
}

struct Frame {
    subscription: u32,
    time_ns: u64,
    payload: Arc<[u8]>,
}

/// What the loop and a client's thread share of one connection.
struct Link {
    addr: SocketAddr,
    every: u64,
    /// Per channel: the client's subscription id, or [`NONE`].
    subscriptions: Vec<AtomicU64>,
    /// Per channel: messages offered, for the decimation.
    offered: Vec<AtomicU64>,
    queue: SyncSender<Frame>,
    sent: AtomicU64,
    dropped: AtomicU64,
    rejected: AtomicU64,
    alive: AtomicBool,
    since: Instant,
}

impl Link {
    fn report(&self, ended: &str) -> ClientReport {
        ClientReport {
            addr: self.addr.to_string(),
            every: self.every,
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            rejected: self.rejected.load(Ordering::Relaxed),
            connected_s: self.since.elapsed().as_secs_f64(),
            ended: ended.to_string(),
        }
    }
}

struct Shared {
    channels: Vec<Advertised>,
    /// Per channel: whether `?every=n` applies (the sample topics; not health).
    decimated: Vec<bool>,
    server_info: String,
    advertise: String,
    backlog: usize,
    links: Mutex<Vec<Arc<Link>>>,
    ended: Mutex<Vec<ClientReport>>,
    refused: AtomicU64,
    /// Connections accepted and not yet ended, handshakes included.
    connections: AtomicUsize,
}

/// One accepted connection, counted until it ends.
struct Counted<'a>(&'a AtomicUsize);

impl Drop for Counted<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A running server.
pub struct LiveServer {
    shared: Arc<Shared>,
    listen: String,
}

/// A channel to serve and whether a client's decimation applies to it.
pub struct ServedChannel {
    pub advertised: Advertised,
    pub decimated: bool,
}

impl LiveServer {
    /// Listen on `listen` and serve `channels` from now on.
    pub fn start(
        listen: &str,
        backlog: usize,
        name: &str,
        metadata: &[(&str, &str)],
        channels: Vec<ServedChannel>,
    ) -> Result<LiveServer, ListenError> {
        let listener = TcpListener::bind(listen).map_err(|source| ListenError {
            addr: listen.to_string(),
            source,
        })?;
        let local = listener
            .local_addr()
            .map_or_else(|_| listen.to_string(), |a| a.to_string());
        let decimated = channels.iter().map(|c| c.decimated).collect();
        let channels: Vec<Advertised> = channels.into_iter().map(|c| c.advertised).collect();
        let shared = Arc::new(Shared {
            server_info: protocol::server_info(name, metadata),
            advertise: protocol::advertise(&channels),
            channels,
            decimated,
            backlog,
            links: Mutex::new(Vec::new()),
            ended: Mutex::new(Vec::new()),
            refused: AtomicU64::new(0),
            connections: AtomicUsize::new(0),
        });
        let accepting = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || accept(&listener, &accepting))
            .map_err(|source| ListenError {
                addr: listen.to_string(),
                source,
            })?;
        Ok(LiveServer {
            shared,
            listen: local,
        })
    }

    /// The address it listens on (the port chosen when `listen` gave 0).
    pub fn local_addr(&self) -> &str {
        &self.listen
    }

    /// Offer `payload` on channel `index` (its position in the channels
    /// given to [`start`](Self::start)) to every subscribed client.
    pub fn publish(&self, index: usize, time_ns: u64, payload: &[u8]) {
        let mut links = lock(&self.shared.links);
        let mut shared_payload: Option<Arc<[u8]>> = None;
        let decimated = self.shared.decimated.get(index).copied().unwrap_or(false);
        for link in links.iter() {
            let Some(sub) = link.subscriptions.get(index) else {
                continue;
            };
            let sub = sub.load(Ordering::Relaxed);
            if sub == NONE {
                continue;
            }
            let n = link.offered[index].fetch_add(1, Ordering::Relaxed);
            if decimated && n % link.every != 0 {
                continue;
            }
            let payload = shared_payload.get_or_insert_with(|| Arc::from(payload));
            let frame = Frame {
                subscription: sub as u32,
                time_ns,
                payload: Arc::clone(payload),
            };
            match link.queue.try_send(frame) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    link.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => link.alive.store(false, Ordering::Relaxed),
            }
        }
        links.retain(|l| l.alive.load(Ordering::Relaxed));
    }

    /// What the server did: every client that came and went, and those
    /// still connected.
    pub fn report(&self) -> LiveReport {
        let mut clients = lock(&self.shared.ended).clone();
        clients.extend(lock(&self.shared.links).iter().map(|l| l.report("")));
        LiveReport {
            listen: self.listen.clone(),
            clients,
            refused: self.shared.refused.load(Ordering::Relaxed),
        }
    }
}

fn accept(listener: &TcpListener, shared: &Arc<Shared>) {
    for stream in listener.incoming() {
        let Ok(stream) = stream else {
            // Out of descriptors, say: wait rather than spin on a core the
            // loop needs.
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        if shared.connections.fetch_add(1, Ordering::Relaxed) >= MAX_CLIENTS {
            shared.connections.fetch_sub(1, Ordering::Relaxed);
            shared.refused.fetch_add(1, Ordering::Relaxed);
            drop(stream);
            continue;
        }
        let shared = Arc::clone(shared);
        let spawned = std::thread::Builder::new()
            .name("live-client".into())
            .spawn(move || serve(stream, &shared));
        if spawned.is_err() {
            eprintln!("logger: live stream: cannot start a client thread");
        }
    }
}

/// What the client's opening request asked for.
#[derive(Default)]
struct Asked {
    every: u64,
}

fn refuse(status: StatusCode, why: String) -> ErrorResponse {
    let mut r = ErrorResponse::new(Some(why));
    *r.status_mut() = status;
    r
}

/// The handshake's answer: the subprotocol chosen and the decimation, or a
/// refusal naming what to offer.
fn answer(
    req: &HttpRequest,
    mut resp: Response,
    asked: &mut Asked,
) -> Result<Response, ErrorResponse> {
    let offered: Vec<&str> = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .collect();
    let Some(chosen) = protocol::choose_subprotocol(offered) else {
        return Err(refuse(
            StatusCode::BAD_REQUEST,
            format!(
                "offer the subprotocol {} (Sec-WebSocket-Protocol)",
                protocol::SUBPROTOCOLS.join(" or ")
            ),
        ));
    };
    let path = req.uri().path_and_query().map_or("/", |p| p.as_str());
    asked.every =
        protocol::every_from_path(path).map_err(|e| refuse(StatusCode::BAD_REQUEST, e))?;
    resp.headers_mut()
        .insert("Sec-WebSocket-Protocol", HeaderValue::from_static(chosen));
    Ok(resp)
}

fn serve(stream: TcpStream, shared: &Arc<Shared>) {
    let _counted = Counted(&shared.connections);
    let Ok(addr) = stream.peer_addr() else { return };
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(HANDSHAKE_TIMEOUT));
    let _ = stream.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
    limit_send_buffer(&stream);
    let mut asked = Asked::default();
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE));
    let ws = tungstenite::accept_hdr_with_config(
        stream,
        |req: &HttpRequest, resp| answer(req, resp, &mut asked),
        Some(config),
    );
    let Ok(mut ws) = ws else {
        shared.refused.fetch_add(1, Ordering::Relaxed);
        return;
    };
    let (tx, rx) = mpsc::sync_channel(shared.backlog);
    let n = shared.channels.len();
    let link = Arc::new(Link {
        addr,
        every: asked.every.max(1),
        subscriptions: (0..n).map(|_| AtomicU64::new(NONE)).collect(),
        offered: (0..n).map(|_| AtomicU64::new(0)).collect(),
        queue: tx,
        sent: AtomicU64::new(0),
        dropped: AtomicU64::new(0),
        rejected: AtomicU64::new(0),
        alive: AtomicBool::new(true),
        since: Instant::now(),
    });
    let ended = match greet(&mut ws, shared) {
        Ok(()) => {
            lock(&shared.links).push(Arc::clone(&link));
            converse(&mut ws, &link, shared, &rx)
        }
        Err(e) => e,
    };
    link.alive.store(false, Ordering::Relaxed);
    lock(&shared.links).retain(|l| !Arc::ptr_eq(l, &link));
    lock(&shared.ended).push(link.report(&ended));
}

fn limit_send_buffer(stream: &TcpStream) {
    use std::os::fd::AsRawFd;
    let size = SEND_BUFFER;
    // SAFETY: setsockopt on a socket this thread owns, reading an int that
    // lives for the call. A failure leaves the kernel's default in place.
    unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_SNDBUF,
            (&size as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

fn greet(ws: &mut WebSocket<TcpStream>, shared: &Shared) -> Result<(), String> {
    let s = ws.get_mut();
    s.set_read_timeout(Some(POLL)).map_err(|e| e.to_string())?;
    s.set_write_timeout(Some(WRITE_TIMEOUT))
        .map_err(|e| e.to_string())?;
    ws.send(Message::text(shared.server_info.clone()))
        .map_err(|e| format!("serverInfo: {e}"))?;
    ws.send(Message::text(shared.advertise.clone()))
        .map_err(|e| format!("advertise: {e}"))
}

/// Read the client's requests and write its queue out until either side
/// ends; returns why it ended.
fn converse(
    ws: &mut WebSocket<TcpStream>,
    link: &Link,
    shared: &Shared,
    rx: &Receiver<Frame>,
) -> String {
    loop {
        match ws.read() {
            Ok(Message::Text(text)) => handle(ws, link, shared, text.as_str()),
            Ok(Message::Binary(_)) => refuse_request(
                ws,
                link,
                "this server accepts no client messages or publishing",
            ),
            Ok(Message::Close(_)) => {
                // Send the close reply tungstenite has queued.
                let _ = ws.flush();
                return "closed by the client".to_string();
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return format!("read: {e}"),
        }
        if let Err(e) = write_queue(ws, link, rx) {
            return format!("write: {e}");
        }
    }
}

fn handle(ws: &mut WebSocket<TcpStream>, link: &Link, shared: &Shared, text: &str) {
    let known = |c: u32| (c as usize) < shared.channels.len();
    match protocol::parse_request(text, known) {
        Ok(Request::Subscribe(subs)) => {
            for (id, channel) in subs {
                link.subscriptions[channel as usize].store(u64::from(id), Ordering::Relaxed);
            }
        }
        Ok(Request::Unsubscribe(ids)) => {
            for s in &link.subscriptions {
                let current = s.load(Ordering::Relaxed);
                if current != NONE && ids.contains(&(current as u32)) {
                    s.store(NONE, Ordering::Relaxed);
                }
            }
        }
        Err(why) => refuse_request(ws, link, &why),
    }
}

fn refuse_request(ws: &mut WebSocket<TcpStream>, link: &Link, why: &str) {
    link.rejected.fetch_add(1, Ordering::Relaxed);
    let _ = ws.send(Message::text(protocol::status(Level::Error, why)));
}

/// Write every queued frame, then flush.
fn write_queue(
    ws: &mut WebSocket<TcpStream>,
    link: &Link,
    rx: &Receiver<Frame>,
) -> Result<(), tungstenite::Error> {
    let mut wrote = false;
    while let Ok(f) = rx.try_recv() {
        let frame = protocol::message_data(f.subscription, f.time_ns, &f.payload);
        ws.write(Message::binary(frame))?;
        link.sent.fetch_add(1, Ordering::Relaxed);
        wrote = true;
    }
    if wrote {
        ws.flush()?;
    }
    Ok(())
}
