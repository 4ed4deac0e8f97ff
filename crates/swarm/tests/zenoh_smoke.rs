//! zenoh transport on loopback: frames published by one session reach the neighbour's session.
#![cfg(feature = "zenoh")]

use std::time::{Duration, Instant};

use ncasense::model::NcaConfig;
use ncasense_swarm::transport::zenoh::{free_loopback_ports, loopback_mesh, ZenohEndpoint};
use ncasense_swarm::{BoardSpec, CellId, StateMessage, Transport};

#[test]
fn two_sessions_exchange_state_frames() {
    let board = BoardSpec::for_config(&NcaConfig::paper_absolute(), 1, 2);
    let ports = free_loopback_ports(2).unwrap();
    let opts = loopback_mesh("smoke", &ports).unwrap();
    let (a, b) = (CellId::new(0, 0), CellId::new(0, 1));
    let mut ea = ZenohEndpoint::open(&board, &[a], &opts[0]).unwrap();
    let mut eb = ZenohEndpoint::open(&board, &[b], &opts[1]).unwrap();
    let msg = StateMessage::new(a, 7, 0, 0, &[1.5; 15]);
    let deadline = Instant::now() + Duration::from_secs(8);
    let mut got = None;
    let mut seq = 0;
    // Subscriptions take a moment to propagate: publish until the first frame arrives.
    while got.is_none() && Instant::now() < deadline {
        let mut m = msg;
        m.sequence = seq;
        seq += 1;
        ea.publish(a, &m.encode()).unwrap();
        eb.poll(Instant::now() + Duration::from_millis(100), &mut |f| got = Some(StateMessage::decode(f))).unwrap();
    }
    let got = got.expect("no frame within 8 s").unwrap();
    assert_eq!(got.cell, a);
    assert_eq!(got.state(), &[1.5; 15]);
    assert!(ea.peers() >= 1 && eb.peers() >= 1);
}
