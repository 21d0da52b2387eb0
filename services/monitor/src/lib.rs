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
//! - [`layout`]: the viewer layouts (blueprints: the cell, the close-ups,
//!   the series by unit), written as blueprint entities so views carry their
//!   cameras and hidden entities.
//! - [`scene`]: the cell around the grippers (bases, stations, joining
//!   poses) from `cell-config/`.
//! - [`palette`]: colours that mean the same in every view.
//! - [`readback`]: what a saved recording holds: trials, entities, the
//!   layout's views (for tests).
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the Zenoh adapter: subscribes to `rfa/v1/<cell>/**`,
//!   fetches part geometry from the geometry service once per part version.

pub mod campaign;
pub mod layout;
pub mod palette;
#[cfg(test)]
mod property_tests;
pub mod readback;
pub mod recorder;
pub mod scene;
#[cfg(feature = "service")]
pub mod service;

pub use recorder::{recording_files, Recorder, RecorderError, RerunMode, RerunModeError};
pub use scene::CellScene;
