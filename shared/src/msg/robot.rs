//! Messages of a robot (`robot/<robot>/...`): execute a grasp, move, release, and its state and contacts.

use super::grasp::{Grasp, PoseErrorStd};
use crate::ids::{JobId, PartId, RobotId};
use crate::part::PartModel;
use crate::pose;
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Request of `robot/<robot>/execute`: move the gripper to the planned pose
/// (the robot adds its own positioning error), then close the fingers.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecuteRequest {
    pub job: JobId,
    pub trial: u64,
    /// Seeds the robot's error model for this grasp (reproducible runs).
    pub seed: u64,
    pub part: PartModel,
    /// Where the part lies (world frame) before the grasp.
    #[serde(with = "pose::wire")]
    pub part_pose_world: Isometry3<f64>,
    pub grasp: Grasp,
    /// The station's placement error: where the part really lies is
    /// `part_pose_world` composed with an error drawn from this (seeded).
    #[serde(default)]
    pub placement_error: Option<PoseErrorStd>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ContactReport {
    pub finger: usize,
    /// Contact point in the gripper frame (mm).
    pub point_mm: Point3<f64>,
    /// Unit normal on the part, pointing from the part's edge to the finger.
    pub normal: Vector3<f64>,
    /// Normal force the finger applies (N).
    pub force_n: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum GraspStatus {
    Held,
    Failed { reason: String },
}

/// Reply of `robot/<robot>/execute`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExecuteOutcome {
    pub robot: RobotId,
    pub trial: u64,
    pub status: GraspStatus,
    /// Where the robot really put the gripper (world).
    #[serde(with = "pose::wire")]
    pub gripper_pose_world: Isometry3<f64>,
    /// Part pose in the gripper frame before the fingers moved.
    #[serde(with = "pose::wire")]
    pub part_in_gripper_before: Isometry3<f64>,
    /// Part pose in the gripper frame at the end of the grasp, as the
    /// contact mechanics left it.
    #[serde(with = "pose::wire")]
    pub part_in_gripper_final: Isometry3<f64>,
    pub contacts: Vec<ContactReport>,
    /// Finger travel along its approach vector when it locked (mm).
    pub finger_travel_mm: Vec<f64>,
    /// Finger centres at lock, in the gripper frame, as the gripper's own
    /// encoders read them (mm): with the planned centres they locate the
    /// part in the gripper (deterministic positioning as a measurement).
    #[serde(default)]
    pub finger_centres_mm: Vec<Point2<f64>>,
    pub steps: u64,
    /// Simulated duration of the finger motion (s).
    pub simulated_time_s: f64,
    pub compute_time_s: f64,
    /// How far the held part yields to a push with the fingers locked;
    /// `None` (or absent) when the grasp was not held.
    #[serde(default)]
    pub grasp_compliance: Option<GraspCompliance>,
}

/// A held grasp's compliance: how far the part moves, gripper frame, per
/// unit of a push along each axis with the fingers locked (the locks'
/// stiffness, the contacts' geometry and the support): what a joining
/// tool or a mating part pushing on it moves it by. `None` on an axis the
/// grasp holds only at second order (a first-order push moves it freely
/// until the edges' curvature stops it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraspCompliance {
    pub x_mm_per_n: Option<f64>,
    pub y_mm_per_n: Option<f64>,
    pub z_mm_per_n: Option<f64>,
    pub rx_rad_per_n_mm: Option<f64>,
    pub ry_rad_per_n_mm: Option<f64>,
    pub rz_rad_per_n_mm: Option<f64>,
}

/// Published on `robot/<robot>/state`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobotState {
    pub robot: RobotId,
    pub trial: u64,
    pub simulated_time_s: f64,
    /// The robot's base in the world.
    #[serde(with = "pose::wire")]
    pub base_pose_world: Isometry3<f64>,
    #[serde(with = "pose::wire")]
    pub tool_pose_world: Isometry3<f64>,
    /// Finger centres in the gripper frame (mm).
    pub finger_centres_mm: Vec<Point3<f64>>,
    pub finger_radius_mm: f64,
    pub groove_height_mm: f64,
    pub fingers_locked: Vec<bool>,
    /// Part pose in the gripper frame, if a part is between the fingers.
    pub part: Option<PartId>,
    #[serde(with = "pose::wire")]
    pub part_in_gripper: Isometry3<f64>,
    /// Where the plan puts the part in the gripper frame (the grasp's
    /// `gripper_in_part` inverted): the nominal the part's error is measured
    /// from. `None` (or absent) when no grasp is under way.
    #[serde(default, with = "pose::wire_option")]
    pub planned_part_in_gripper: Option<Isometry3<f64>>,
    /// The solver's rank of the grasp being executed.
    #[serde(default)]
    pub grasp_rank: Option<usize>,
}

/// Published on `gripper/<robot>/contacts`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ContactsMsg {
    pub robot: RobotId,
    pub trial: u64,
    pub simulated_time_s: f64,
    pub contacts: Vec<ContactReport>,
}

/// Request of `robot/<robot>/move`: move the tool (and the part it holds)
/// to a taught pose; the robot adds its repeatability error.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveRequest {
    pub trial: u64,
    pub seed: u64,
    #[serde(with = "pose::wire")]
    pub tool_target_world: Isometry3<f64>,
}

/// Reply of `robot/<robot>/move`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MoveOutcome {
    pub robot: RobotId,
    #[serde(with = "pose::wire")]
    pub tool_pose_world: Isometry3<f64>,
    /// The held part's pose in the world as the cell's metrology measures
    /// it; null when the gripper is empty.
    pub part: Option<PartId>,
    #[serde(default, with = "opt_pose")]
    pub part_pose_world: Option<Isometry3<f64>>,
    /// Simulated duration of the move (s).
    pub simulated_time_s: f64,
}

/// Request of `robot/<robot>/release`: open the fingers.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReleaseRequest {}

/// Reply of `robot/<robot>/release`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReleaseOutcome {
    pub robot: RobotId,
    pub released: Option<PartId>,
}

mod opt_pose {
    use super::*;
    use serde::{Deserializer, Serializer};
    pub fn serialize<S: Serializer>(p: &Option<Isometry3<f64>>, s: S) -> Result<S::Ok, S::Error> {
        p.as_ref().map(pose::PoseWire::from).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Isometry3<f64>>, D::Error> {
        Ok(Option::<pose::PoseWire>::deserialize(d)?.map(Into::into))
    }
}
