//! Starting services on a bus.

use rfa_monitor::RerunMode;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::ConfigDir;
use rfa_shared::ids::ServiceName;
use std::time::Duration;
use tokio::task::JoinHandle;

/// Instance id of this process's services: distinct per process, so two
/// copies of a service on one router have distinct liveliness tokens.
pub fn instance_id() -> String {
    format!("pid{}", std::process::id())
}

/// Starts one service as a task on `bus`.
pub fn spawn_service(
    name: ServiceName,
    bus: Bus,
    config: &ConfigDir,
    rerun: &RerunMode,
    shutdown: Shutdown,
) -> JoinHandle<Result<(), BusError>> {
    let instance = instance_id();
    let config = config.clone();
    let rerun = rerun.clone();
    tokio::spawn(async move {
        match name {
            ServiceName::Geometry => {
                let (store, report) = rfa_geometry::PartStore::open(config.parts_dir());
                for (path, err) in &report.failed {
                    tracing::error!("{}: part not loaded: {err}", path.display());
                }
                rfa_geometry::service::run(bus, store, instance, shutdown).await
            }
            ServiceName::GraspSolver => {
                let timeout = Duration::from_secs_f64(config.cell.cell.request_timeout_s);
                let limits = config.cell.solver_service.clone();
                rfa_grasp_solver::service::run(bus, instance, timeout, limits, shutdown).await
            }
            ServiceName::CellSim => {
                let mut cell = config.cell.clone();
                // A viewer watching this process's run live: grasps at a
                // pace a person can follow (unless cell.toml sets one).
                let live = matches!(rerun, RerunMode::Spawn | RerunMode::Connect(_) | RerunMode::Serve(_));
                if live && cell.sim.live_pace == 0.0 {
                    cell.sim.live_pace = rfa_shared::config::SimConfig::WATCHED_PACE;
                }
                rfa_cell_sim::service::run(bus, cell, instance, shutdown).await
            }
            ServiceName::Sequencer => rfa_sequencer::service::run(bus, config, instance, shutdown).await,
            ServiceName::Monitor => {
                let scene = rfa_monitor::CellScene::from_config(&config);
                rfa_monitor::service::run(bus, rerun, scene, config.cell.monitor.clone(), instance, shutdown).await
            }
        }
    })
}

/// A service of this process that did not stop cleanly.
#[derive(Debug, thiserror::Error)]
pub enum ServiceStopped {
    /// It returned an error.
    #[error("{service}: {error}")]
    Failed { service: ServiceName, error: BusError },
    /// Its task panicked or was cancelled.
    #[error("{service} task: {error}")]
    Aborted { service: ServiceName, error: tokio::task::JoinError },
}

/// Waits for every service task.
///
/// # Errors
/// The first service that did not stop cleanly (every error is logged).
pub async fn join_all(handles: Vec<(ServiceName, JoinHandle<Result<(), BusError>>)>) -> Result<(), ServiceStopped> {
    let mut first = Ok(());
    for (service, h) in handles {
        let stopped = match h.await {
            Ok(Ok(())) => continue,
            Ok(Err(error)) => ServiceStopped::Failed { service, error },
            Err(error) => ServiceStopped::Aborted { service, error },
        };
        tracing::error!("{stopped}");
        if first.is_ok() {
            first = Err(stopped);
        }
    }
    first
}
