//! Zenoh adapter of the cell simulator: one `robot/<robot>/execute`
//! queryable per robot of `cell.toml`, and the live state and contact
//! publications of each grasp.
//!
//! Grasps of one robot run one at a time (a robot has one gripper); the
//! robots of the cell run concurrently.

use crate::robot::{contact_report, lift, SimRobot};
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::CellConfig;
use rfa_shared::ids::ServiceName;
use rfa_shared::keys;
use rfa_shared::msg::{ContactsMsg, ErrorReply, ExecuteOutcome, ExecuteRequest, RobotState};
use rfa_shared::pose::from_planar;
use std::sync::Arc;
use tokio::sync::Mutex;

enum Live {
    State(RobotState),
    Contacts(ContactsMsg),
}

pub async fn run(bus: Bus, cell: CellConfig, instance: String, mut shutdown: Shutdown) -> Result<(), BusError> {
    let mut tasks = Vec::new();
    for rc in &cell.robots {
        let robot = Arc::new(SimRobot::from_config(&cell, &rc.id).expect("robot from its own config"));
        let busy = Arc::new(Mutex::new(()));
        let b = bus.clone();
        let key = keys::robot_execute(bus.cell(), &rc.id);
        let task = bus
            .serve(&key, move |_key, req: ExecuteRequest| {
                let robot = robot.clone();
                let busy = busy.clone();
                let bus = b.clone();
                async move {
                    if let Err(e) = req.part.clone().validate() {
                        return Err(ErrorReply::bad_request(format!("part in the request is invalid: {e}")));
                    }
                    if req.grasp.fingers.len() < 2 {
                        return Err(ErrorReply::bad_request("grasp has fewer than 2 fingers"));
                    }
                    let _one_at_a_time = busy.lock().await;
                    // The mechanics run on a blocking thread; live messages
                    // flow back through a bounded channel and are published
                    // here, in order.
                    let (tx, mut rx) = tokio::sync::mpsc::channel::<Live>(64);
                    let r = robot.clone();
                    let worker = tokio::task::spawn_blocking(move || -> ExecuteOutcome {
                        let robot_id = r.robot.id.clone();
                        let part_id = req.part.id.clone();
                        let radius = req.grasp.finger_radius_mm;
                        let base = r.base_pose_world();
                        let groove = r.groove_height_mm;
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
                                part_in_gripper: from_planar(&snap.part_in_gripper),
                            };
                            let contacts = ContactsMsg {
                                robot: robot_id.clone(),
                                trial: req.trial,
                                simulated_time_s: snap.time_s,
                                contacts: snap.contacts.iter().map(contact_report).collect(),
                            };
                            let _ = tx.blocking_send(Live::State(state));
                            let _ = tx.blocking_send(Live::Contacts(contacts));
                        })
                    });
                    let state_key = keys::robot_state(bus.cell(), &robot.robot.id);
                    let contacts_key = keys::gripper_contacts(bus.cell(), &robot.robot.id);
                    while let Some(msg) = rx.recv().await {
                        let _ = match msg {
                            Live::State(s) => bus.put(&state_key, &s).await,
                            Live::Contacts(c) => bus.put(&contacts_key, &c).await,
                        };
                    }
                    let outcome = worker.await.map_err(|e| ErrorReply::failed(format!("simulation task failed: {e}")))?;
                    tracing::info!(robot = %outcome.robot, trial = outcome.trial, steps = outcome.steps, status = ?outcome.status, "grasp executed");
                    Ok(outcome)
                }
            }, shutdown.clone())
            .await?;
        tasks.push(task);
    }
    let _alive = bus.declare_alive(ServiceName::CellSim, &instance).await?;
    tracing::info!(robots = cell.robots.len(), "cell simulator up");
    shutdown.wait().await;
    for t in tasks {
        t.abort();
    }
    Ok(())
}
