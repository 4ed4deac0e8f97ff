//! The dashboard's HTTP server: axum on a current-thread tokio runtime of its own thread, so
//! the live loop stays synchronous and is never slowed by a browser.
//!
//! - `GET /` the page, `/dashboard.js` and `/dashboard.css` its script and style, all shipped
//!   inside the binary (`include_str!`), with security headers (a content security policy that
//!   allows only the server itself, no framing, no sniffing);
//! - `GET /ws` the WebSocket of [`crate::message`]. Snapshots go through a
//!   [`tokio::sync::watch`] channel: it holds only the newest, so a slow or backgrounded page
//!   gets the newest frame when it asks for the next one and costs no memory meanwhile; any
//!   number of pages may watch at once.
//!
//! Commands from the pages reach the live loop through a bounded queue
//! ([`COMMAND_QUEUE`]; a full queue answers "busy"), checked first
//! ([`Command::validate`]). A WebSocket whose `Origin` names another host than the page's is
//! refused (another web site open in the same browser cannot drive the board). With an access
//! token ([`ServerConfig::token`]) a page must bring it (`/ws?token=...`, which the page takes
//! from its own address) to send commands, and without it may only watch when
//! [`ServerConfig::public_view`] allows that.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{SystemTime, UNIX_EPOCH};

use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use tokio::sync::{mpsc, watch};

use crate::message::{ClientMessage, Command, Hello, Reply, ServerMessage, Snapshot, StampedSnapshot};

/// Commands queued for the live loop at most; more are answered "busy".
pub const COMMAND_QUEUE: usize = 16;
/// Snapshots a page may be sent before it says it has drawn one.
pub const PAGE_CREDIT: u8 = 2;
/// The longest message a page may send, bytes.
pub const MAX_CLIENT_MESSAGE: usize = 16 * 1024;

const PAGE: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/dashboard.js");
const STYLE: &str = include_str!("../assets/dashboard.css");
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; img-src 'self'; \
                   base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// How the server is set up.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// Address to listen on (port 0: any free port, see [`DashboardServer::local_addr`]).
    pub addr: SocketAddr,
    /// What every page is told when it connects.
    pub hello: Hello,
    /// The access token that commands need, if any.
    pub token: Option<String>,
    /// With a token: pages without it may still watch (read-only).
    pub public_view: bool,
    /// Catch Ctrl-C (SIGINT) and report it through [`DashboardServer::interrupted`] instead of
    /// letting it end the process.
    pub catch_ctrl_c: bool,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The address could not be bound.
    #[error("dashboard: cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The runtime or its thread could not be started.
    #[error("dashboard: cannot start the server: {0}")]
    Runtime(std::io::Error),
}

/// A command from a page, waiting for the live loop; answer it with
/// [`PendingCommand::done`] or [`PendingCommand::refuse`].
#[derive(Debug)]
pub struct PendingCommand {
    /// What the page asks for (already validated).
    pub command: Command,
    id: u64,
    reply: mpsc::Sender<Reply>,
}

impl PendingCommand {
    /// Tell the page the command was carried out.
    pub fn done(self, message: impl Into<String>) {
        self.answer(true, message.into());
    }

    /// Tell the page why the command was not carried out.
    pub fn refuse(self, message: impl Into<String>) {
        self.answer(false, message.into());
    }

    fn answer(self, ok: bool, message: String) {
        // A page that went away or stopped reading its replies loses this one.
        let _ = self.reply.try_send(Reply { id: self.id, ok, message });
    }
}

struct Shared {
    hello: Utf8Bytes,
    hello_readonly: Utf8Bytes,
    board: crate::message::BoardDrawing,
    replay: bool,
    token: Option<String>,
    public_view: bool,
    snapshots: watch::Receiver<Utf8Bytes>,
    commands: mpsc::Sender<PendingCommand>,
    shutdown: watch::Receiver<bool>,
}

/// The running dashboard server; see the module docs. Dropping it shuts it down.
pub struct DashboardServer {
    addr: SocketAddr,
    snapshots: watch::Sender<Utf8Bytes>,
    commands: Mutex<mpsc::Receiver<PendingCommand>>,
    interrupted: Arc<AtomicBool>,
    shutdown: watch::Sender<bool>,
    thread: Option<JoinHandle<()>>,
}

impl DashboardServer {
    /// Bind `config.addr` and serve the dashboard from a thread of its own.
    pub fn start(config: ServerConfig) -> Result<Self, ServerError> {
        let listener = std::net::TcpListener::bind(config.addr)
            .map_err(|source| ServerError::Bind { addr: config.addr, source })?;
        let addr = listener.local_addr().map_err(ServerError::Runtime)?;
        listener.set_nonblocking(true).map_err(ServerError::Runtime)?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(ServerError::Runtime)?;
        let (snapshots, snapshot_rx) = watch::channel(Utf8Bytes::from_static("{\"type\":\"waiting\"}"));
        let (command_tx, command_rx) = mpsc::channel(COMMAND_QUEUE);
        let (shutdown, shutdown_rx) = watch::channel(false);
        let interrupted = Arc::new(AtomicBool::new(false));
        let text =
            |hello: &Hello| Utf8Bytes::from(serde_json::to_string(&ServerMessage::Hello(hello)).expect("plain data"));
        let readonly = Hello { control: false, ..config.hello.clone() };
        let shared = Arc::new(Shared {
            hello: text(&config.hello),
            hello_readonly: text(&readonly),
            board: config.hello.board.clone(),
            replay: config.hello.replay,
            token: config.token,
            public_view: config.public_view,
            snapshots: snapshot_rx,
            commands: command_tx,
            shutdown: shutdown_rx.clone(),
        });
        let catch = config.catch_ctrl_c;
        let flag = interrupted.clone();
        let thread = std::thread::Builder::new()
            .name("dashboard".into())
            .spawn(move || runtime.block_on(serve(listener, shared, shutdown_rx, catch.then_some(flag))))
            .map_err(ServerError::Runtime)?;
        Ok(DashboardServer {
            addr,
            snapshots,
            commands: Mutex::new(command_rx),
            interrupted,
            shutdown,
            thread: Some(thread),
        })
    }

    /// The address the server listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Make `snapshot` the newest; pages get it when they ask for the next one (older ones
    /// not yet sent are dropped).
    pub fn publish(&self, snapshot: &Snapshot) {
        self.publish_decoded(snapshot, None);
    }

    /// [`DashboardServer::publish`], with the time at which the session handed the snapshot's
    /// frame over (the page measures its latency from it; see [`StampedSnapshot`]).
    pub fn publish_decoded(&self, snapshot: &Snapshot, decoded_at: Option<SystemTime>) {
        let decoded_unix_ms =
            decoded_at.and_then(|t| t.duration_since(UNIX_EPOCH).ok()).map(|d| d.as_secs_f64() * 1000.0);
        let message = ServerMessage::Snapshot(StampedSnapshot { snapshot, decoded_unix_ms });
        let text = serde_json::to_string(&message).expect("plain data serialises");
        self.snapshots.send_replace(Utf8Bytes::from(text));
    }

    /// The next command from a page, if one is waiting.
    pub fn next_command(&self) -> Option<PendingCommand> {
        self.commands.lock().unwrap_or_else(|p| p.into_inner()).try_recv().ok()
    }

    /// Whether Ctrl-C was pressed (with [`ServerConfig::catch_ctrl_c`]).
    pub fn interrupted(&self) -> bool {
        self.interrupted.load(Ordering::SeqCst)
    }

    /// Close every page's socket, stop listening and wait for the server's thread.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        let _ = self.shutdown.send(true);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for DashboardServer {
    fn drop(&mut self) {
        self.stop();
    }
}

async fn serve(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
    shutdown: watch::Receiver<bool>,
    ctrl_c: Option<Arc<AtomicBool>>,
) {
    let Ok(listener) = tokio::net::TcpListener::from_std(listener) else { return };
    if let Some(flag) = ctrl_c {
        tokio::spawn(async move {
            while tokio::signal::ctrl_c().await.is_ok() {
                flag.store(true, Ordering::SeqCst);
            }
        });
    }
    let app = Router::new()
        .route("/", get(|| async { asset(PAGE, "text/html; charset=utf-8") }))
        .route("/dashboard.js", get(|| async { asset(SCRIPT, "text/javascript; charset=utf-8") }))
        .route("/dashboard.css", get(|| async { asset(STYLE, "text/css; charset=utf-8") }))
        .route("/ws", get(socket))
        .with_state(shared);
    let _ = axum::serve(listener, app).with_graceful_shutdown(until_shutdown(shutdown)).await;
}

fn asset(body: &'static str, content_type: &'static str) -> Response {
    let mut response = body.into_response();
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CSP));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    response
}

/// Whether the request's `Origin` (sent by browsers) names the host it was sent to.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else { return true };
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
    let origin = origin.to_str().unwrap_or("");
    let origin_host = origin.split_once("://").map(|(_, rest)| rest).unwrap_or("");
    !host.is_empty() && origin_host == host
}

/// The `token` parameter of a query string.
fn query_token(uri: &Uri) -> Option<&str> {
    uri.query()?.split('&').find_map(|pair| pair.strip_prefix("token="))
}

/// Until the server shuts down (or its owner is gone).
async fn until_shutdown(mut shutdown: watch::Receiver<bool>) {
    while !*shutdown.borrow_and_update() {
        if shutdown.changed().await.is_err() {
            return;
        }
    }
}

async fn socket(
    State(shared): State<Arc<Shared>>,
    uri: Uri,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    if !same_origin(&headers) {
        return (StatusCode::FORBIDDEN, "the dashboard's socket takes pages from its own address only").into_response();
    }
    let control = match &shared.token {
        None => true,
        Some(t) => query_token(&uri) == Some(t.as_str()),
    };
    if !control && !shared.public_view {
        return (StatusCode::UNAUTHORIZED, "this dashboard needs its access token: open the address it printed")
            .into_response();
    }
    upgrade.max_message_size(MAX_CLIENT_MESSAGE).on_upgrade(move |ws| page(ws, shared, control))
}

/// One page's socket: the hello, then snapshots as the page asks for them, and its commands.
async fn page(mut ws: WebSocket, shared: Arc<Shared>, control: bool) {
    let hello = if control { shared.hello.clone() } else { shared.hello_readonly.clone() };
    if ws.send(Message::Text(hello)).await.is_err() {
        return;
    }
    let mut snapshots = shared.snapshots.clone();
    snapshots.mark_changed();
    let shutdown = until_shutdown(shared.shutdown.clone());
    tokio::pin!(shutdown);
    let (reply_tx, mut replies) = mpsc::channel::<Reply>(COMMAND_QUEUE);
    let mut credit = PAGE_CREDIT;
    loop {
        tokio::select! {
            changed = snapshots.changed(), if credit > 0 => {
                if changed.is_err() {
                    break;
                }
                let text = snapshots.borrow_and_update().clone();
                credit -= 1;
                if ws.send(Message::Text(text)).await.is_err() {
                    break;
                }
            }
            incoming = ws.recv() => match incoming {
                Some(Ok(Message::Text(text))) => match serde_json::from_str::<ClientMessage>(&text) {
                    Ok(ClientMessage::Ready) => credit = (credit + 1).min(PAGE_CREDIT),
                    Ok(ClientMessage::Command { id, command }) => {
                        if let Some(reply) = take_command(&shared, control, id, command, &reply_tx) {
                            if send_reply(&mut ws, &reply).await.is_err() {
                                break;
                            }
                        }
                    }
                    Err(e) => {
                        let reply = Reply { id: 0, ok: false, message: format!("message not understood: {e}") };
                        if send_reply(&mut ws, &reply).await.is_err() {
                            break;
                        }
                    }
                },
                Some(Ok(Message::Close(_))) | Some(Err(_)) | None => break,
                Some(Ok(_)) => {}
            },
            Some(reply) = replies.recv() => {
                if send_reply(&mut ws, &reply).await.is_err() {
                    break;
                }
            }
            () = &mut shutdown => {
                let _ = ws.send(Message::Close(None)).await;
                break;
            }
        }
    }
}

/// Queue a page's command for the live loop; the reply now when it is refused at once.
fn take_command(
    shared: &Shared,
    control: bool,
    id: u64,
    command: Command,
    reply: &mpsc::Sender<Reply>,
) -> Option<Reply> {
    let refuse = |message: String| Some(Reply { id, ok: false, message });
    if !control {
        return refuse("this page may only watch: open the address with the access token to send commands".into());
    }
    if let Err(e) = command.validate(&shared.board, shared.replay) {
        return refuse(e.to_string());
    }
    match shared.commands.try_send(PendingCommand { command, id, reply: reply.clone() }) {
        Ok(()) => None,
        Err(mpsc::error::TrySendError::Full(_)) => refuse("the session is busy: try again".into()),
        Err(mpsc::error::TrySendError::Closed(_)) => refuse("the session has ended".into()),
    }
}

async fn send_reply(ws: &mut WebSocket, reply: &Reply) -> Result<(), axum::Error> {
    let text = serde_json::to_string(&ServerMessage::Reply(reply)).expect("plain data serialises");
    ws.send(Message::Text(text.into())).await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(origin: Option<&str>, host: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::HOST, HeaderValue::from_str(host).unwrap());
        if let Some(o) = origin {
            h.insert(header::ORIGIN, HeaderValue::from_str(o).unwrap());
        }
        h
    }

    #[test]
    fn sockets_from_other_sites_are_refused() {
        assert!(same_origin(&headers(None, "127.0.0.1:8080")));
        assert!(same_origin(&headers(Some("http://127.0.0.1:8080"), "127.0.0.1:8080")));
        assert!(!same_origin(&headers(Some("http://evil.example"), "127.0.0.1:8080")));
        assert!(!same_origin(&headers(Some("http://127.0.0.1:9090"), "127.0.0.1:8080")));
    }
}
