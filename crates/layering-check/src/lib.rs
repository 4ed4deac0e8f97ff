//! No code: this crate holds one test, `tests/layering.rs`, that reads the workspace's sources
//! and checks that its import structure follows the data flow (see that file).
#![forbid(unsafe_code)]
