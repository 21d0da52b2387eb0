//! Zenoh adapter of the grasp solver: `grasp/solve`.
//!
//! The part is fetched from the geometry service on every request (a small
//! message) so that a re-imported part is never solved at a stale version;
//! solutions are cached per (part, version, request), the last
//! `cache_entries` of them.
//!
//! Requests come off the network, so what one may cost is bounded before
//! any work (cell.toml's `[solver_service]`, [`Limits`], and
//! [`crate::admission::admit`]):
//! Algorithm 1's tuples, the results asked for, and how many solves run or
//! wait at once. Each refusal names the bound and the setting to change.

use crate::solve_with;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::ids::ServiceName;
use rfa_shared::keys;
use rfa_shared::msg::{ErrorReply, SolveReply, SolveRequest};
use rfa_shared::part::PartModel;
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub use crate::admission::{admit, Limits};

/// The last `capacity` replies, by request.
struct ReplyCache {
    capacity: usize,
    replies: HashMap<String, SolveReply>,
    order: VecDeque<String>,
}

impl ReplyCache {
    fn get(&self, key: &str) -> Option<SolveReply> {
        self.replies.get(key).cloned()
    }
    fn insert(&mut self, key: String, reply: SolveReply) {
        if self.capacity == 0 {
            return;
        }
        if self.replies.insert(key.clone(), reply).is_none() {
            self.order.push_back(key);
        }
        while self.order.len() > self.capacity {
            if let Some(old) = self.order.pop_front() {
                self.replies.remove(&old);
            }
        }
    }
}

pub async fn run(
    bus: Bus,
    instance: String,
    request_timeout: Duration,
    limits: Limits,
    mut shutdown: Shutdown,
) -> Result<(), BusError> {
    const GEOMETRY_WAIT: Duration = Duration::from_secs(5);
    let cache = Arc::new(Mutex::new(ReplyCache {
        capacity: limits.cache_entries,
        replies: HashMap::new(),
        order: VecDeque::new(),
    }));
    let concurrent = match limits.concurrent_solves {
        0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        n => n,
    };
    let solving = Arc::new(tokio::sync::Semaphore::new(concurrent));
    let in_flight = Arc::new(AtomicUsize::new(0));
    let limits = Arc::new(limits);
    let geometry_seen = Arc::new(AtomicBool::new(false));
    let b = bus.clone();
    let task = bus
        .serve(&keys::grasp_solve(bus.cell()), move |_key, req: SolveRequest| {
            let bus = b.clone();
            let cache = cache.clone();
            let geometry_seen = geometry_seen.clone();
            let (solving, in_flight, limits) = (solving.clone(), in_flight.clone(), limits.clone());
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
                        other => ErrorReply::unavailable(format!("geometry service: {other}")),
                    })?;
                let cache_key = format!("{}@{}:{}", part.id, part.version, serde_json::to_string(&req).unwrap_or_default());
                if let Some(hit) = cache.lock().unwrap().get(&cache_key) {
                    return Ok(hit);
                }
                admit(&part, &req, &limits).map_err(|e| ErrorReply::bad_request(e.to_string()))?;
                let waiting_room = concurrent + limits.queued_solves;
                let ahead = in_flight.fetch_add(1, Ordering::SeqCst);
                let _counted = InFlight(in_flight.clone());
                if ahead >= waiting_room {
                    return Err(ErrorReply::unavailable(format!(
                        "the solver is busy: {} solves running and {} waiting, its limit (cell.toml [solver_service]); retry later",
                        concurrent, limits.queued_solves
                    )));
                }
                let _permit = solving.acquire().await.map_err(|_| ErrorReply::failed("the solver is shutting down"))?;
                let solved = tokio::task::spawn_blocking(move || {
                    let r = solve_with(&part, &req);
                    (part, r)
                })
                .await
                .map_err(|e| ErrorReply::failed(format!("solver task failed: {e}")))?;
                let (part, result) = solved;
                let (grasps, stats) = result.map_err(|e| ErrorReply::failed(e.to_string()))?;
                tracing::info!(part = %part.id, searched = %stats.searched, solutions = stats.solutions_found, t_s = stats.compute_time_s, "solved");
                let reply = stats.into_reply(&part, grasps);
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

/// Counts a request out of the solver's waiting room when it ends, however
/// it ends (reply, error or a dropped query).
struct InFlight(Arc<AtomicUsize>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reply_cache_keeps_only_the_latest_replies() {
        let mut cache = ReplyCache { capacity: 3, replies: HashMap::new(), order: VecDeque::new() };
        let reply = |n: usize| SolveReply {
            part: rfa_shared::ids::PartId::new("t").unwrap(),
            part_version: n as u64,
            grasps: vec![],
            rejected: vec![],
            searched: rfa_shared::msg::Searched::Features(0),
            solutions_found: 0,
            compute_time_s: 0.0,
        };
        for n in 0..10 {
            cache.insert(format!("k{n}"), reply(n));
            cache.insert(format!("k{n}"), reply(n));
        }
        assert_eq!(cache.replies.len(), 3);
        assert!(cache.get("k6").is_none());
        assert_eq!(cache.get("k9").unwrap().part_version, 9);
    }
}
