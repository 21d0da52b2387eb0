//! Every Zenoh key expression of the cell, built in one place.
//!
//! Layout: `rfa/v1/<cell>/<area>/...`.
//! - `rfa` first, so one router can carry other traffic without clashes and a
//!   monitor can take everything of ours with `rfa/**`.
//! - `v1` second: a breaking change of a payload bumps it, and old and new
//!   cells can share a router while they are migrated.
//! - `<cell>` third: several cells on one router stay apart, and a monitor of
//!   one cell subscribes to `rfa/v1/<cell>/**` only.
//! - Then the area (`geometry`, `grasp`, `robot`, `gripper`, `sequencer`,
//!   `results`, `alive`), so that access control and recording rules can be
//!   written per area.
//! - Per-entity ids (part, robot, job, trial) are single chunks at the end,
//!   so `*` selects one level (`robot/*/state`: all robots' states).
//!
//! Ids are typed ([`crate::ids`]) and checked to be single key chunks, so no
//! function here can build a key with a stray `/` or wildcard.

use crate::ids::{CellId, JobId, PartId, RobotId, ServiceName};

/// Protocol root; bump `v1` on any breaking payload change.
pub const ROOT: &str = "rfa/v1";

/// `rfa/v1/<cell>/**`: everything of one cell (the monitor's subscription).
pub fn cell_all(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/**")
}

/// Queryable: list of parts and versions.
pub fn geometry_parts(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/geometry/parts")
}

/// Queryable: one part's projected model.
pub fn geometry_part(cell: &CellId, part: &PartId) -> String {
    format!("{ROOT}/{cell}/geometry/part/{part}")
}

/// What the geometry service declares: one queryable answers for every part,
/// so that a new part file needs no new declaration.
pub fn geometry_part_any(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/geometry/part/*")
}

/// Publication: a part was (re-)imported or failed to import.
pub fn geometry_events(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/geometry/events")
}

/// Queryable: solve grasps for a part.
pub fn grasp_solve(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/grasp/solve")
}

/// Publication: the ranked grasps of the latest solve of a part, for
/// monitoring (a query's reply is seen only by the asker).
pub fn grasp_plans(cell: &CellId, part: &PartId) -> String {
    format!("{ROOT}/{cell}/grasp/plans/{part}")
}

/// Queryable: execute a grasp with one robot.
pub fn robot_execute(cell: &CellId, robot: &RobotId) -> String {
    format!("{ROOT}/{cell}/robot/{robot}/execute")
}

/// Queryable: move the tool to a taught pose (presenting a held part).
pub fn robot_move(cell: &CellId, robot: &RobotId) -> String {
    format!("{ROOT}/{cell}/robot/{robot}/move")
}

/// Queryable: open the gripper.
pub fn robot_release(cell: &CellId, robot: &RobotId) -> String {
    format!("{ROOT}/{cell}/robot/{robot}/release")
}

/// Publication: robot, gripper and finger poses.
pub fn robot_state(cell: &CellId, robot: &RobotId) -> String {
    format!("{ROOT}/{cell}/robot/{robot}/state")
}

/// Publication: live contacts of one gripper.
pub fn gripper_contacts(cell: &CellId, robot: &RobotId) -> String {
    format!("{ROOT}/{cell}/gripper/{robot}/contacts")
}

/// Publication: the sequencer's state transitions.
pub fn sequencer_status(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/sequencer/status")
}

/// Queryable: run a job (request: [`crate::msg::RunRequest`], reply: the
/// [`crate::msg::RunSummary`]). Lets a separate process start a job on a
/// sequencer served with `rfa serve sequencer`.
pub fn sequencer_run(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/sequencer/run")
}

/// Queryable: the cell's description (robots, jobs, services alive;
/// [`crate::msg::CellDescription`]). Served by the sequencer, which reads the
/// jobs; read-only, so it answers wildcard queries (`rfa/v1/*/sequencer/cell`
/// finds every cell on a router that allows it).
pub fn cell_description(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/sequencer/cell")
}

/// Publication: one trial's result. Trial is a chunk of its own so a client
/// can take one job with `results/<job>/*`.
pub fn result(cell: &CellId, job: &JobId, trial: u64) -> String {
    format!("{ROOT}/{cell}/results/{job}/{trial}")
}

/// Liveliness token of one service instance. The instance chunk lets two
/// copies of a service (say two cell-sims) be told apart.
pub fn alive(cell: &CellId, service: ServiceName, instance: &str) -> String {
    format!("{ROOT}/{cell}/alive/{service}/{instance}")
}

/// Every liveliness token of a cell.
pub fn alive_all(cell: &CellId) -> String {
    format!("{ROOT}/{cell}/alive/**")
}

/// Decodes a liveliness key back into the service it announces.
pub fn parse_alive(key: &str) -> Option<(ServiceName, String)> {
    match parse(key)? {
        (_, Topic::Alive { service, instance }) => Some((ServiceName::parse(service)?, instance.to_string())),
        _ => None,
    }
}

/// What a key says it carries: the inverse of the builders above, for
/// subscribers that take many keys at once (the monitor's
/// `rfa/v1/<cell>/**`, the liveliness tokens). Ids are borrowed from the key
/// as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic<'k> {
    /// [`robot_state`].
    RobotState { robot: &'k str },
    /// [`gripper_contacts`].
    GripperContacts { robot: &'k str },
    /// [`result`].
    Result { job: &'k str, trial: &'k str },
    /// [`grasp_plans`].
    GraspPlans { part: &'k str },
    /// [`sequencer_status`].
    SequencerStatus,
    /// [`geometry_events`].
    GeometryEvents,
    /// [`alive`]: a liveliness token (the service's name unchecked).
    Alive { service: &'k str, instance: &'k str },
    /// A key of the cell that carries no publication a subscriber reads
    /// (a queryable's) or one this version does not know.
    Other,
}

/// Splits a key of this protocol into its cell and [`Topic`].
///
/// Returns `None` for a key outside `rfa/v1/<cell>/...`.
pub fn parse(key: &str) -> Option<(&str, Topic<'_>)> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let mut chunks = rest.split('/');
    let cell = chunks.next().filter(|c| !c.is_empty())?;
    let tail: Vec<&str> = chunks.collect();
    let topic = match tail.as_slice() {
        ["robot", robot, "state"] => Topic::RobotState { robot },
        ["gripper", robot, "contacts"] => Topic::GripperContacts { robot },
        ["results", job, trial] => Topic::Result { job, trial },
        ["grasp", "plans", part] => Topic::GraspPlans { part },
        ["sequencer", "status"] => Topic::SequencerStatus,
        ["geometry", "events"] => Topic::GeometryEvents,
        ["alive", service, instance] => Topic::Alive { service, instance },
        _ => Topic::Other,
    };
    Some((cell, topic))
}

/// The trailing chunk of a key (the part id of `geometry/part/<part>`).
pub fn last_chunk(key: &str) -> &str {
    key.rsplit('/').next().unwrap_or("")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_inverts_the_publication_builders() {
        let cell = CellId::new("lab").unwrap();
        let robot = RobotId::new("robot-a").unwrap();
        let job = JobId::new("plate-inside-out").unwrap();
        let part = PartId::new("plate").unwrap();
        assert_eq!(parse(&robot_state(&cell, &robot)), Some(("lab", Topic::RobotState { robot: "robot-a" })));
        assert_eq!(parse(&gripper_contacts(&cell, &robot)), Some(("lab", Topic::GripperContacts { robot: "robot-a" })));
        assert_eq!(
            parse(&result(&cell, &job, 7)),
            Some(("lab", Topic::Result { job: "plate-inside-out", trial: "7" }))
        );
        assert_eq!(parse(&grasp_plans(&cell, &part)), Some(("lab", Topic::GraspPlans { part: "plate" })));
        assert_eq!(parse(&sequencer_status(&cell)), Some(("lab", Topic::SequencerStatus)));
        assert_eq!(parse(&geometry_events(&cell)), Some(("lab", Topic::GeometryEvents)));
        assert_eq!(parse(&grasp_solve(&cell)), Some(("lab", Topic::Other)));
        assert_eq!(
            parse(&alive(&cell, ServiceName::Monitor, "x")),
            Some(("lab", Topic::Alive { service: "monitor", instance: "x" }))
        );
        assert_eq!(parse("other/v1/lab/robot/a/state"), None);
        assert_eq!(parse("rfa/v1"), None);
    }

    #[test]
    fn keys_have_the_documented_shape() {
        let c = CellId::new("demo").unwrap();
        let r = RobotId::new("robot-a").unwrap();
        assert_eq!(robot_execute(&c, &r), "rfa/v1/demo/robot/robot-a/execute");
        assert_eq!(result(&c, &JobId::new("j").unwrap(), 7), "rfa/v1/demo/results/j/7");
        let k = alive(&c, ServiceName::GraspSolver, "1234");
        assert_eq!(parse_alive(&k), Some((ServiceName::GraspSolver, "1234".into())));
        assert_eq!(parse_alive("rfa/v1/demo/alive/nope/1"), None);
    }
}
