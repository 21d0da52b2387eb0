//! # rfa-cell-sim: the simulated robot and grooved-finger gripper
//!
//! The robot places the gripper at the planned pose plus a seeded random
//! positioning error; then each finger moves along its approach vector
//! under position control until the part stops it. Where the part ends up
//! is decided by the contact mechanics of [`mechanics`], stepped
//! quasi-statically: the simulator never reads a planned part pose.
//!
//! ## Layout
//! - [`mechanics`]: 6-DOF quasi-static contact stepping of the sheet
//!   between the V grooves' flanks, a second-order cone program per step
//!   (friction cones), contact detection with parry.
//! - [`conic`]: the small dense interior-point solver of those step
//!   programs (clarabel answers where it refuses, and every step with
//!   `sim.step_solver = "clarabel"`).
//! - [`robot`]: the robot's error model and the execution of a grasp command.
//! - [`world`]: what a robot holds between requests (grasp only with an
//!   empty gripper, carry on moves, let go on release).
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the Zenoh adapter (`robot/<robot>/execute`, state and
//!   contact publications).

pub mod conic;
pub mod mechanics;
#[cfg(test)]
mod property_tests;
pub mod robot;
#[cfg(feature = "service")]
pub mod service;
pub mod world;
