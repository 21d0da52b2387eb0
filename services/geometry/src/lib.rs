//! # rfa-geometry: the geometry service
//!
//! Loads sheet-metal part descriptors from `cell-config/parts/*.toml`,
//! validates them and serves the projected 2-D models on the bus.
//!
//! ## Layout
//! - [`descriptor`]: the part descriptor format and its import into a
//!   [`rfa_shared::part::PartModel`] (domain logic, no network).
//! - [`dxf_import`]: DXF flat patterns (LINE, ARC, CIRCLE, LWPOLYLINE) into loops.
//! - [`store`]: the set of loaded parts with versions; re-import on change,
//!   keeping the last good version when an import fails.
//! - [`service`]: the thin Zenoh adapter (`geometry/parts`, `geometry/part/<id>`).

pub mod descriptor;
pub mod dxf_import;
pub mod inspect;
pub mod service;
pub mod sheet3d;
pub mod store;

pub use descriptor::{load_descriptor, DescriptorError};
pub use store::PartStore;
