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
//! - `main.rs`: the command line (thin).

pub mod bench;
pub mod calibrate;
pub mod campaign;
pub mod start;
