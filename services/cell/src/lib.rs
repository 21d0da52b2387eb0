//! # rfa-cell: the `rfa` command
//!
//! The top floor of the house: it links every service (and is the only crate
//! that does) so that the whole cell can run in one process, and it runs
//! single services, a router, and job clients.
//!
//! ## Layout
//! - [`start`]: start any set of services on one bus, stop them cleanly.
//! - [`bench`]: the echo server of the bus benchmark.
//! - [`campaign`]: the seed paper's experiment, in process on every core.
//! - [`calibrate`]: the grasp prediction against the simulator, in process.
//! - [`cli`]: the command line's arguments (clap).
//! - [`commands`]: one module per command, each returning the exit code.
//! - [`stdout`]: printing that a closed pipe (`rfa solve | head`) does not
//!   turn into a panic.
//! - `main.rs`: logging, parsing, the runtime, the dispatch (thin).

#[macro_use]
pub mod stdout;

pub mod bench;
pub mod calibrate;
pub mod campaign;
pub mod cli;
pub mod commands;
pub mod start;
