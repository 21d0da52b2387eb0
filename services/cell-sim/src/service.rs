//! Zenoh adapter of the cell simulator: one `robot/<robot>/execute`
//! queryable per robot of `cell.toml`, and the live state and contact
//! publications of each grasp.
//!
//! Grasps of one robot run one at a time (a robot has one gripper); the
//! robots of the cell run concurrently. What each robot holds, and so what
//! `robot/<robot>/move` carries and `robot/<robot>/release` lets go, is
//! [`crate::world::RobotWorld`]'s rule.

use crate::robot::{contact_report, lift, SimRobot};
use crate::world::RobotWorld;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::CellConfig;
use rfa_shared::ids::ServiceName;
use rfa_shared::keys;
use rfa_shared::msg::{
    ContactsMsg, ErrorReply, ExecuteOutcome, ExecuteRequest, MoveOutcome, MoveRequest, ReleaseOutcome, ReleaseRequest,
    RobotState,
};
use std::sync::Arc;
use tokio::sync::Mutex;

/// Holds a grasp's live states back to `pace` simulated seconds per
/// wall-clock second, so a person watching sees the fingers close; 0
/// never waits. Only the publishing waits: the mechanics and their result
/// are the same at any pace.
struct LivePacer {
    pace: f64,
    start: std::time::Instant,
}

impl LivePacer {
    fn new(pace: f64) -> LivePacer {
        LivePacer { pace, start: std::time::Instant::now() }
    }

    /// Sleeps until simulated time `t_s` is due.
    fn wait_for(&self, t_s: f64) {
        if self.pace > 0.0 {
            let due = self.start + std::time::Duration::from_secs_f64(t_s / self.pace);
            std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
        }
    }
}

enum Live {
    State(RobotState),
    Contacts(ContactsMsg),
}

/// Identifies an execute request by its content (JSON), so that the same
/// request asked again is recognised (see [`RobotWorld::repeated`]).
fn request_fingerprint(req: &ExecuteRequest) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    serde_json::to_string(req).unwrap_or_default().hash(&mut h);
    h.finish()
}

pub async fn run(bus: Bus, cell: CellConfig, instance: String, mut shutdown: Shutdown) -> Result<(), BusError> {
    let mut tasks = Vec::new();
    for rc in &cell.robots {
        let robot = Arc::new(SimRobot::from_config(&cell, &rc.id).expect("robot from its own config"));
        let pace = cell.sim.live_pace;
        let robot_for_moves = robot.clone();
        let world = Arc::new(Mutex::new(RobotWorld::new(rc.id.clone(), robot.base_pose_world())));
        let busy = world.clone();
        // The last live state of this robot's grasp: a move publishes it
        // again at the pose reached, so a watcher sees the part carried.
        let last_state: Arc<std::sync::Mutex<Option<RobotState>>> = Arc::new(std::sync::Mutex::new(None));
        let last_for_grasps = last_state.clone();
        let b = bus.clone();
        let key = keys::robot_execute(bus.cell(), &rc.id);
        let task = bus
            .serve(&key, move |_key, req: ExecuteRequest| {
                let robot = robot.clone();
                let busy = busy.clone();
                let bus = b.clone();
                let last_state = last_for_grasps.clone();
                async move {
                    robot.check_request(&req).map_err(|e| ErrorReply::bad_request(e.to_string()))?;
                    let fingerprint = request_fingerprint(&req);
                    let mut world = busy.lock().await;
                    if let Some(done) = world.repeated(fingerprint) {
                        tracing::info!(robot = %done.robot, trial = done.trial, "grasp request repeated: answered with the grasp already made");
                        return Ok(done);
                    }
                    world.may_grasp().map_err(|e| ErrorReply::bad_request(e.to_string()))?;
                    // The mechanics run on a blocking thread; live messages
                    // flow back through a bounded channel and are published
                    // here, in order.
                    let part_of_request = req.part.id.clone();
                    let (tx, mut rx) = tokio::sync::mpsc::channel::<Live>(64);
                    let r = robot.clone();
                    let worker = tokio::task::spawn_blocking(move || -> ExecuteOutcome {
                        let robot_id = r.robot.id.clone();
                        let part_id = req.part.id.clone();
                        let radius = req.grasp.finger_radius_mm;
                        let base = r.base_pose_world();
                        let groove = r.groove_height_mm;
                        let planned = req.grasp.gripper_in_part.inverse();
                        let rank = req.grasp.rank;
                        let pacer = LivePacer::new(pace);
                        r.execute(&req, &mut |snap, gripper_world| {
                            let state = RobotState {
                                robot: robot_id.clone(),
                                trial: req.trial,
                                simulated_time_s: snap.time_s,
                                base_pose_world: base,
                                tool_pose_world: *gripper_world,
                                finger_centres_mm: snap.finger_centres_mm.iter().map(lift).collect(),
                                finger_radius_mm: radius,
                                groove_height_mm: groove,
                                fingers_locked: snap.locked.clone(),
                                part: Some(part_id.clone()),
                                part_in_gripper: snap.part_in_gripper,
                                planned_part_in_gripper: Some(planned),
                                grasp_rank: Some(rank),
                            };
                            let contacts = ContactsMsg {
                                robot: robot_id.clone(),
                                trial: req.trial,
                                simulated_time_s: snap.time_s,
                                contacts: snap.contacts.iter().map(contact_report).collect(),
                            };
                            let _ = tx.blocking_send(Live::State(state));
                            let _ = tx.blocking_send(Live::Contacts(contacts));
                            pacer.wait_for(snap.time_s);
                        })
                    });
                    let state_key = keys::robot_state(bus.cell(), &robot.robot.id);
                    let contacts_key = keys::gripper_contacts(bus.cell(), &robot.robot.id);
                    while let Some(msg) = rx.recv().await {
                        let _ = match msg {
                            Live::State(s) => {
                                let published = bus.put(&state_key, &s).await;
                                *last_state.lock().unwrap_or_else(|p| p.into_inner()) = Some(s);
                                published
                            }
                            Live::Contacts(c) => bus.put(&contacts_key, &c).await,
                        };
                    }
                    let outcome = worker.await.map_err(|e| ErrorReply::failed(format!("simulation task failed: {e}")))?;
                    world.grasped(part_of_request, &outcome, fingerprint);
                    tracing::info!(robot = %outcome.robot, trial = outcome.trial, steps = outcome.steps, status = ?outcome.status, "grasp executed");
                    Ok(outcome)
                }
            }, shutdown.clone())
            .await?;
        tasks.push(task);

        let (r, w, b) = (robot_for_moves.clone(), world.clone(), bus.clone());
        tasks.push(
            bus.serve(
                &keys::robot_move(bus.cell(), &rc.id),
                move |_key, req: MoveRequest| {
                    let (robot, world, bus, last_state) = (r.clone(), w.clone(), b.clone(), last_state.clone());
                    async move {
                        let mut world = world.lock().await;
                        let (reached, time) = robot.move_tool(&world.tool_pose_world, &req.tool_target_world, req.seed);
                        let carried = world.moved(reached);
                        let moved_state = last_state.lock().unwrap_or_else(|p| p.into_inner()).clone().map(|mut s| {
                            s.tool_pose_world = reached;
                            s.trial = req.trial;
                            s
                        });
                        if let (Some(state), Some(_)) = (moved_state, &carried) {
                            let _ = bus.put(&keys::robot_state(bus.cell(), &robot.robot.id), &state).await;
                        }
                        Ok(MoveOutcome {
                            robot: robot.robot.id.clone(),
                            tool_pose_world: reached,
                            part: carried.as_ref().map(|(p, _)| p.clone()),
                            part_pose_world: carried.map(|(_, pose)| pose),
                            simulated_time_s: time,
                        })
                    }
                },
                shutdown.clone(),
            )
            .await?,
        );
        let (r, w) = (robot_for_moves.clone(), world.clone());
        tasks.push(
            bus.serve(
                &keys::robot_release(bus.cell(), &rc.id),
                move |_key, _req: ReleaseRequest| {
                    let (robot, world) = (r.clone(), w.clone());
                    async move {
                        let released = world.lock().await.release();
                        Ok(ReleaseOutcome { robot: robot.robot.id.clone(), released })
                    }
                },
                shutdown.clone(),
            )
            .await?,
        );
    }
    let _alive = bus.declare_alive(ServiceName::CellSim, &instance).await?;
    tracing::info!(robots = cell.robots.len(), "cell simulator up");
    shutdown.wait().await;
    for t in tasks {
        t.abort();
    }
    Ok(())
}
