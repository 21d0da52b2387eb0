//! # rfa-sequencer: runs the cell's jobs
//!
//! A job is a series of grasp trials or assemblies: check that the
//! services it needs are alive, fetch the parts, solve their grasps, then
//! for every trial have the robots grasp (and for an assembly present,
//! verify and join) and measure where each part ended up in its gripper
//! against the grasp's nominal pose.
//!
//! ## Layout
//! - [`job`]: the sequence as domain logic over a [`port::CellPort`],
//!   testable without a network.
//! - [`port`]: the cell's services as async calls ([`port::CellPort`]) and
//!   why a call fails ([`port::PortError`]).
//! - [`journal`]: the results journal (JSON lines, synced per trial) and resume.
//! - [`report`]: trial errors and the run summary.
//! - [`slot`]: one job at a time: another job refused while one runs, the
//!   running job's own journal resumed after it.
//! - [`describe`]: the cell's description (robots, jobs, services alive)
//!   that `sequencer/cell` answers.
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the Zenoh adapter: [`port::CellPort`] over the bus, and the
//!   `sequencer/run` and `sequencer/cell` queryables.

pub mod describe;
pub mod job;
pub mod journal;
pub mod port;
#[cfg(all(test, feature = "service"))]
mod property_tests;
pub mod report;
#[cfg(feature = "service")]
pub mod service;
pub mod slot;
