//! # rfa-shared: the common floor of the virtual RFA cell
//!
//! Every service of the cell meets the others only through the types and the
//! bus of this crate: services never depend on each other's crates.
//!
//! ## Layout
//! - [`ids`]: typed identifiers (cells, parts, robots, jobs, services).
//! - [`pose`]: poses as nalgebra `Isometry3<f64>` in millimetres and radians,
//!   with their JSON wire form.
//! - [`part`]: sheet-metal part models (2-D loops in mm) and their validation.
//! - [`msg`]: every message that crosses the bus (serde, JSON).
//! - [`grasp_settings`]: what a grasp is planned, ranked and predicted with
//!   (modes, criteria, the gripper's kinematics, error sources) and their
//!   defaults, used by both the messages and the config files.
//! - [`config`]: `cell-config/` (cell.toml, parts/, jobs/) loading with errors
//!   that name the file and the setting to change.
//! - [`diagnosis`]: whether a grasp locates its part within a tolerance,
//!   why not in words, and the changes worth solving.
//! - [`gripper`]: gripper kinematics both the solver and the simulator use
//!   (the parallel jaw's layout, whether a finger presses into its contacts).
//! - [`stats`]: sample spreads of pose errors, seed mixing for per-trial
//!   streams.
//! - [`keys`]: every Zenoh key expression, built in one place.
//! - `bus` (feature `bus`): the small layer over Zenoh: sessions, typed JSON
//!   publish / subscribe, request / reply with timeout, liveliness.
//!
//! The domain modules (everything but `bus`) never touch Zenoh. The `bus`
//! feature is off by default: the services' domain libraries build without
//! zenoh, and only their adapters (each service's `service` feature, on by
//! default) and the CLI turn it on.
//!
//! ## Units
//! Lengths are millimetres, angles radians, forces newtons, times seconds,
//! everywhere. Field names carry the unit (`_mm`, `_rad`, `_n`, `_s`) where a
//! bare number could be misread.

#[cfg(feature = "bus")]
pub mod bus;
pub mod config;
pub mod diagnosis;
pub mod grasp_settings;
pub mod gripper;
pub mod ids;
pub mod keys;
pub mod msg;
pub mod part;
pub mod pose;
#[cfg(test)]
mod property_tests;
pub mod stats;

pub use ids::{CellId, JobId, PartId, RobotId, ServiceName};
