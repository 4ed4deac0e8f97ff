//! # ncasense: decentralized sensing with Neural Cellular Automata on sensor arrays
//!
//! A soft tactile surface made of a grid of inductive coils: each coil is an *agent* that sees
//! only its own reading and its neighbours' states, and by repeating one small learned update
//! rule the agents agree on the centre of an object pressed on the surface. This library holds
//! everything around that rule (which itself lives in the `no_std` crate [`ncasense_agent`]):
//!
//! - [`model`]: configuration, weights, safetensors files with PyTorch names;
//! - [`engine`]: the batched forward pass over whole boards and the backward pass through time;
//! - [`train`]: the pool trainer of the paper (Adam, per-tensor gradient normalisation);
//! - [`baseline`]: the centralized CNN the paper compares against;
//! - [`board`]: the digital twin of the sensor board, its LDC1614 codes and calibration;
//! - [`dataset`]: the data-set format, the reference kit importer, splits and generation;
//! - [`experiments`] and [`report`]: the paper's protocols, statistics, figures and report;
//! - [`firmware`]: the agent as C or Rust code for the board's micro-controllers, and its footprint;
//! - [`device`]: the wire protocol, serial link, simulated board and live sensing;
//! - [`vision`]: camera ground truth for recording new data sets.
#![deny(missing_docs)]

pub mod baseline;
pub mod board;
pub mod dataset;
pub mod device;
pub mod engine;
pub mod experiments;
pub mod firmware;
pub mod model;
pub mod report;
pub mod train;
pub mod vision;

pub use ncasense_agent as agent;
