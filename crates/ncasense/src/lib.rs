//! # ncasense: decentralized sensing with Neural Cellular Automata on sensor arrays
//!
//! A soft tactile surface made of a grid of inductive coils: each coil is an *agent* that sees
//! only its own reading and its neighbours' states, and by repeating one small learned update
//! rule the agents agree on the centre of an object pressed on the surface.
//!
//! This crate is a facade: it re-exports the workspace's library crates under one name, in the
//! order of the data flow (each crate depends only on those above it):
//!
//! - [`agent`] (`ncasense-agent`, `no_std`): the one definition of an agent's rule, its state,
//!   the board's initial state and the estimate readout;
//! - [`model`] (`ncasense-model`): configuration, weights, safetensors files, quantization;
//! - [`engine`] (`ncasense-engine`): the batched forward and backward passes, and inference;
//! - [`train`] (`ncasense-train`): the pool trainer of the paper;
//! - [`baseline`] (`ncasense-baseline`): the centralized CNN the paper compares against;
//! - [`board`] (`ncasense-board`): the twin of the sensor board, its codes and calibration;
//! - [`dataset`] (`ncasense-data`): the data-set format, the kit importer, splits, generation;
//! - [`device`] (`ncasense-device`): wire protocol, link, simulated board, the live session;
//! - [`experiments`] and [`report`] (`ncasense-eval`): the paper's protocols and its report;
//! - [`firmware`] (`ncasense-firmware`): the agent as C or Rust code for micro-controllers;
//! - [`vision`] (`ncasense-vision`): camera ground truth for recording new data sets.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub use ncasense_agent as agent;
pub use ncasense_baseline as baseline;
pub use ncasense_board as board;
pub use ncasense_data as dataset;
pub use ncasense_device as device;
pub use ncasense_engine as engine;
pub use ncasense_eval::experiments;
pub use ncasense_eval::report;
pub use ncasense_firmware as firmware;
pub use ncasense_model as model;
pub use ncasense_train as train;
pub use ncasense_vision as vision;
