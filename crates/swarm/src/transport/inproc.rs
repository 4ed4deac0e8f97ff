//! In-process transport: one channel per endpoint (group of agents). A published frame is sent
//! once to every endpoint that hosts a neighbour of the publisher (the routing table is built
//! from the board), never to the others, the way a pub/sub network filters by key.

use std::collections::HashMap;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::time::Instant;

use super::{poll_channel, Transport, TransportError};
use crate::message::CellId;
use crate::node::BoardSpec;

type Frame = Arc<[u8]>;

/// One endpoint of an [`inproc_network`].
pub struct InprocEndpoint {
    inbox: Receiver<Frame>,
    peers: Vec<Sender<Frame>>,
    /// `routes[cell index]`: the endpoints hosting a neighbour of that cell.
    routes: Arc<Vec<Vec<usize>>>,
    cols: u16,
}

/// Build one endpoint per group of cells (each cell in at most one group). Frames published
/// by a cell reach the endpoints whose groups hold one of its neighbours.
pub fn inproc_network(board: &BoardSpec, groups: &[Vec<CellId>]) -> Result<Vec<InprocEndpoint>, TransportError> {
    let mut owner: HashMap<CellId, usize> = HashMap::new();
    for (g, cells) in groups.iter().enumerate() {
        for &c in cells {
            if !board.contains(c) {
                return Err(TransportError::Config(format!(
                    "cell {c} is outside the {}x{} board",
                    board.rows, board.cols
                )));
            }
            if let Some(prev) = owner.insert(c, g) {
                return Err(TransportError::Config(format!("cell {c} is in groups {prev} and {g}")));
            }
        }
    }
    let routes: Vec<Vec<usize>> = board
        .all_cells()
        .map(|cell| {
            let mut to: Vec<usize> = board.neighbours(cell).filter_map(|n| owner.get(&n).copied()).collect();
            to.sort_unstable();
            to.dedup();
            to
        })
        .collect();
    let routes = Arc::new(routes);
    let (senders, receivers): (Vec<_>, Vec<_>) = groups.iter().map(|_| channel::<Frame>()).unzip();
    Ok(receivers
        .into_iter()
        .map(|inbox| InprocEndpoint { inbox, peers: senders.clone(), routes: routes.clone(), cols: board.cols })
        .collect())
}

impl Transport for InprocEndpoint {
    fn publish(&mut self, from: CellId, frame: &[u8]) -> Result<(), TransportError> {
        let i = from.row as usize * self.cols as usize + from.col as usize;
        let Some(route) = self.routes.get(i) else {
            return Err(TransportError::Config(format!("cell {from} is outside the board")));
        };
        let frame: Frame = Arc::from(frame);
        for &to in route {
            // An endpoint whose agents have all stopped has dropped its receiver: nothing to do.
            let _ = self.peers[to].send(frame.clone());
        }
        Ok(())
    }

    fn poll(&mut self, deadline: Instant, sink: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        // Every sender lives in the endpoints themselves, so the channel closes only when all
        // endpoints including this one's peers were dropped.
        poll_channel(&self.inbox, deadline, sink)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::{StateLayout, Variant};
    use std::time::Duration;

    #[test]
    fn frames_reach_only_neighbouring_groups() {
        let board = BoardSpec {
            rows: 1,
            cols: 4,
            pitch: 1.0,
            layout: StateLayout::PAPER_ABSOLUTE,
            variant: Variant::Absolute,
            estimate_order: Default::default(),
            uncertainty: None,
        };
        let groups = vec![vec![CellId::new(0, 0)], vec![CellId::new(0, 1)], vec![CellId::new(0, 2), CellId::new(0, 3)]];
        let mut eps = inproc_network(&board, &groups).unwrap();
        eps[0].publish(CellId::new(0, 0), &[1, 2, 3]).unwrap();
        let soon = Instant::now() + Duration::from_millis(200);
        let mut got = Vec::new();
        assert_eq!(eps[1].poll(soon, &mut |f| got.push(f.to_vec())).unwrap(), 1);
        assert_eq!(got, vec![vec![1, 2, 3]]);
        assert_eq!(eps[2].poll(Instant::now(), &mut |_| {}).unwrap(), 0, "group 2 has no neighbour of (0, 0)");
        // Cell (0, 3) publishes to its neighbour (0, 2), which lives in its own group.
        eps[2].publish(CellId::new(0, 3), &[9]).unwrap();
        assert_eq!(eps[2].poll(soon, &mut |_| {}).unwrap(), 1);
        let dup = vec![vec![CellId::new(0, 0)], vec![CellId::new(0, 0)]];
        assert!(inproc_network(&board, &dup).is_err());
        assert!(inproc_network(&board, &[vec![CellId::new(1, 0)]]).is_err());
    }
}
