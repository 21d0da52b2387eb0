//! Every message that crosses the bus. JSON (serde), `application/json`.
//! Units are in the field names: `_mm`, `_rad`, `_n` (newtons), `_s`.
//! Poses use the wire form of [`crate::pose`]. `docs/protocol.md` documents
//! each message with the key it travels on.

use crate::grasp_settings::{
    default_finger_radius, default_fingers, default_fraction, default_groove_angle, default_max_results,
    default_spacing,
};
use crate::ids::{JobId, PartId, RobotId, ServiceName};
use crate::part::PartModel;
use crate::pose::{self, PoseError6};
use nalgebra::{Isometry3, Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Error reply of any queryable: what was wrong with the request.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ErrorReply {
    /// Machine-readable kind (kebab-case on the wire).
    pub kind: ErrorKind,
    /// Human-readable explanation, naming the field or setting at fault.
    pub message: String,
}

/// What kind of error an [`ErrorReply`] is: whether asking again can help.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorKind {
    /// The request is wrong (a field out of range, unknown, malformed):
    /// the same request will fail again.
    BadRequest,
    /// What the request names (a part, a job) does not exist.
    NotFound,
    /// The work failed (no grasp, a job's trial); the message says why.
    Failed,
    /// A service this one needs is not answering, or this one is busy:
    /// the same request may succeed later.
    Unavailable,
    /// A kind this build does not know (a newer peer's).
    #[serde(other)]
    Other,
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ErrorKind::BadRequest => "bad-request",
            ErrorKind::NotFound => "not-found",
            ErrorKind::Failed => "failed",
            ErrorKind::Unavailable => "unavailable",
            ErrorKind::Other => "other",
        })
    }
}

impl ErrorReply {
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::BadRequest, message: message.into() }
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::NotFound, message: message.into() }
    }
    pub fn failed(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Failed, message: message.into() }
    }
    pub fn unavailable(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Unavailable, message: message.into() }
    }
}

// ---------------------------------------------------------------- geometry

/// Request payload of `geometry/parts` (may be empty).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ListPartsRequest {}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartSummary {
    pub id: PartId,
    pub version: u64,
    pub name: String,
    pub size_mm: [f64; 2],
    pub thickness_mm: f64,
}

/// Reply of `geometry/parts`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PartList {
    pub parts: Vec<PartSummary>,
}

/// Reply of `geometry/part/<part>`: the projected part.
pub type PartReply = PartModel;

// ------------------------------------------------------------------- grasp

/// The grasp settings a [`SolveRequest`] carries, defined in
/// [`crate::grasp_settings`].
pub use crate::grasp_settings::{
    Algorithm, ErrorSources, GraspMode, GraspOrder, GripperKinematics, PoseErrorStd, RankingWeights, SolutionCriterion,
};

/// Request of `grasp/solve`. Every field but `part` has a default.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    pub part: PartId,
    #[serde(default)]
    pub mode: GraspMode,
    #[serde(default = "default_fingers")]
    pub fingers: usize,
    /// Finger radius at the sheet (mm); 0 is the paper's point contact.
    #[serde(default = "default_finger_radius")]
    pub finger_radius_mm: f64,
    /// Discretization spacing h of Algorithm 1 (mm).
    #[serde(default = "default_spacing")]
    pub spacing_mm: f64,
    /// Report solutions whose perimeter is at least this fraction of the best.
    #[serde(default = "default_fraction")]
    pub min_perimeter_fraction: f64,
    #[serde(default)]
    pub criterion: SolutionCriterion,
    #[serde(default = "default_max_results")]
    pub max_results: usize,
    #[serde(default)]
    pub algorithm: Algorithm,
    /// The gripper the grasp is for: `independent` fingers (Algorithm 1's
    /// own assumption) or the seed's `parallel-jaw`, whose approach
    /// directions are fixed by the jaws; grasps it cannot reach are
    /// rejected with that reason.
    #[serde(default)]
    pub gripper: GripperKinematics,
    /// Included angle of the fingers' V grooves (rad), for the 3-D
    /// certification of the grasp.
    #[serde(default = "default_groove_angle")]
    pub groove_included_angle_rad: f64,
    /// How certified grasps are ranked.
    #[serde(default)]
    pub ranking: RankingWeights,
    /// Grasps whose convergent region (`GraspQuality::convergent_region_mm`)
    /// is smaller than this (mm) are rejected: Section 2.4 of the seed asks
    /// for a region larger than the initial positioning error. 0 = off.
    #[serde(default)]
    pub min_convergent_region_mm: f64,
    /// Height of the fingers' V grooves along their axes (mm), for the
    /// out-of-plane convergent region (groove height − sheet thickness);
    /// 0 = unknown (not checked).
    #[serde(default)]
    pub groove_height_mm: f64,
    /// What varies from grasp to grasp (start pose, fingers, part edges,
    /// friction) and the fingers' force: the inputs of every grasp's
    /// [`GraspPrediction`]. Default: `cell-config/cell.toml` as shipped.
    #[serde(default)]
    pub errors: ErrorSources,
    /// How certified grasps are ordered: by `score` (the default here:
    /// Algorithm 1's order with the default weights) or by `prediction`
    /// (probability of the planned end state, then predicted 99 % error in
    /// 5 % steps, then the convergent region, then the score; what jobs ask
    /// for by default).
    #[serde(default)]
    pub order: GraspOrder,
}

/// What a grasp is predicted to do, before any robot moves: the solver's
/// model of the force-limited fingers' end state (`docs/prediction.md`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct GraspPrediction {
    /// Where the part is expected to end in the planned contact set,
    /// relative to its nominal pose in the gripper (part frame, as
    /// `TrialResult::after`): the force balance of the fingers, which a
    /// finger on a smooth edge reaches away from its planned point.
    pub planned_bias_mm: StdMm,
    pub planned_bias_mrad: StdMrad,
    /// Standard deviation of the part's pose after the grasp in the planned
    /// contact set, per axis, about the part frame's origin (the spread of
    /// `TrialResult::after`).
    pub after_std_mm: StdMm,
    pub after_std_mrad: StdMrad,
    /// Probability that the grasp ends in its planned contact set.
    pub planned_probability: f64,
    /// The other stable end states the model finds, most likely first.
    pub other_end_states: Vec<EndState>,
    /// Largest displacement of any outline vertex from its nominal place
    /// (mm, as `TrialResult::final_error_mm`) that 99 % of grasps stay
    /// under, every end state included.
    pub error_p99_mm: f64,
    /// The same in the planned contact set alone.
    pub planned_error_p99_mm: f64,
    /// The distribution of that largest displacement, every end state
    /// included: `[fraction, mm]` pairs (a fraction of grasps stays under mm).
    #[serde(default)]
    pub error_percentiles_mm: Vec<[f64; 2]>,
    /// Fingers seated in a corner (two edges each): they locate by the
    /// corner's geometry; the others by the balance of the fingers' forces.
    pub wedged_fingers: usize,
    /// What limits the accuracy, in words, largest first.
    pub limits: Vec<String>,
}

impl GraspPrediction {
    /// The 99 % error reported when the model cannot place the grasp (mm):
    /// larger than any tolerance.
    pub const UNKNOWN_ERROR_MM: f64 = 1e3;

    /// The model found no balance for the planned contacts (the part would
    /// slide away from the plan), so its errors are unknown.
    pub fn is_unbalanced(&self) -> bool {
        self.error_p99_mm >= Self::UNKNOWN_ERROR_MM
    }

    /// The predicted fraction of grasps whose largest outline displacement
    /// stays within `tolerance_mm` (interpolated in `error_percentiles_mm`).
    pub fn fraction_within(&self, tolerance_mm: f64) -> f64 {
        let p = &self.error_percentiles_mm;
        match (p.first(), p.last()) {
            (Some(first), Some(last)) => {
                if tolerance_mm < first[1] {
                    return first[0] * (tolerance_mm / first[1].max(1e-12)).clamp(0.0, 1.0);
                }
                if tolerance_mm >= last[1] {
                    return 1.0;
                }
                for w in p.windows(2) {
                    let ([f0, e0], [f1, e1]) = (w[0], w[1]);
                    if tolerance_mm < e1 {
                        let t = if e1 > e0 { (tolerance_mm - e0) / (e1 - e0) } else { 1.0 };
                        return f0 + (f1 - f0) * t;
                    }
                }
                last[0]
            }
            _ => 0.0,
        }
    }
}

/// A stable end state other than the planned one.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EndState {
    /// The finger that ends elsewhere than planned.
    pub finger: usize,
    /// In words: where the finger ends and why.
    pub description: String,
    pub probability: f64,
    /// Median largest outline displacement (mm) in this state.
    pub error_mm: f64,
}

impl SolveRequest {
    pub fn new(part: PartId) -> Self {
        SolveRequest {
            part,
            mode: GraspMode::InsideOut,
            fingers: default_fingers(),
            finger_radius_mm: default_finger_radius(),
            spacing_mm: default_spacing(),
            min_perimeter_fraction: default_fraction(),
            criterion: SolutionCriterion::MaximalLengths,
            max_results: default_max_results(),
            algorithm: Algorithm::Exact,
            gripper: GripperKinematics::Independent,
            groove_included_angle_rad: default_groove_angle(),
            ranking: RankingWeights::default(),
            min_convergent_region_mm: 0.0,
            groove_height_mm: 0.0,
            errors: ErrorSources::default(),
            order: GraspOrder::default(),
        }
    }
}

/// One finger of a planned grasp, in the part frame (2-D, mm).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FingerPlan {
    /// Planned finger centre at the end of the grasp.
    pub centre_mm: Point2<f64>,
    /// Planned contact points on the part's edges (one, or two in a corner).
    pub contacts_mm: Vec<Point2<f64>>,
    /// Unit approach direction: the finger moves along it while grasping.
    pub approach: Vector2<f64>,
    /// Index of the part loop the finger sits in.
    pub loop_index: usize,
    /// Height (mm) of the groove's centre above the part's projection plane:
    /// the sheet's height at the finger's contacts (0 for flat parts; from
    /// the geometry service's sheet heights for bent ones).
    #[serde(default)]
    pub height_mm: f64,
}

/// Whether a grasp immobilises the part (see the solver's `certify`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct Closure {
    /// First-order form closure of the contact wrenches.
    pub first_order: bool,
    /// Rank of the contact wrench matrix (3 = every planar motion resisted).
    pub rank: usize,
    pub contacts: usize,
    /// Why it is not closed.
    pub reason: Option<String>,
    /// First-order form closure of the 3-D wrenches of the V-groove
    /// contacts (two flanks per planar contact): rank 6 and a strictly
    /// positive balance. Every returned grasp has it.
    #[serde(default)]
    pub first_order_3d: bool,
    #[serde(default)]
    pub rank_3d: usize,
    /// Closed at second order (Rimon-Burdick): first order leaves one free
    /// motion (three fingers on smooth edges: a rotation about the point
    /// where their normals meet) and the curvature form, weighted by the
    /// equilibrium forces, is negative along it, so that motion makes a
    /// finger penetrate.
    #[serde(default)]
    pub second_order: bool,
    /// The weighted curvature form along the free motion (1/mm: the gap's
    /// second derivative per mm of the fastest finger's displacement);
    /// negative = immobilised; 0 when first order decides.
    #[serde(default)]
    pub curvature_form_per_mm: f64,
}

impl Closure {
    /// The part is immobilised: at first order, or at second order by curvature.
    pub fn holds(&self) -> bool {
        self.first_order || self.second_order
    }
}

/// How good a grasp is.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct GraspQuality {
    /// Margin of the closure LP (0 = not closed).
    pub lp_margin: f64,
    /// Worst displacement of the part's outline per mm of one finger's
    /// position error (mm/mm).
    pub sensitivity_mm_per_mm: f64,
    /// σ_min / σ_max of the contact wrench matrix.
    pub min_singular_ratio: f64,
    /// Ferrari-Canny ε: radius of the largest ball about the origin inside
    /// the convex hull of the planar unit contact wrenches (torques over the
    /// part's half size); 0 when not closed. Larger resists any
    /// disturbance better.
    #[serde(default)]
    pub epsilon: f64,
    /// The ranking score (see `RankingWeights`).
    #[serde(default)]
    pub score: f64,
    /// Convergent region (mm): the smallest distance, over the fingers and
    /// both directions along the curve of finger centres, that a finger
    /// can start away from its contact and still be driven back to it by
    /// the lengths it maximises (inside-out) or minimises (outside-in),
    /// the other fingers in place. Compare it with the expected initial
    /// positioning error.
    #[serde(default)]
    pub convergent_region_mm: f64,
    /// Out-of-plane convergent region (mm): the groove's height minus the
    /// sheet's thickness (Section 2.4 of the seed), how far across its plane
    /// the sheet may start and still slide into the grooves; 0 when the
    /// request gives no groove height.
    #[serde(default)]
    pub convergent_region_z_mm: f64,
}

/// A ranked grasp.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Grasp {
    /// 1 = best.
    pub rank: usize,
    pub mode: GraspMode,
    pub fingers: Vec<FingerPlan>,
    /// Perimeter of the polygon of finger centres (mm).
    pub perimeter_mm: f64,
    pub finger_radius_mm: f64,
    #[serde(default)]
    pub closure: Closure,
    #[serde(default)]
    pub quality: GraspQuality,
    /// Pose of the gripper frame in the part frame when the grasp is
    /// complete: origin at the centroid of the finger centres, x towards
    /// finger 0, z along the part normal.
    #[serde(with = "pose::wire")]
    pub gripper_in_part: Isometry3<f64>,
    /// What the grasp is predicted to do with the request's error sources;
    /// every grasp the solver returns has one.
    #[serde(default)]
    pub prediction: Option<GraspPrediction>,
}

/// A candidate that satisfied Algorithm 1's step 3 but was discarded.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RejectedGrasp {
    pub centres_mm: Vec<Point2<f64>>,
    pub perimeter_mm: f64,
    /// `collinear`, `fingers-collide` or `not-closed: ...`.
    pub reason: String,
}

/// Reply of `grasp/solve`, also published on `grasp/plans/<part>`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolveReply {
    pub part: PartId,
    pub part_version: u64,
    pub grasps: Vec<Grasp>,
    /// The largest-perimeter rejected candidates (at most 10), with reasons.
    #[serde(default)]
    pub rejected: Vec<RejectedGrasp>,
    /// Number of samples N on the grasped loops.
    pub samples: usize,
    /// Tuples that passed steps 3-4 before the perimeter cut.
    pub solutions_found: usize,
    pub compute_time_s: f64,
}

// ------------------------------------------------------------------- robot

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

// --------------------------------------------------------------- sequencer

/// Request payload of `sequencer/cell` (may be empty).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CellDescriptionRequest {}

/// Reply of `sequencer/cell`: what the cell is, for a client that joins it
/// knowing only its id (read-only; answers wildcard queries).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CellDescription {
    pub cell: crate::ids::CellId,
    pub name: String,
    /// The robots of `cell.toml`, with their bases in the cell frame.
    pub robots: Vec<RobotSummary>,
    /// The jobs of `cell-config/jobs/` that `sequencer/run` accepts.
    pub jobs: Vec<JobId>,
    pub default_job: JobId,
    /// The services with a liveliness token when the query was answered.
    pub services_alive: Vec<ServiceName>,
}

/// One robot of a [`CellDescription`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobotSummary {
    pub id: RobotId,
    pub base_xyz_mm: [f64; 3],
    pub base_rz_rad: f64,
}

/// Where a job is, as `sequencer/status` reports it (kebab-case on the wire:
/// `"checking-services"`, `"grasp-chosen"`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JobState {
    /// Waiting for the services the job needs.
    CheckingServices,
    FetchingPart,
    Solving,
    /// A grasp is chosen (`grasp_rank` says which).
    GraspChosen,
    /// The chosen grasp is predicted not to locate: trying the changes that might.
    CheckingAlternatives,
    Grasping,
    Regrasping,
    Measuring,
    Estimating,
    Presenting,
    Verifying,
    OverTolerance,
    Joining,
    Releasing,
    /// A trial given up (its detail says why).
    Rejected,
    /// A service the job needs went away: the job waits for it.
    Paused,
    Resumed,
    Done,
    Failed,
    /// Stopped on shutdown, between steps.
    Stopped,
}

impl JobState {
    /// The wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::CheckingServices => "checking-services",
            JobState::FetchingPart => "fetching-part",
            JobState::Solving => "solving",
            JobState::GraspChosen => "grasp-chosen",
            JobState::CheckingAlternatives => "checking-alternatives",
            JobState::Grasping => "grasping",
            JobState::Regrasping => "regrasping",
            JobState::Measuring => "measuring",
            JobState::Estimating => "estimating",
            JobState::Presenting => "presenting",
            JobState::Verifying => "verifying",
            JobState::OverTolerance => "over-tolerance",
            JobState::Joining => "joining",
            JobState::Releasing => "releasing",
            JobState::Rejected => "rejected",
            JobState::Paused => "paused",
            JobState::Resumed => "resumed",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Stopped => "stopped",
        }
    }
}

impl std::fmt::Display for JobState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Published on `sequencer/status` at every state transition.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StatusMsg {
    pub job: JobId,
    pub state: JobState,
    pub trial: Option<u64>,
    pub detail: String,
    /// The rank of the grasp the job uses, once chosen.
    #[serde(default)]
    pub grasp_rank: Option<usize>,
    /// Wall-clock time, seconds since the Unix epoch.
    pub time_s: f64,
}

/// Published on `results/<job>/<trial>`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrialResult {
    pub job: JobId,
    pub trial: u64,
    pub robot: RobotId,
    pub part: PartId,
    pub mode: GraspMode,
    pub held: bool,
    pub reason: Option<String>,
    /// Part pose error in the gripper before the grasp (the injected error).
    pub before: PoseError6,
    /// Part pose error at the end of the grasp.
    pub after: PoseError6,
    /// Largest displacement of any outline vertex from its nominal place (mm).
    pub final_error_mm: f64,
    pub within_tolerance: bool,
    #[serde(with = "pose::wire")]
    pub part_in_gripper_final: Isometry3<f64>,
    pub contacts: Vec<ContactReport>,
    /// Simulated duration of the grasp motion (s).
    #[serde(default)]
    pub simulated_time_s: f64,
    /// Compute time of the grasp simulation (s).
    #[serde(default)]
    pub compute_time_s: f64,
}

/// Per-axis spreads of a run.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct StdMm {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct StdMrad {
    pub rx: f64,
    pub ry: f64,
    pub rz: f64,
}

/// Summary of a run: the JSON object `rfa run --json` prints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub job: JobId,
    pub part: PartId,
    pub mode: GraspMode,
    pub trials: u64,
    pub successes: u64,
    pub tolerance_mm: f64,
    pub before_std_mm: StdMm,
    pub after_std_mm: StdMm,
    pub before_std_mrad: StdMrad,
    pub after_std_mrad: StdMrad,
    pub max_final_error_mm: f64,
    pub mean_final_error_mm: f64,
    /// Degrees of freedom the simulator models.
    pub mechanics: Mechanics,
    pub grasp_perimeter_mm: f64,
    pub compute_time_s: f64,
    pub simulated_motion_s: f64,
    pub cycle_time_s: CycleTime,
    /// Present for assembly jobs.
    #[serde(flatten, skip_serializing_if = "Option::is_none", default)]
    pub assembly: Option<AssemblyStats>,
    /// What the solver predicted for each grasp the run used, beside what
    /// the simulation gave.
    #[serde(default)]
    pub predicted: Vec<PredictedBeside>,
}

/// A grasp's prediction beside the run's simulated outcome for that part.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PredictedBeside {
    pub part: PartId,
    pub robot: RobotId,
    /// Predicted: grasps expected to end within tolerance (the predicted
    /// fraction within it × the grasps simulated).
    pub expected_successes: f64,
    /// Simulated: trials whose grasp of this part was held within tolerance.
    pub simulated_successes: u64,
    pub simulated_trials: u64,
    pub predicted_after_std_mm: StdMm,
    pub predicted_after_std_mrad: StdMrad,
    pub simulated_after_std_mm: StdMm,
    pub simulated_after_std_mrad: StdMrad,
    pub predicted_error_p99_mm: f64,
    pub simulated_max_error_mm: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct CycleTime {
    /// Wall-clock compute of the run (s).
    pub compute: f64,
    /// Simulated motion: finger strokes and robot moves (s).
    pub simulated_motion: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct MeanMax {
    pub mean: f64,
    pub max: f64,
}

/// The assembly part of a run summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AssemblyStats {
    /// Relative pose error of the mated parts (largest displacement of any of
    /// part B's outline vertices from its place in part A's frame), over
    /// accepted trials, with compensation as configured.
    pub assembly_error_mm: MeanMax,
    /// The same measurements with the grasp estimates replaced by the nominal
    /// grasp poses: what the error would have been without compensation.
    pub uncompensated_error_mm: MeanMax,
    pub compensate: bool,
    /// Re-grasps over the run.
    pub retries: u64,
    /// Trials rejected after the retry limit.
    pub rejected: u64,
    pub joins_per_assembly: usize,
}

/// Published on `results/<job>/<trial>` for assembly jobs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AssemblyTrialResult {
    pub job: JobId,
    pub trial: u64,
    pub accepted: bool,
    pub reason: Option<String>,
    pub retries: u32,
    pub assembly_error_mm: f64,
    pub uncompensated_error_mm: f64,
    /// Every grasp of the trial, re-grasps included.
    pub grasps: Vec<TrialResult>,
    pub compute_time_s: f64,
    pub simulated_motion_s: f64,
}

/// Request of `sequencer/run`: run a job from `cell-config/jobs/`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRequest {
    pub job: Option<JobId>,
    pub trials: Option<u64>,
    pub seed: Option<u64>,
    /// Continue the job's journal instead of starting a new one.
    #[serde(default)]
    pub resume: bool,
    /// Journal file on the sequencer's host (default:
    /// `<cell.journal_dir>/<job>.jsonl`).
    #[serde(default)]
    pub journal: Option<std::path::PathBuf>,
    /// Run even when the chosen grasp is predicted not to locate the part
    /// within the job's tolerance (otherwise the job fails before its first
    /// trial, saying why and what to change).
    #[serde(default)]
    pub force: bool,
}

/// What the simulator that produced a [`RunSummary`] models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mechanics {
    /// All six directions: the V grooves' flanks centre the sheet across
    /// its plane, so z, rot x and rot y after a grasp are the mechanics'
    /// result.
    #[serde(rename = "6-dof")]
    SixDof,
}

impl std::fmt::Display for Mechanics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mechanics::SixDof => "6-dof",
        })
    }
}

/// A liveliness token, decoded from its key.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct AliveService {
    pub service: ServiceName,
    pub instance: String,
}

/// Decodes JSON, naming the message type on failure.
pub fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ErrorReply> {
    serde_json::from_slice(bytes).map_err(|e| {
        let what = std::any::type_name::<T>().rsplit("::").next().unwrap_or("message");
        ErrorReply::bad_request(format!("malformed {what} payload: {e}"))
    })
}
