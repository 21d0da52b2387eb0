//! # rfa-monitor: the cell's traffic, live in the Rerun viewer
//!
//! The only crate of the project that links `rerun`.
//!
//! ## Layout
//! - [`campaign`]: a campaign's recording (`rfa campaign --rerun ...`): the
//!   paper's table as it fills, each case's trials beside its prediction.
//! - [`recorder`]: maps cell messages to Rerun entities (the entity tree of
//!   `docs/monitoring.md`); decodes every payload itself and logs a warning
//!   entry, never a panic, for one it cannot read.
//! - [`readback`]: which trials a saved recording holds (for tests).
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the Zenoh adapter: subscribes to `rfa/v1/<cell>/**`,
//!   fetches part geometry from the geometry service once per part version.

pub mod campaign;
#[cfg(test)]
mod property_tests;
pub mod readback;
pub mod recorder;
#[cfg(feature = "service")]
pub mod service;

pub use recorder::{Recorder, RecorderError, RerunMode, RerunModeError};
