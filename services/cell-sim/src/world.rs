//! What one simulated robot is doing between requests: where its tool is
//! and which part it holds.
//!
//! The rules live here, not in the bus adapter, so that they can be tested
//! without a network: a robot grasps only with an empty gripper, keeps the
//! part after a grasp that held it, carries it along on every move and lets
//! it go on release.
//!
//! ## Entry points
//! - [`RobotWorld::new`], [`RobotWorld::repeated`] and
//!   [`RobotWorld::may_grasp`] (before a grasp), [`RobotWorld::grasped`]
//!   (after it), [`RobotWorld::moved`], [`RobotWorld::release`].
//!
//! A grasp request asked again (a client whose answer was lost, or that
//! gave up waiting on a robot that hung and came back) gets the outcome of
//! the grasp already made, as long as the robot has done nothing since: a
//! robot never grasps twice for one request.

use nalgebra::Isometry3;
use rfa_shared::ids::{PartId, RobotId};
use rfa_shared::msg::{ExecuteOutcome, GraspStatus};

/// One robot's tool pose (world, mm and rad) and the part in its gripper.
#[derive(Debug, Clone)]
pub struct RobotWorld {
    pub robot: RobotId,
    pub tool_pose_world: Isometry3<f64>,
    /// The held part and its true pose in the gripper (as the mechanics left it).
    held: Option<(PartId, Isometry3<f64>)>,
    /// The last grasp's request (its fingerprint) and outcome, until the
    /// robot moves or releases.
    last_grasp: Option<(u64, ExecuteOutcome)>,
}

/// A grasp asked of a robot whose gripper is not empty.
#[derive(Debug, Clone, PartialEq)]
pub struct AlreadyHolding {
    pub robot: RobotId,
    pub part: PartId,
}

impl std::fmt::Display for AlreadyHolding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "robot {} already holds part {}; release it (robot/{}/release) before grasping",
            self.robot, self.part, self.robot
        )
    }
}

impl std::error::Error for AlreadyHolding {}

impl RobotWorld {
    /// A robot at `tool_pose_world` with an empty gripper.
    pub fn new(robot: RobotId, tool_pose_world: Isometry3<f64>) -> Self {
        RobotWorld { robot, tool_pose_world, held: None, last_grasp: None }
    }

    /// The part held and its pose in the gripper, if any.
    pub fn held(&self) -> Option<&(PartId, Isometry3<f64>)> {
        self.held.as_ref()
    }

    /// The outcome of the grasp last made for the request with fingerprint
    /// `request`, when that was this robot's last action: a repeated
    /// request is answered, not executed again.
    pub fn repeated(&self, request: u64) -> Option<ExecuteOutcome> {
        self.last_grasp.as_ref().filter(|(r, _)| *r == request).map(|(_, o)| o.clone())
    }

    /// Whether a grasp may start: only with an empty gripper.
    pub fn may_grasp(&self) -> Result<(), AlreadyHolding> {
        match &self.held {
            Some((part, _)) => Err(AlreadyHolding { robot: self.robot.clone(), part: part.clone() }),
            None => Ok(()),
        }
    }

    /// After a grasp of `part`: the tool is where the grasp left it, and the
    /// part is held when the grasp held it (where the mechanics put it).
    /// `request` is the request's fingerprint (see [`RobotWorld::repeated`]).
    pub fn grasped(&mut self, part: PartId, outcome: &ExecuteOutcome, request: u64) {
        self.last_grasp = Some((request, outcome.clone()));
        self.tool_pose_world = outcome.gripper_pose_world;
        if outcome.status == GraspStatus::Held {
            self.held = Some((part, outcome.part_in_gripper_final));
        }
    }

    /// After a move that reached `tool_pose_world`: the held part and its
    /// world pose, carried along.
    pub fn moved(&mut self, tool_pose_world: Isometry3<f64>) -> Option<(PartId, Isometry3<f64>)> {
        self.last_grasp = None;
        self.tool_pose_world = tool_pose_world;
        self.held.as_ref().map(|(p, in_gripper)| (p.clone(), tool_pose_world * in_gripper))
    }

    /// Opens the gripper: the part it held, if any.
    pub fn release(&mut self) -> Option<PartId> {
        self.last_grasp = None;
        self.held.take().map(|(p, _)| p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    fn outcome(status: GraspStatus, in_gripper: Isometry3<f64>) -> ExecuteOutcome {
        ExecuteOutcome {
            robot: RobotId::new("robot-a").unwrap(),
            trial: 0,
            status,
            gripper_pose_world: Isometry3::translation(1.0, 2.0, 3.0),
            part_in_gripper_before: Isometry3::identity(),
            part_in_gripper_final: in_gripper,
            contacts: Vec::new(),
            finger_centres_mm: Vec::new(),
            finger_travel_mm: Vec::new(),
            steps: 1,
            simulated_time_s: 0.0,
            compute_time_s: 0.0,
            grasp_compliance: None,
        }
    }

    #[test]
    fn a_held_part_is_carried_and_released_and_blocks_a_second_grasp() {
        let robot = RobotId::new("robot-a").unwrap();
        let part = PartId::new("plate").unwrap();
        let mut w = RobotWorld::new(robot, Isometry3::identity());
        assert!(w.may_grasp().is_ok());
        let in_gripper = Isometry3::translation(0.0, 0.0, -10.0);
        w.grasped(part.clone(), &outcome(GraspStatus::Held, in_gripper), 7);
        assert_eq!(w.tool_pose_world, Isometry3::translation(1.0, 2.0, 3.0));
        // The same request again is answered with that grasp; another is not.
        assert_eq!(w.repeated(7).map(|o| o.part_in_gripper_final), Some(in_gripper));
        assert!(w.repeated(8).is_none());
        let refused = w.may_grasp().unwrap_err();
        assert!(refused.to_string().contains("already holds part plate"), "{refused}");
        let to = Isometry3::new(Vector3::new(100.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.5));
        let (p, pose) = w.moved(to).unwrap();
        assert_eq!(p, part);
        assert!(w.repeated(7).is_none(), "after a move the request is a new one");
        assert!((pose.translation.vector - (to * in_gripper).translation.vector).norm() < 1e-12);
        assert_eq!(w.release(), Some(part));
        assert_eq!(w.release(), None);
        assert!(w.moved(Isometry3::identity()).is_none());
    }

    #[test]
    fn a_failed_grasp_holds_nothing_but_moves_the_tool() {
        let mut w = RobotWorld::new(RobotId::new("robot-b").unwrap(), Isometry3::identity());
        let failed = GraspStatus::Failed { reason: "finger 0 reached its travel limit".into() };
        w.grasped(PartId::new("plate").unwrap(), &outcome(failed, Isometry3::identity()), 1);
        assert!(w.held().is_none());
        assert!(w.may_grasp().is_ok());
        assert_eq!(w.tool_pose_world, Isometry3::translation(1.0, 2.0, 3.0));
    }
}
