//! `plant run --live [ADDR]`: the recording's topics, scene included, served while
//! the run records them, over the Foxglove WebSocket protocol (`protocol`), so that
//! Foxglove (*Open connection* > *Foxglove WebSocket*) shows the run as it goes.
//!
//! The server is fed by the recorder's writer thread through a [`Tap`]: every message
//! the file gets, with its log time, goes to each client subscribed to its channel.
//! Nothing here waits: each client has a bounded queue of its own, which the writer
//! fills with `try_send` and the client's thread drains onto its socket; a message
//! that does not fit (a slow client, or one that stopped reading) is dropped and
//! counted for that client. The lockstep loop never sees a client, so a viewer, slow,
//! absent or gone mid-run, changes nothing in the run or its file.
//!
//! Written on `tungstenite` rather than the `foxglove` SDK's server (why by hand): the
//! SDK drops a slow client's oldest messages inside its own queue without telling its
//! caller, where the run must count what each viewer missed; and its tokio runtime
//! adds a worker thread per core beside the lockstep's processes on a machine whose
//! cores they need. The protocol part is small and checked against the published
//! client library (`tests/interop/live_client.mjs`, npm `@foxglove/ws-protocol`).

pub mod protocol;

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::{Message, WebSocket};

use crate::BadArgument;
use crate::recording::tap::{Tap, TapChannel};

/// Foxglove's default port for a WebSocket connection, on loopback.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Frames queued per client before the newest are dropped: about 2 s of sim time of
/// the paper scenario's every topic, far more of the scene alone.
const CLIENT_QUEUE: usize = 16_384;

/// How often a client's thread looks for its messages and the accept loop for a
/// new client.
const POLL: Duration = Duration::from_millis(10);

/// What the viewers got, for the run's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveReport {
    pub clients: u64,
    /// Messages queued for a subscribed client.
    pub queued: u64,
    /// Messages written to a client's socket.
    pub sent: u64,
    /// Messages a subscribed client did not get: its queue was full.
    pub dropped: u64,
}

/// The server: listening from `start` until `finish`.
pub struct LiveServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    accept: Option<JoinHandle<()>>,
}

struct Shared {
    stop: AtomicBool,
    /// The recording's channels, once the writer has added them.
    channels: OnceLock<Vec<TapChannel>>,
    clients: Mutex<Vec<Arc<Client>>>,
    /// `clients.len()`, read without the lock on every message.
    client_count: AtomicUsize,
    threads: Mutex<Vec<JoinHandle<()>>>,
    accepted: AtomicU64,
    run_id: String,
}

struct Client {
    tx: Sender<Vec<u8>>,
    /// Channel id -> the client's subscription id.
    subscriptions: Mutex<BTreeMap<u32, u32>>,
    /// A clone of the socket, to cut a client off at the end.
    socket: TcpStream,
    queued: AtomicU64,
    sent: AtomicU64,
    dropped: AtomicU64,
    /// Its connection ended; it stays listed for the report, with no subscriptions.
    gone: AtomicBool,
}

impl LiveServer {
    /// Listen on `addr` (before any process of the run starts: a port in use is the
    /// user's to change, exit 2, nothing left behind).
    pub fn start(addr: SocketAddr, run_id: &str) -> Result<Self, BadArgument> {
        let listener = TcpListener::bind(addr)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|e| BadArgument(format!("--live {addr}: cannot listen there: {e}")))?;
        let addr = listener
            .local_addr()
            .map_err(|e| BadArgument(format!("--live {addr}: {e}")))?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            channels: OnceLock::new(),
            clients: Mutex::new(Vec::new()),
            client_count: AtomicUsize::new(0),
            threads: Mutex::new(Vec::new()),
            accepted: AtomicU64::new(0),
            run_id: run_id.to_string(),
        });
        let s = Arc::clone(&shared);
        let accept = std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || accept_loop(&listener, &s))
            .map_err(|e| BadArgument(format!("--live {addr}: starting the server: {e}")))?;
        Ok(Self {
            addr,
            shared,
            accept: Some(accept),
        })
    }

    /// Where it listens (the port chosen when `--live` gave port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The recorder's side: what the writer writes, for the clients.
    pub fn tap(&self) -> Box<dyn Tap> {
        Box::new(LiveTap {
            shared: Arc::clone(&self.shared),
        })
    }

    /// After the recording is finished: let each client take what is queued for it
    /// (for up to `grace`), close every connection, and count.
    pub fn finish(mut self, grace: Duration) -> LiveReport {
        // (Drop sets `stop` too, after this has joined every thread.)
        let until = Instant::now() + grace;
        let clients: Vec<Arc<Client>> = lock(&self.shared.clients).clone();
        let waiting = |c: &Arc<Client>| !c.gone.load(Ordering::SeqCst) && !c.tx.is_empty();
        while Instant::now() < until && clients.iter().any(waiting) {
            std::thread::sleep(POLL);
        }
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        // A client thread ends within a poll once told to stop, unless it is blocked
        // writing to a client that stopped reading: the socket's shutdown ends that.
        std::thread::sleep(POLL * 5);
        for c in &clients {
            let _ = c.socket.shutdown(std::net::Shutdown::Both);
        }
        for t in std::mem::take(&mut *lock(&self.shared.threads)) {
            let _ = t.join();
        }
        let all: Vec<Arc<Client>> = lock(&self.shared.clients).clone();
        let sum =
            |f: fn(&Client) -> &AtomicU64| all.iter().map(|c| f(c).load(Ordering::SeqCst)).sum();
        LiveReport {
            clients: self.shared.accepted.load(Ordering::SeqCst),
            queued: sum(|c| &c.queued),
            sent: sum(|c| &c.sent),
            dropped: sum(|c| &c.dropped),
        }
    }
}

/// A run that ends in an error drops the server unfinished: it stops listening.
impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A client thread that panicked leaves its data as it was: still usable here.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

struct LiveTap {
    shared: Arc<Shared>,
}

impl Tap for LiveTap {
    fn advertise(&mut self, channels: Vec<TapChannel>) {
        let _ = self.shared.channels.set(channels);
    }

    fn message(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) {
        if self.shared.client_count.load(Ordering::Relaxed) == 0 {
            return;
        }
        for c in lock(&self.shared.clients).iter() {
            let Some(&sub) = lock(&c.subscriptions).get(&u32::from(channel)) else {
                continue;
            };
            match c
                .tx
                .try_send(protocol::message_data(sub, log_time_ns, data))
            {
                Ok(()) => c.queued.fetch_add(1, Ordering::Relaxed),
                Err(TrySendError::Full(_)) => c.dropped.fetch_add(1, Ordering::Relaxed),
                // Gone: its thread removes it.
                Err(TrySendError::Disconnected(_)) => 0,
            };
        }
    }
}

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((socket, peer)) => {
                shared.accepted.fetch_add(1, Ordering::SeqCst);
                let s = Arc::clone(shared);
                let spawned = std::thread::Builder::new()
                    .name("live-client".into())
                    .spawn(move || {
                        if let Err(e) = serve(socket, &s) {
                            eprintln!("plant: live: client {peer}: {e}");
                        }
                    });
                if let Ok(t) = spawned {
                    lock(&shared.threads).push(t);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(POLL),
            Err(e) => {
                eprintln!("plant: live: accepting a client: {e}");
                std::thread::sleep(POLL);
            }
        }
    }
}

/// Take the client's offer of the protocol, or refuse the connection.
fn choose_subprotocol(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == protocol::SUBPROTOCOL);
    if !offered {
        let mut refuse = ErrorResponse::new(Some(format!(
            "this server speaks the WebSocket subprotocol {}",
            protocol::SUBPROTOCOL
        )));
        *refuse.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
        return Err(refuse);
    }
    resp.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static(protocol::SUBPROTOCOL),
    );
    Ok(resp)
}

/// One client from handshake to goodbye.
fn serve(socket: TcpStream, shared: &Arc<Shared>) -> Result<(), String> {
    socket.set_nonblocking(false).map_err(|e| e.to_string())?;
    socket
        .set_read_timeout(Some(Duration::from_secs(5)))
        .map_err(|e| e.to_string())?;
    let keep = socket.try_clone().map_err(|e| e.to_string())?;
    let mut ws = tungstenite::accept_hdr(socket, choose_subprotocol)
        .map_err(|e| format!("handshake: {e}"))?;
    send(
        &mut ws,
        protocol::server_info("v2x-emulator plant", &shared.run_id, &shared.run_id),
    )?;
    let channels = loop {
        if let Some(c) = shared.channels.get() {
            break c;
        }
        if shared.stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        std::thread::sleep(POLL);
    };
    send(&mut ws, protocol::advertise(channels))?;
    keep.set_read_timeout(Some(POLL))
        .map_err(|e| e.to_string())?;
    let (tx, rx) = crossbeam_channel::bounded(CLIENT_QUEUE);
    let client = Arc::new(Client {
        tx,
        subscriptions: Mutex::new(BTreeMap::new()),
        socket: keep,
        queued: AtomicU64::new(0),
        sent: AtomicU64::new(0),
        dropped: AtomicU64::new(0),
        gone: AtomicBool::new(false),
    });
    {
        let mut clients = lock(&shared.clients);
        clients.push(Arc::clone(&client));
        shared.client_count.store(clients.len(), Ordering::SeqCst);
    }
    let ended = pump(&mut ws, &client, &rx, channels, shared);
    // Gone: no more frames for it (its counts stay for the report).
    lock(&client.subscriptions).clear();
    client.gone.store(true, Ordering::SeqCst);
    drop(rx);
    ended
}

/// The client's loop: its requests in, its frames out, until it leaves or the run
/// ends.
fn pump(
    ws: &mut WebSocket<TcpStream>,
    client: &Client,
    rx: &Receiver<Vec<u8>>,
    channels: &[TapChannel],
    shared: &Shared,
) -> Result<(), String> {
    loop {
        if shared.stop.load(Ordering::SeqCst) {
            let _ = ws.close(None);
            let _ = ws.flush();
            return Ok(());
        }
        match ws.read() {
            Ok(Message::Text(text)) => answer(ws, client, text.as_str(), channels)?,
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(
                tungstenite::Error::ConnectionClosed
                | tungstenite::Error::AlreadyClosed
                | tungstenite::Error::Protocol(_),
            ) => return Ok(()),
            Err(e) => return Err(e.to_string()),
        }
        let mut wrote = false;
        while let Ok(frame) = rx.try_recv() {
            if ws.write(Message::Binary(frame.into())).is_err() {
                return Ok(());
            }
            client.sent.fetch_add(1, Ordering::Relaxed);
            wrote = true;
        }
        if wrote && ws.flush().is_err() {
            return Ok(());
        }
    }
}

/// A subscribe or unsubscribe; anything else gets a status saying what is served.
fn answer(
    ws: &mut WebSocket<TcpStream>,
    client: &Client,
    text: &str,
    channels: &[TapChannel],
) -> Result<(), String> {
    match protocol::parse_client(text) {
        Ok(Some(protocol::ClientOp::Subscribe { subscriptions })) => {
            let mut subs = lock(&client.subscriptions);
            for s in subscriptions {
                if channels.iter().any(|c| u32::from(c.id) == s.channel_id) {
                    subs.insert(s.channel_id, s.id);
                } else {
                    drop(subs);
                    let why = format!("no channel {} to subscribe to", s.channel_id);
                    return send(ws, protocol::status(1, &why));
                }
            }
            Ok(())
        }
        Ok(Some(protocol::ClientOp::Unsubscribe { subscription_ids })) => {
            lock(&client.subscriptions).retain(|_, sub| !subscription_ids.contains(sub));
            Ok(())
        }
        Ok(None) => send(
            ws,
            protocol::status(
                1,
                "this server only streams its channels (subscribe, unsubscribe)",
            ),
        ),
        Err(why) => send(ws, protocol::status(2, &why)),
    }
}

fn send(ws: &mut WebSocket<TcpStream>, text: String) -> Result<(), String> {
    ws.send(Message::Text(text.into()))
        .map_err(|e| format!("sending: {e}"))
}
