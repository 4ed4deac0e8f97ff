//! zenoh transport (cargo feature `zenoh`): one zenoh session per group of agents, in peer mode
//! with explicit TCP endpoints (no router, no multicast scouting needed). Each local agent
//! publishes on `ncasense/<board>/cell/<row>/<col>/state`; the endpoint subscribes to the key of
//! every neighbour of its agents and queues their frames for the runtime.

use std::collections::BTreeSet;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::Instant;

use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::{Config, Session, Wait};

use super::{check_board_name, poll_channel, state_key, Transport, TransportError, TransportGroup};
use crate::message::{CellId, StateMessage};
use crate::node::BoardSpec;
use crate::view::BoardView;

pub use super::ZenohOptions;

impl ZenohOptions {
    /// The zenoh configuration: peer mode, these endpoints, gossip and multicast as asked.
    pub fn config(&self) -> Result<Config, TransportError> {
        for e in self.listen.iter().chain(&self.connect) {
            if !e.contains('/') || e.contains('"') {
                return Err(TransportError::Config(format!(
                    "endpoint {e:?}; expected a zenoh locator such as tcp/127.0.0.1:7447"
                )));
            }
        }
        let list = |v: &[String]| v.iter().map(|e| format!("\"{e}\"")).collect::<Vec<_>>().join(", ");
        let listen = if self.listen.is_empty() { "\"tcp/127.0.0.1:0\"".to_string() } else { list(&self.listen) };
        let json = format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [{listen}] }}, connect: {{ endpoints: [{}] }}, \
             scouting: {{ delay: 0, multicast: {{ enabled: {} }}, gossip: {{ enabled: {} }} }} }}",
            list(&self.connect),
            self.multicast_scouting,
            self.gossip
        );
        Config::from_json5(&json).map_err(|e| TransportError::Config(format!("zenoh configuration: {e}")))
    }
}

/// One group's zenoh endpoint.
pub struct ZenohEndpoint {
    publishers: Vec<(CellId, Publisher<'static>)>,
    _subscribers: Vec<Subscriber<()>>,
    inbox: Receiver<Vec<u8>>,
    session: Session,
}

impl ZenohEndpoint {
    /// Open a session for `cells` of `board`, declare a publisher per cell and a subscriber
    /// per distinct neighbour of the cells.
    pub fn open(board: &BoardSpec, cells: &[CellId], options: &ZenohOptions) -> Result<Self, TransportError> {
        check_board_name(&options.board)?;
        let z = |e: zenoh::Error| TransportError::Zenoh(e.to_string());
        let session = zenoh::open(options.config()?).wait().map_err(z)?;
        let mut publishers = Vec::with_capacity(cells.len());
        let mut listened = BTreeSet::new();
        for &c in cells {
            if !board.contains(c) {
                return Err(TransportError::Config(format!(
                    "cell {c} is outside the {}x{} board",
                    board.rows, board.cols
                )));
            }
            let p = session.declare_publisher(state_key(&options.board, c)).wait().map_err(z)?;
            publishers.push((c, p));
            listened.extend(board.neighbours(c));
        }
        let (tx, inbox) = channel::<Vec<u8>>();
        let mut subscribers = Vec::with_capacity(listened.len());
        for n in listened {
            let tx: Sender<Vec<u8>> = tx.clone();
            let s = session
                .declare_subscriber(state_key(&options.board, n))
                .callback(move |sample| {
                    // The runtime may have stopped; a closed queue just drops the frame.
                    let _ = tx.send(sample.payload().to_bytes().into_owned());
                })
                .wait()
                .map_err(z)?;
            subscribers.push(s);
        }
        Ok(ZenohEndpoint { publishers, _subscribers: subscribers, inbox, session })
    }

    /// Number of other zenoh nodes this session is connected to.
    pub fn peers(&self) -> usize {
        self.session.info().peers_zid().wait().count()
    }
}

impl Transport for ZenohEndpoint {
    fn publish(&mut self, from: CellId, frame: &[u8]) -> Result<(), TransportError> {
        let Some((_, p)) = self.publishers.iter().find(|(c, _)| *c == from) else {
            return Err(TransportError::Config(format!("cell {from} is not served by this zenoh endpoint")));
        };
        p.put(frame.to_vec()).wait().map_err(|e| TransportError::Zenoh(e.to_string()))
    }

    fn poll(&mut self, deadline: Instant, sink: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        poll_channel(&self.inbox, deadline, sink)
    }
}

/// Listen and connect lists for a full mesh of sessions on loopback TCP: session `k` listens on
/// `tcp/127.0.0.1:<ports[k]>` and connects to every lower-numbered session.
pub fn loopback_mesh(board: &str, ports: &[u16]) -> Result<Vec<ZenohOptions>, TransportError> {
    let all: Vec<Vec<usize>> = (0..ports.len()).map(|k| (0..k).collect()).collect();
    mesh(board, ports, &all, true)
}

/// Listen and connect lists that link only neighbouring groups, the board's own topology:
/// group `k` listens on `tcp/127.0.0.1:<ports[k]>` and connects to every group holding a
/// neighbour of one of its cells (both ways, so a group that restarts finds its neighbours
/// again); gossip is off, so no other links form. A session needs no more, since it only ever
/// hears its cells' neighbours. `ports` may hold one extra port for a watcher: every group then
/// connects to it too, and it only listens.
pub fn neighbour_mesh(
    board_name: &str,
    board: &BoardSpec,
    groups: &[Vec<CellId>],
    ports: &[u16],
) -> Result<Vec<ZenohOptions>, TransportError> {
    let watcher = match ports.len().checked_sub(groups.len()) {
        Some(0) => false,
        Some(1) => true,
        _ => return Err(TransportError::Config(format!("{} ports for {} groups", ports.len(), groups.len()))),
    };
    let mut owner = vec![usize::MAX; board.cells()];
    for (k, cells) in groups.iter().enumerate() {
        for &c in cells {
            if board.contains(c) {
                owner[board.index(c)] = k;
            }
        }
    }
    let mut links: Vec<Vec<usize>> = groups
        .iter()
        .enumerate()
        .map(|(k, cells)| {
            let mut to: Vec<usize> = cells
                .iter()
                .flat_map(|&c| board.neighbours(c))
                .map(|n| owner[board.index(n)])
                .filter(|&j| j != k && j != usize::MAX)
                .collect();
            to.sort_unstable();
            to.dedup();
            if watcher {
                to.push(groups.len());
            }
            to
        })
        .collect();
    if watcher {
        links.push(Vec::new());
    }
    mesh(board_name, ports, &links, false)
}

fn mesh(board: &str, ports: &[u16], links: &[Vec<usize>], gossip: bool) -> Result<Vec<ZenohOptions>, TransportError> {
    if let Some(p) = ports.iter().find(|&&p| p == 0) {
        return Err(TransportError::Config(format!("port {p}; accepted range is 1..=65535")));
    }
    let ep = |k: usize| format!("tcp/127.0.0.1:{}", ports[k]);
    Ok(links
        .iter()
        .enumerate()
        .map(|(k, to)| ZenohOptions {
            board: board.to_string(),
            listen: vec![ep(k)],
            connect: to.iter().map(|&j| ep(j)).collect(),
            multicast_scouting: false,
            gossip,
        })
        .collect())
}

/// `n` TCP ports on 127.0.0.1 that were free a moment ago (bound to port 0 and released).
pub fn free_loopback_ports(n: usize) -> Result<Vec<u16>, TransportError> {
    let listeners: Vec<std::net::TcpListener> = (0..n)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()
        .map_err(|e| TransportError::Config(format!("cannot bind a loopback port: {e}")))?;
    listeners
        .iter()
        .map(|l| l.local_addr().map(|a| a.port()))
        .collect::<Result<_, _>>()
        .map_err(|e| TransportError::Config(format!("cannot read a loopback port: {e}")))
}

/// Open one zenoh endpoint per group (in order, so each group's `connect` targets already
/// listen), ready for [`crate::Swarm::start`].
pub fn open_groups(
    board: &BoardSpec,
    groups: Vec<Vec<CellId>>,
    options: &[ZenohOptions],
) -> Result<Vec<TransportGroup>, TransportError> {
    if groups.len() != options.len() {
        return Err(TransportError::Config(format!(
            "{} groups but {} sets of zenoh options",
            groups.len(),
            options.len()
        )));
    }
    let mut out: Vec<TransportGroup> = Vec::with_capacity(groups.len());
    for (cells, o) in groups.into_iter().zip(options) {
        let ep = ZenohEndpoint::open(board, &cells, o)?;
        out.push((cells, Box::new(ep)));
    }
    Ok(out)
}

/// A listener that is not an agent: it subscribes to every cell of a board
/// (`ncasense/<board>/cell/*/*/state`) and keeps the latest state of each in a [`BoardView`],
/// on its own clock (time since it opened). `ncasense swarm watch` and multi-process runs report
/// from it.
pub struct ZenohWatcher {
    view: std::sync::Arc<BoardView>,
    start: Instant,
    frames: std::sync::Arc<std::sync::atomic::AtomicU64>,
    decode_errors: std::sync::Arc<std::sync::atomic::AtomicU64>,
    _subscriber: Subscriber<()>,
    _session: Session,
}

impl ZenohWatcher {
    /// Open a session with `options` and subscribe to every state of the board.
    pub fn open(board: &BoardSpec, options: &ZenohOptions) -> Result<Self, TransportError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        use std::sync::Arc;
        check_board_name(&options.board)?;
        let z = |e: zenoh::Error| TransportError::Zenoh(e.to_string());
        let session = zenoh::open(options.config()?).wait().map_err(z)?;
        let view = Arc::new(BoardView::new(*board));
        let start = Instant::now();
        let frames = Arc::new(AtomicU64::new(0));
        let decode_errors = Arc::new(AtomicU64::new(0));
        let (v, f, d) = (view.clone(), frames.clone(), decode_errors.clone());
        let subscriber = session
            .declare_subscriber(format!("ncasense/{}/cell/*/*/state", options.board))
            .callback(move |sample| {
                f.fetch_add(1, Ordering::Relaxed);
                match StateMessage::decode(&sample.payload().to_bytes()) {
                    Ok(m) => {
                        v.record(&m, start.elapsed());
                    }
                    Err(_) => {
                        d.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
            .wait()
            .map_err(z)?;
        Ok(ZenohWatcher { view, start, frames, decode_errors, _subscriber: subscriber, _session: session })
    }

    /// The latest states heard.
    pub fn view(&self) -> &BoardView {
        &self.view
    }

    /// Time since the watcher opened.
    pub fn elapsed(&self) -> std::time::Duration {
        self.start.elapsed()
    }

    /// Frames received and frames that failed to decode.
    pub fn counts(&self) -> (u64, u64) {
        use std::sync::atomic::Ordering;
        (self.frames.load(Ordering::Relaxed), self.decode_errors.load(Ordering::Relaxed))
    }
}
