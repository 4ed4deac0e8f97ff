//! How agents' messages travel. A [`Transport`] is one endpoint serving a group of agents (one
//! agent per process, or many driven by one thread): it publishes their encoded states and
//! hands over the frames their neighbours published. Two implementations: in-process channels
//! ([`inproc`], for tests and large simulated boards) and zenoh ([`zenoh`], behind the cargo
//! feature `zenoh`), where cell (r, c) publishes on `ncasense/<board>/cell/<r>/<c>/state`.
//!
//! A transport carries bytes only; faults (drops, delays) are applied by the runtime on the
//! receiving side, so every transport gets the same fault model.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Instant;

use crate::message::CellId;

pub mod inproc;
#[cfg(feature = "zenoh")]
pub mod zenoh;

/// A transport failure.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The other side of the channel is gone (the network was torn down).
    #[error("transport closed")]
    Closed,
    /// A zenoh session, publisher or subscriber failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A setting of the transport is unusable.
    #[error("transport configuration: {0}")]
    Config(String),
}

/// How a group's zenoh session finds the others (the settings of the `zenoh` transport, kept
/// here so that a command line takes them without the feature; a clap group under `clap`).
#[derive(Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct ZenohOptions {
    /// zenoh endpoint to listen on, e.g. `tcp/127.0.0.1:7447` (repeatable; default: an
    /// ephemeral loopback port).
    #[cfg_attr(feature = "clap", arg(long))]
    pub listen: Vec<String>,
    /// zenoh endpoint of another agent, group or watcher to connect to (repeatable).
    #[cfg_attr(feature = "clap", arg(long))]
    pub connect: Vec<String>,
    /// Enable zenoh's UDP multicast scouting (off by default: it is often unavailable in
    /// sandboxes).
    #[cfg_attr(feature = "clap", arg(long = "multicast"))]
    pub multicast_scouting: bool,
    /// zenoh's gossip scouting: sessions tell each other about the peers they know and connect
    /// to them (on by default; `--no-gossip` keeps only the links given by --connect).
    #[cfg_attr(feature = "clap", arg(long = "no-gossip", action = clap::ArgAction::SetFalse))]
    pub gossip: bool,
    /// Board name in the zenoh keys (the second part of every key).
    #[cfg_attr(feature = "clap", arg(long, default_value = "board"))]
    pub board: String,
}

impl ZenohOptions {
    /// Options for `board` with no endpoints yet.
    pub fn new(board: &str) -> Self {
        ZenohOptions {
            board: board.to_string(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            gossip: true,
        }
    }
}

/// One endpoint of the swarm's network, serving a group of agents.
pub trait Transport: Send {
    /// Publish the encoded state `frame` of the local agent at `from`.
    fn publish(&mut self, from: CellId, frame: &[u8]) -> Result<(), TransportError>;

    /// Wait until at most `deadline` for frames published by the local agents' neighbours and
    /// hand each to `sink`; return as soon as at least one frame arrived or the deadline passed.
    /// Returns the number of frames handed over. Frames from other cells may be handed over
    /// too; the receiver filters them.
    fn poll(&mut self, deadline: Instant, sink: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError>;
}

/// A group of agents with the transport endpoint that serves them.
pub type TransportGroup = (Vec<CellId>, Box<dyn Transport>);

/// The zenoh key expression of a cell's state: `ncasense/<board>/cell/<row>/<col>/state`.
pub fn state_key(board: &str, cell: CellId) -> String {
    format!("ncasense/{board}/cell/{}/{}/state", cell.row, cell.col)
}

/// Parse a key written by [`state_key`] back into the board name and cell.
pub fn parse_state_key(key: &str) -> Option<(&str, CellId)> {
    let rest = key.strip_prefix("ncasense/")?;
    let mut parts = rest.rsplitn(5, '/');
    let state = parts.next()?;
    let col = parts.next()?.parse().ok()?;
    let row = parts.next()?.parse().ok()?;
    let cell = parts.next()?;
    let board = parts.next()?;
    (state == "state" && cell == "cell" && !board.is_empty()).then_some((board, CellId::new(row, col)))
}

/// A board name usable inside a key expression: non-empty ASCII letters, digits, `-` and `_`.
pub fn check_board_name(name: &str) -> Result<(), TransportError> {
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        return Err(TransportError::Config(format!(
            "board name {name:?}; accepted: 1 or more ASCII letters, digits, '-' or '_'"
        )));
    }
    Ok(())
}

/// [`Transport::poll`] for an endpoint whose frames arrive on a channel: hand `sink` every frame
/// waiting in `inbox`; when none is, wait until `deadline` for one, then hand it and all that
/// came with it. [`TransportError::Closed`] when every sender is gone.
pub(crate) fn poll_channel<F: AsRef<[u8]>>(
    inbox: &Receiver<F>,
    deadline: Instant,
    sink: &mut dyn FnMut(&[u8]),
) -> Result<usize, TransportError> {
    let waiting = drain_channel(inbox, sink);
    if waiting > 0 {
        return Ok(waiting);
    }
    match inbox.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        Ok(f) => {
            sink(f.as_ref());
            Ok(1 + drain_channel(inbox, sink))
        }
        Err(RecvTimeoutError::Timeout) => Ok(0),
        Err(RecvTimeoutError::Disconnected) => Err(TransportError::Closed),
    }
}

/// Hand `sink` the frames waiting in `inbox` without blocking; returns how many.
fn drain_channel<F: AsRef<[u8]>>(inbox: &Receiver<F>, sink: &mut dyn FnMut(&[u8])) -> usize {
    let mut n = 0;
    while let Ok(f) = inbox.try_recv() {
        sink(f.as_ref());
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc::channel;
    use std::time::Duration;

    use super::*;

    #[test]
    fn a_channel_poll_hands_over_what_waits_or_times_out() {
        let (tx, inbox) = channel::<Vec<u8>>();
        let mut got = Vec::new();
        let soon = || Instant::now() + Duration::from_millis(20);
        assert_eq!(poll_channel(&inbox, soon(), &mut |f| got.push(f.to_vec())).unwrap(), 0);
        tx.send(vec![1]).unwrap();
        tx.send(vec![2, 3]).unwrap();
        assert_eq!(poll_channel(&inbox, soon(), &mut |f| got.push(f.to_vec())).unwrap(), 2);
        assert_eq!(got, vec![vec![1], vec![2, 3]]);
        let later = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            tx.send(vec![4]).unwrap();
            tx.send(vec![5]).unwrap();
        });
        let far = Instant::now() + Duration::from_secs(10);
        let mut n = poll_channel(&inbox, far, &mut |f| got.push(f.to_vec())).unwrap();
        later.join().unwrap();
        // The second frame may have come with the first or after it.
        n += poll_channel(&inbox, soon(), &mut |f| got.push(f.to_vec())).unwrap_or(0);
        assert_eq!((n, got.len()), (2, 4), "{got:?}");
        assert!(matches!(poll_channel(&inbox, soon(), &mut |_| {}), Err(TransportError::Closed)));
    }

    #[test]
    fn keys_round_trip() {
        let k = state_key("lab-1", CellId::new(3, 12));
        assert_eq!(k, "ncasense/lab-1/cell/3/12/state");
        assert_eq!(parse_state_key(&k), Some(("lab-1", CellId::new(3, 12))));
        assert_eq!(parse_state_key("ncasense/b/cell/x/1/state"), None);
        assert_eq!(parse_state_key("other/b/cell/1/1/state"), None);
        assert_eq!(parse_state_key("ncasense/b/cell/1/1/hello"), None);
        assert!(check_board_name("lab_1-a").is_ok());
        assert!(check_board_name("a/b").is_err());
        assert!(check_board_name("*").is_err());
        assert!(check_board_name("").is_err());
    }
}
