//! Zenoh adapter of the grasp solver: `grasp/solve`.
//!
//! The part is fetched from the geometry service on every request (a small
//! message) so that a re-imported part is never solved at a stale version;
//! solutions are cached per (part, version, request).

use crate::solve_with;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::ids::ServiceName;
use rfa_shared::keys;
use rfa_shared::msg::{ErrorReply, SolveReply, SolveRequest};
use rfa_shared::part::PartModel;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub async fn run(
    bus: Bus,
    instance: String,
    request_timeout: Duration,
    mut shutdown: Shutdown,
) -> Result<(), BusError> {
    const GEOMETRY_WAIT: Duration = Duration::from_secs(5);
    let cache: Arc<Mutex<HashMap<String, SolveReply>>> = Arc::default();
    let geometry_seen = Arc::new(AtomicBool::new(false));
    let b = bus.clone();
    let task = bus
        .serve(&keys::grasp_solve(bus.cell()), move |_key, req: SolveRequest| {
            let bus = b.clone();
            let cache = cache.clone();
            let geometry_seen = geometry_seen.clone();
            async move {
                // Right after start-up this session may not have heard of the
                // geometry service yet; its liveliness token, declared after its
                // queryables, says it can answer. Once seen, later requests skip
                // the wait; a dead service is reported after this short wait,
                // not the full request timeout.
                if !geometry_seen.load(Ordering::Relaxed)
                    && bus.wait_for(&[ServiceName::Geometry], GEOMETRY_WAIT.min(request_timeout)).await.is_ok()
                {
                    geometry_seen.store(true, Ordering::Relaxed);
                }
                let part: PartModel = bus
                    .request(&keys::geometry_part(bus.cell(), &req.part), &serde_json::json!({}), request_timeout)
                    .await
                    .map_err(|e| match e {
                        BusError::Remote { reply, .. } => reply,
                        other => ErrorReply { kind: "unavailable".into(), message: format!("geometry service: {other}") },
                    })?;
                let cache_key = format!("{}@{}:{}", part.id, part.version, serde_json::to_string(&req).unwrap_or_default());
                if let Some(hit) = cache.lock().unwrap().get(&cache_key) {
                    return Ok(hit.clone());
                }
                let solved = tokio::task::spawn_blocking(move || {
                    let r = solve_with(&part, &req);
                    (part, r)
                })
                .await
                .map_err(|e| ErrorReply::failed(format!("solver task failed: {e}")))?;
                let (part, result) = solved;
                let (grasps, stats) = result.map_err(|e| ErrorReply::failed(e.to_string()))?;
                tracing::info!(part = %part.id, samples = stats.samples, solutions = stats.solutions_found, t_s = stats.compute_time_s, "solved");
                let reply = SolveReply {
                    part: part.id.clone(),
                    part_version: part.version,
                    grasps,
                    rejected: stats.rejected,
                    samples: stats.samples,
                    solutions_found: stats.solutions_found,
                    compute_time_s: stats.compute_time_s,
                };
                cache.lock().unwrap().insert(cache_key, reply.clone());
                if let Err(e) = bus.put(&keys::grasp_plans(bus.cell(), &reply.part), &reply).await {
                    tracing::warn!("grasp plans not published: {e}");
                }
                Ok(reply)
            }
        }, shutdown.clone())
        .await?;
    let _alive = bus.declare_alive(ServiceName::GraspSolver, &instance).await?;
    tracing::info!("grasp solver up");
    shutdown.wait().await;
    task.abort();
    Ok(())
}
