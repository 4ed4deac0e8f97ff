//! zenoh transport (cargo feature `zenoh`): one zenoh session per group of agents, in peer mode
//! with explicit TCP endpoints (no router, no multicast scouting needed). Each local agent
//! publishes on `ncasense/<board>/cell/<row>/<col>/state`; the endpoint subscribes to the key of
//! every neighbour of its agents and queues their frames for the runtime.

use std::collections::BTreeSet;
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::Instant;

use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::{Config, Session, Wait};

use super::{check_board_name, state_key, Transport, TransportError};
use crate::message::CellId;
use crate::node::BoardSpec;

/// How a group's zenoh session finds the others.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohOptions {
    /// Board name, the second part of every key.
    pub board: String,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447` (empty: an ephemeral local port).
    pub listen: Vec<String>,
    /// Endpoints of other groups to connect to.
    pub connect: Vec<String>,
    /// Enable UDP multicast scouting (off by default: it is often unavailable in sandboxes).
    pub multicast_scouting: bool,
}

impl ZenohOptions {
    /// Options for `board` with no endpoints yet.
    pub fn new(board: &str) -> Self {
        ZenohOptions { board: board.to_string(), listen: Vec::new(), connect: Vec::new(), multicast_scouting: false }
    }

    /// The zenoh configuration: peer mode, these endpoints, gossip on, multicast as asked.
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
             scouting: {{ multicast: {{ enabled: {} }}, gossip: {{ enabled: true }} }} }}",
            list(&self.connect),
            self.multicast_scouting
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
        let mut n = 0;
        while let Ok(f) = self.inbox.try_recv() {
            sink(&f);
            n += 1;
        }
        if n > 0 {
            return Ok(n);
        }
        match self.inbox.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(f) => {
                sink(&f);
                n += 1;
                while let Ok(f) = self.inbox.try_recv() {
                    sink(&f);
                    n += 1;
                }
                Ok(n)
            }
            Err(RecvTimeoutError::Timeout) => Ok(0),
            Err(RecvTimeoutError::Disconnected) => Err(TransportError::Closed),
        }
    }
}

/// Listen and connect lists for a full mesh of `groups` sessions on loopback TCP ports
/// `base_port + k`: group `k` listens on its port and connects to every lower-numbered group.
pub fn loopback_mesh(board: &str, base_port: u16, groups: usize) -> Result<Vec<ZenohOptions>, TransportError> {
    if base_port as usize + groups > u16::MAX as usize + 1 || base_port == 0 {
        return Err(TransportError::Config(format!(
            "ports {base_port}..{} do not fit in 1..=65535",
            base_port as usize + groups
        )));
    }
    let ep = |k: usize| format!("tcp/127.0.0.1:{}", base_port as usize + k);
    Ok((0..groups)
        .map(|k| ZenohOptions {
            board: board.to_string(),
            listen: vec![ep(k)],
            connect: (0..k).map(ep).collect(),
            multicast_scouting: false,
        })
        .collect())
}
