//! Messages of the grasp solver (`grasp/solve`): the request with its settings, the grasps found, their quality and prediction.

use crate::grasp_settings::{
    default_finger_radius, default_fingers, default_fraction, default_groove_angle, default_max_results,
    default_spacing,
};
use crate::ids::PartId;
use crate::pose;
use nalgebra::{Isometry3, Point2, Vector2};
use serde::{Deserialize, Serialize};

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
    /// Which of each kept grasp's measures the solve computes: `all` (the
    /// default) or only those the `ranking`, the `order` and
    /// `min_convergent_region_mm` need (`ranking`: for a caller that needs
    /// only the grasps, and the solver benchmark's search and
    /// certification). See [`Metrics`].
    #[serde(default)]
    pub metrics: Metrics,
}

/// Which of a grasp's measures a solve computes ([`SolveRequest::metrics`]).
/// The grasps, their order and certification are the same either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Metrics {
    /// Every kept grasp's quality numbers and prediction.
    #[default]
    All,
    /// Only what ranks and filters the grasps; the rest left at 0 (quality)
    /// or `None` (prediction): the prediction only when `order` is
    /// `prediction` (some 0.4 to 0.9 ms a grasp, most of a full solve's
    /// time), the convergent region only when the ranking weighs it, the
    /// order breaks ties with it or `min_convergent_region_mm` filters by
    /// it, the sensitivity and Ferrari-Canny ε only when the ranking weighs
    /// them.
    Ranking,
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
    /// The finger that ends elsewhere than planned; [`EndState::WHOLE_GRASP`]
    /// for a state of the whole grasp (the parallel jaw's "not held").
    pub finger: usize,
    /// In words: where the finger ends and why.
    pub description: String,
    pub probability: f64,
    /// Median largest outline displacement (mm) in this state.
    pub error_mm: f64,
}

impl EndState {
    /// `finger` of a state of the whole grasp, not of one finger.
    pub const WHOLE_GRASP: usize = usize::MAX;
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
            metrics: Metrics::default(),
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

/// What a solve searched over: its size in the algorithm's own terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Searched {
    /// Algorithm 1: the N samples on the grasped loops at `spacing_mm`.
    Samples(usize),
    /// The exact solver: the corners and curve elements (lines, arcs) of
    /// the grasped loops' centre curves.
    Features(usize),
}

impl std::fmt::Display for Searched {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Searched::Samples(n) => write!(f, "{n} samples"),
            Searched::Features(n) => write!(f, "{n} corners and curve elements"),
        }
    }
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
    /// What the solve searched over.
    pub searched: Searched,
    /// Tuples that passed steps 3-4 before the perimeter cut.
    pub solutions_found: usize,
    pub compute_time_s: f64,
}

/// Per-axis spreads (one standard deviation, mm) of a run or a prediction.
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
