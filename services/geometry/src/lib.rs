//! # rfa-geometry: the geometry service
//!
//! Loads sheet-metal part descriptors from `cell-config/parts/*.toml` (and
//! the DXF flat patterns and STL/OBJ meshes they name), validates them and
//! serves their projected 2-D models on the bus.
//!
//! ## Layout
//! - [`descriptor`]: the part descriptor format and its import into a
//!   [`rfa_shared::part::PartModel`] (domain logic, no network).
//! - [`dxf_import`]: DXF flat patterns into loops with exact arcs (every
//!   entity kind CAD exports for a cut contour; bend lines skipped by layer).
//! - [`loops`]: imported loops into the outline and its holes (DXF and
//!   meshes alike), circles as polygons.
//! - [`sheet3d`]: bent parts: meshes and folded flat patterns, the view
//!   along a face's normal, and their projection with sheet heights.
//! - [`inspect`]: a loaded part summarised for `rfa parts check` (holes by
//!   kind, areas, inscribed circles, projection).
//! - [`store`]: the set of loaded parts with versions; re-import on change,
//!   keeping the last good version when an import fails.
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the thin Zenoh adapter (`geometry/parts`, `geometry/part/<id>`,
//!   both answering wildcard queries).

pub mod descriptor;
pub mod dxf_import;
pub mod inspect;
pub mod loops;
#[cfg(test)]
mod property_tests;
#[cfg(feature = "service")]
pub mod service;
pub mod sheet3d;
pub mod store;

pub use descriptor::{load_descriptor, DescriptorError};
pub use store::PartStore;
