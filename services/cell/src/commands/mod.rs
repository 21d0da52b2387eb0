//! The commands of `rfa`, one module each; `main.rs` parses the command
//! line ([`crate::cli`]) and calls them.
//!
//! - [`cell`]: the cell in one process (`rfa`, `rfa run`, `rfa up`), one
//!   service (`rfa serve`), a router (`rfa router`), a job sent to a running
//!   cell (`rfa job`).
//! - [`report`]: a job's summary as a table or one JSON object, and its exit code.
//! - [`solve`]: `rfa solve`, grasps for a part offline, with the diagnosis.
//! - [`parts`]: `rfa parts check`.
//! - [`campaign`], [`calibrate`]: the seed's experiment and the prediction's
//!   calibration, offline on every core.
//! - [`replay`]: a results journal turned into a Rerun recording.
//!
//! Each returns the process's exit code, or an error that `main` prints
//! (exit 2).

use anyhow::Context;
use rfa_monitor::RerunMode;
use rfa_shared::config::ConfigDir;
use std::path::Path;

pub mod calibrate;
pub mod campaign;
pub mod cell;
pub mod parts;
pub mod replay;
pub mod report;
pub mod solve;

pub fn rerun_mode(args: &[String]) -> anyhow::Result<RerunMode> {
    match args {
        [] => Ok(RerunMode::Off),
        [m] => Ok(RerunMode::parse(m, None)?),
        [m, a, ..] => Ok(RerunMode::parse(m, Some(a))?),
    }
}

pub fn load_config(path: &Path) -> anyhow::Result<ConfigDir> {
    ConfigDir::load(path)
        .with_context(|| format!("loading the cell configuration from {} (set --config DIR)", path.display()))
}
