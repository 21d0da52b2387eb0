//! Zenoh adapter of the monitor.

use crate::recorder::{Recorder, RerunMode};
use crate::scene::CellScene;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::MonitorConfig;
use rfa_shared::ids::{PartId, ServiceName};
use rfa_shared::keys;
use rfa_shared::part::PartModel;
use std::time::Duration;

/// After shutdown, keep draining messages until the bus is quiet this long,
/// so the last results of a run make it into the recording.
pub const DRAIN_QUIET: Duration = Duration::from_millis(300);

/// Records the cell's traffic where `mode` says, around `scene` (the cell's
/// bases, stations and joining poses), as `settings` say (`[monitor]` of
/// cell.toml), until `shutdown`, then drains.
pub async fn run(
    bus: Bus,
    mode: RerunMode,
    scene: CellScene,
    settings: MonitorConfig,
    instance: String,
    mut shutdown: Shutdown,
) -> Result<(), BusError> {
    let mut recorder = Recorder::new(&mode, bus.cell().as_str(), &scene).map_err(|e| BusError::Zenoh(e.to_string()))?;
    recorder.rotate_files_every(settings.trials_per_file);
    let sub = bus.subscribe_raw(&keys::cell_all(bus.cell())).await?;
    let _alive = bus.declare_alive(ServiceName::Monitor, &instance).await?;
    tracing::info!(?mode, "monitor up");
    let mut draining = false;
    loop {
        let next = if draining {
            match tokio::time::timeout(DRAIN_QUIET, sub.recv()).await {
                Ok(m) => m,
                Err(_) => break,
            }
        } else {
            tokio::select! {
                _ = shutdown.wait() => { draining = true; continue; }
                m = sub.recv() => m,
            }
        };
        let Some((key, payload)) = next else { break };
        if let Some((robot, part)) = recorder.handle(&key, &payload) {
            if let Ok(pid) = PartId::new(part) {
                if recorder.needs_part(&robot, pid.as_str()) && !draining {
                    match bus
                        .request::<_, PartModel>(
                            &keys::geometry_part(bus.cell(), &pid),
                            &serde_json::json!({}),
                            Duration::from_secs(5),
                        )
                        .await
                    {
                        Ok(model) => recorder.log_part(&robot, &model),
                        Err(e) => tracing::warn!("monitor: cannot fetch part {pid}: {e}"),
                    }
                }
            }
        }
    }
    recorder.close();
    tracing::info!(rejected = recorder.rejected, "monitor closed its recording");
    Ok(())
}
