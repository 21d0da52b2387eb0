//! Zenoh adapter of the geometry service.

use crate::store::PartStore;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::ids::{PartId, ServiceName};
use rfa_shared::keys;
use rfa_shared::msg::{ErrorReply, ListPartsRequest, PartList};
use rfa_shared::part::PartModel;
use serde::Serialize;
use std::sync::{Arc, RwLock};
use std::time::Duration;

/// How often the parts directory is checked for changed descriptors.
pub const RESCAN_PERIOD: Duration = Duration::from_secs(1);

#[derive(Serialize)]
struct GeometryEvent<'a> {
    event: &'a str,
    part: Option<String>,
    version: Option<u64>,
    source: Option<String>,
    error: Option<String>,
}

/// Serves the parts of `store` until `shutdown`.
pub async fn run(bus: Bus, store: PartStore, instance: String, mut shutdown: Shutdown) -> Result<(), BusError> {
    let store = Arc::new(RwLock::new(store));
    let cell = bus.cell().clone();

    // Both keys are read-only, so wildcard queries (discovery) are answered.
    let s = store.clone();
    let parts_key = keys::geometry_parts(&cell);
    let list = bus
        .serve_read(
            &parts_key,
            {
                let k = parts_key.clone();
                move || vec![k.clone()]
            },
            move |_key, _req: ListPartsRequest| {
                let parts = s.read().unwrap().list();
                async move { Ok(PartList { parts }) }
            },
            shutdown.clone(),
        )
        .await?;

    let s = store.clone();
    let listed = store.clone();
    let c = cell.clone();
    let part = bus
        .serve_read(
            &keys::geometry_part_any(&cell),
            move || listed.read().unwrap().list().into_iter().map(|p| keys::geometry_part(&c, &p.id)).collect(),
            move |key: String, _req: ListPartsRequest| {
                let id = keys::last_chunk(&key).to_string();
                let found: Result<PartModel, ErrorReply> = match PartId::new(id.clone()) {
                    Ok(pid) => s.read().unwrap().get(&pid).cloned().ok_or_else(|| {
                        let known: Vec<String> =
                            s.read().unwrap().list().into_iter().map(|p| p.id.to_string()).collect();
                        ErrorReply::not_found(format!(
                            "no part {id:?} in cell-config/parts/ (known: {})",
                            known.join(", ")
                        ))
                    }),
                    Err(e) => Err(ErrorReply::bad_request(e.to_string())),
                };
                async move { found }
            },
            shutdown.clone(),
        )
        .await?;

    let _alive = bus.declare_alive(ServiceName::Geometry, &instance).await?;
    tracing::info!(parts = store.read().unwrap().list().len(), "geometry service up");

    let mut tick = tokio::time::interval(RESCAN_PERIOD);
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = tick.tick() => {
                let report = store.write().unwrap().rescan();
                for (id, version) in report.imported {
                    tracing::info!(part = %id, version, "part imported");
                    let ev = GeometryEvent { event: "imported", part: Some(id.to_string()), version: Some(version), source: None, error: None };
                    let _ = bus.put(&keys::geometry_events(&cell), &ev).await;
                }
                for (path, error) in report.failed {
                    tracing::error!("part import failed (last good version stays served): {error}");
                    let ev = GeometryEvent { event: "import-failed", part: None, version: None, source: Some(path.display().to_string()), error: Some(error) };
                    let _ = bus.put(&keys::geometry_events(&cell), &ev).await;
                }
            }
        }
    }
    list.abort();
    part.abort();
    Ok(())
}
