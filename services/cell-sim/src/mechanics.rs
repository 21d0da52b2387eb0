//! Quasi-static 6-DOF contact mechanics of a sheet-metal part between
//! position-controlled V-groove fingers.
//!
//! ## Model
//! The part is a rigid sheet of thickness t: its 2-D loops (part frame)
//! extruded ±t/2 about its mid-surface (at each edge's sheet height), its
//! cut faces square or leaning as [`CutFaces`] says. Each finger is a
//! cylinder whose axis is parallel to the gripper's z axis (or leans by a
//! small angle, [`FingerSetup::tilt_rad`]), with
//! a circumferential V groove: radius `r_root + |ζ| cot β` at height ζ from
//! the groove centre (β = half the included angle) for |ζ| ≤ H/2, and the
//! body radius above and below. The sheet's edge sits between the flanks:
//! its top and bottom corners touch them, so every finger-edge pair gives
//! two contacts whose normals tilt ±(90° − β) out of the plane. They centre
//! the sheet in the groove (z, rot x, rot y) while the in-plane components
//! position it in the plane (x, y, rot z).
//!
//! Each step solves (after Pang and Tedrake's convex quasi-static
//! time-stepping, 2021) the conic program
//!
//! ```text
//! min  ½ δqᵀ D δq − f(q)ᵀ δq + Σ_i ½ K_i δs_i² − K_i (s_cmd,i − s_i) δs_i
//! s.t. (φ_c + J_n,c z,  μ J_t1,c z,  μ J_t2,c z) ∈ second-order cone   (friction)
//!      φ_c + J_n,c z ≥ 0                                              (μ = 0)
//!      |δq_j| ≤ τ,  |δs_i| ≤ 2τ                                       (trust region)
//! ```
//! with z = (δq, δs): δq the part's twist in the gripper frame (rotation
//! scaled by a length so that all six are mm), δs the fingers' travel along
//! their approach vectors, K_i the servo stiffness (a locked finger is a
//! stiffer spring about its lock position), D a small damping in the plane
//! plus the support's stiffness out of it, f the support's restoring force
//! or gravity. The cone's multipliers are the contact forces (N), normal
//! and friction, inside the Coulomb cone. The program is solved by the
//! dense interior-point solver of [`crate::conic`] (clarabel where that
//! refuses, or for every step: [`StepSolver`]). Contacts are re-detected
//! every step (parry segment queries in the plane against the edges near
//! each finger, exact groove profile across).
//!
//! Each finger's servo force saturates at the lock force (a force-limited
//! position servo, like the pneumatic jaw of the seed's gripper); the locks
//! engage together when every servo has stalled at that force for a few
//! steps, each lock position off by the lock repeatability. The grasp is complete when every
//! finger is locked and the part is at rest; then the part is probed with
//! small forces and torques along the six axes, fingers rigid: it is held
//! when none can move it.
//!
//! ## Entry points
//! - [`run_grasp`]: one grasp from a start pose to its [`GraspRun`].
//! - [`PartEdges`]: the part's edges for contact queries and start planning
//!   ([`PartEdges::with_cut_faces`]: a real part's faces off square).

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use parry2d_f64::query::PointQuery;
use parry2d_f64::shape::Segment;
use rfa_shared::part::PartModel;

/// A finger has stalled when it pushes with at least this fraction of the
/// lock force ...
pub const STALL_FORCE_FRACTION: f64 = 0.98;
/// ... and advances less than this fraction of a step ...
pub const STALL_SPEED_FRACTION: f64 = 0.01;
/// ... for this many consecutive steps. The part is at rest when it moves
/// less than that fraction of a step for as many steps.
pub const STALL_STEPS: u32 = 10;
/// A locked finger holds its position this many times stiffer than its servo.
pub const LOCK_STIFFNESS_FACTOR: f64 = 50.0;
/// Steps with the same fingers in contact, no servo stalling and no
/// contact sliding before the step scale doubles.
pub const CALM_STEPS: u32 = 3;
/// A contact pressed with at least this force (N) ...
pub const SLIDING_MIN_FORCE_N: f64 = 0.01;
/// ... whose friction reaches this fraction of the Coulomb bound slides.
pub const SLIDING_CONE_FRACTION: f64 = 0.99;
/// A long step after which a corner lies deeper than this in a flank
/// (mm) is taken again at the trust region.
pub const LONG_STEP_PENETRATION_MM: f64 = 2e-4;

/// Parameters of one grasp simulation (mm, rad, N, s).
#[derive(Debug, Clone)]
pub struct MechanicsParams {
    /// Distance from the finger axis to a centred sheet's edge (mm): where
    /// the groove's flanks meet the corners of a sheet of the part's
    /// thickness. The solver plans with this radius.
    pub finger_radius_mm: f64,
    /// Included angle of the V groove (rad).
    pub groove_included_angle_rad: f64,
    /// Axial extent of the V groove (mm); the sheet must be thinner.
    pub groove_height_mm: f64,
    pub finger_stiffness_n_per_mm: f64,
    pub lock_force_n: f64,
    pub finger_speed_mm_s: f64,
    pub travel_limit_mm: f64,
    pub trust_region_mm: f64,
    pub contact_margin_mm: f64,
    pub max_steps: u64,
    /// Damping of the free part in its plane (N/mm); small against the servo.
    pub part_damping_n_per_mm: f64,
    /// Characteristic length that scales rotation into mm (mm).
    pub rotation_scale_mm: f64,
    /// Coulomb friction between fingers and part (0: frictionless).
    pub friction_coefficient: f64,
    /// Stiffness (N/mm) of the support under the sheet, normal to it (and
    /// × rotation_scale² for tilts). 0: no support, gravity acts.
    pub support_stiffness_n_per_mm: f64,
    /// The part's weight (N), along −z of the gripper frame, when there is
    /// no support.
    pub weight_n: f64,
    /// Which solver answers each step's cone program.
    pub step_solver: StepSolver,
    /// The largest step as a multiple of the trust region (1: every step
    /// is `trust_region_mm`): see [`run_grasp`].
    pub max_step_scale: u32,
}

/// A finger's start, direction of travel and groove height, gripper frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerSetup {
    pub start_mm: Point2<f64>,
    pub approach: Vector2<f64>,
    /// Height of the groove's centre plane (mm).
    pub groove_z_mm: f64,
    /// The servo that moves it: fingers sharing one (a jaw, or two jaws
    /// coupled to move symmetrically) travel together, each along its own
    /// approach. Independent fingers have one each: 0, 1, 2, ...
    pub actuator: usize,
    /// How the finger's axis leans off the gripper's z axis (rad, small): the
    /// axis is displaced by `tilt_rad · ζ` (mm) at height ζ above the groove
    /// centre. Zero: the axis is parallel to z.
    pub tilt_rad: Vector2<f64>,
}

/// One contact, in the gripper frame.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    pub finger: usize,
    /// The sheet edge's corner point touching a flank.
    pub point_mm: Point3<f64>,
    /// Unit normal of the flank, from the finger into the part.
    pub normal: Vector3<f64>,
    pub gap_mm: f64,
    /// Normal force (N).
    pub force_n: f64,
    /// Friction force magnitude (N).
    pub friction_n: f64,
}

/// State handed to the observer while the grasp runs.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub step: u64,
    pub time_s: f64,
    pub part_in_gripper: Isometry3<f64>,
    pub finger_centres_mm: Vec<Point2<f64>>,
    pub locked: Vec<bool>,
    pub contacts: Vec<Contact>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    TravelLimit { finger: usize, travel_mm: f64 },
    NotHeld { probe: &'static str, displacement_mm: f64 },
    StepBudget { steps: u64 },
    Solver { step: u64, message: String },
    StartsInCollision { finger: usize, penetration_mm: f64 },
    SheetTooThick { thickness_mm: f64, groove_height_mm: f64 },
    GrooveTooDeep { root_radius_mm: f64 },
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::TravelLimit { finger, travel_mm } => write!(f, "finger {finger} reached its travel limit ({travel_mm:.3} mm) without being stopped by the part: the part left the convergent region"),
            Failure::NotHeld { probe, displacement_mm } => write!(f, "not held: a small force along {probe} moves the part {displacement_mm:.4} mm with the fingers locked"),
            Failure::StepBudget { steps } => write!(f, "step budget exhausted after {steps} steps (raise sim.max_steps)"),
            Failure::Solver { step, message } => write!(f, "contact program failed at step {step}: {message}"),
            Failure::StartsInCollision { finger, penetration_mm } => write!(f, "finger {finger} starts {penetration_mm:.3} mm inside the part: the positioning error exceeds gripper.start_clearance_mm"),
            Failure::SheetTooThick { thickness_mm, groove_height_mm } => write!(f, "the sheet ({thickness_mm} mm) is not thinner than the groove (gripper.groove_height_mm = {groove_height_mm})"),
            Failure::GrooveTooDeep { root_radius_mm } => write!(f, "groove root radius {root_radius_mm:.3} mm ≤ 0: raise gripper.finger_radius_mm or the groove angle"),
        }
    }
}

impl std::error::Error for Failure {}

#[derive(Debug, Clone)]
pub struct GraspRun {
    pub part_in_gripper_before: Isometry3<f64>,
    pub part_in_gripper_final: Isometry3<f64>,
    pub finger_travel_mm: Vec<f64>,
    pub contacts: Vec<Contact>,
    pub steps: u64,
    pub time_s: f64,
    pub result: Result<(), Failure>,
}

/// The part's edges, with each edge's sheet height, in the part frame.
pub struct PartEdges {
    segments: Vec<Segment>,
    heights: Vec<f64>,
    /// Where each edge's bottom corner lies from its mid-plane edge (mm, in
    /// the plane; the top corner the opposite way): half the cut face's
    /// offset off square, into the free space. The mid-plane edge is the
    /// drawing's.
    bevel_mm: Vec<Vector2<f64>>,
    half_thickness: f64,
}

/// How the cut faces of one part lean off square (mm over the sheet's
/// thickness): every edge's bottom corner lies `taper_mm + tilt_mm · n`
/// further into the free space than its top corner, `n` the edge's unit
/// normal into the free space. `taper_mm` is the kerf's taper (alike on
/// every edge), `tilt_mm` the cutting beam's lean off the sheet's normal.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CutFaces {
    pub taper_mm: f64,
    pub tilt_mm: Vector2<f64>,
}

impl PartEdges {
    /// The part's edges as drawn: cut faces square.
    pub fn new(part: &PartModel) -> Self {
        Self::with_cut_faces(part, CutFaces::default())
    }

    /// The part's edges with cut faces that lean as `faces` says.
    pub fn with_cut_faces(part: &PartModel, faces: CutFaces) -> Self {
        let mut segments = Vec::new();
        let mut heights = Vec::new();
        let mut bevel_mm = Vec::new();
        for l in &part.loops {
            let n = l.vertices_mm.len();
            for (i, (a, b)) in l.edges().enumerate() {
                segments.push(Segment::new(a, b));
                // Free space lies on the right of every loop's direction of
                // travel (outline counter-clockwise, holes clockwise).
                let d = b - a;
                let free = Vector2::new(d.y, -d.x).try_normalize(1e-12).unwrap_or_else(Vector2::zeros);
                bevel_mm.push(free * (faces.taper_mm + faces.tilt_mm.dot(&free)) / 2.0);
                heights.push(if l.sheet_height_mm.len() == n {
                    (l.sheet_height_mm[i] + l.sheet_height_mm[(i + 1) % n]) / 2.0
                } else {
                    0.0
                });
            }
        }
        PartEdges { segments, heights, bevel_mm, half_thickness: part.thickness_mm / 2.0 }
    }

    /// The sheet's thickness (mm).
    pub fn thickness_mm(&self) -> f64 {
        2.0 * self.half_thickness
    }

    /// In-plane distance from the part (part frame) of a disc of radius `r`
    /// centred at `c`.
    pub fn gap_mm(&self, c: &Point2<f64>, r: f64) -> f64 {
        self.segments.iter().map(|s| s.distance_to_local_point(c, true)).fold(f64::INFINITY, f64::min) - r
    }

    /// How far back along `-approach` from its planned centre `c` (part
    /// frame) a finger must start to clear the part by `clearance` (mm), in
    /// steps of 0.05 mm; at least `clearance`.
    pub fn back_off_mm(&self, c: &Point2<f64>, approach: &Vector2<f64>, r: f64, clearance: f64) -> f64 {
        let mut s = clearance;
        while s < 100.0 && self.gap_mm(&(c - approach * s), r) < clearance {
            s += 0.05;
        }
        s
    }

    /// Contacts of finger `finger` (axis through `c` at the groove centre's
    /// height `gz`, leaning by `tilt`, gripper frame) with the sheet at
    /// `pose`: every edge corner whose normalised gap to the groove is at
    /// most `margin`.
    #[allow(clippy::too_many_arguments)]
    fn detect(
        &self,
        pose: &Isometry3<f64>,
        finger: usize,
        c: Point2<f64>,
        gz: f64,
        tilt: Vector2<f64>,
        g: &Groove,
        margin: f64,
        near: &mut NearbyEdges,
        out: &mut Vec<Contact>,
    ) {
        let first = out.len();
        let local_c = pose.inverse_transform_point(&Point3::new(c.x, c.y, gz));
        let local_xy = Point2::new(local_c.x, local_c.y);
        let reach = g.body_radius + margin + 1.0;
        let nearby = near.nearby(self, local_xy, reach);
        for &j in nearby {
            let (seg, h) = (&self.segments[j], &self.heights[j]);
            // Cheap in-plane rejection before the 3-D corners.
            if seg.distance_to_local_point(&local_xy, true) > reach {
                continue;
            }
            for side in [1.0, -1.0] {
                let z = h + side * self.half_thickness;
                // The corner of a cut face off square: the bottom one
                // further into the free space.
                let shift = self.bevel_mm[j] * -side;
                let (a, b) = (seg.a + shift, seg.b + shift);
                let p0 = pose * Point3::new(a.x, a.y, z);
                let p1 = pose * Point3::new(b.x, b.y, z);
                let d = p1 - p0;
                let dxy = Vector2::new(d.x, d.y);
                // The finger's axis where it passes the corner's height.
                let c = c + tilt * (p0.z - gz);
                let tau = ((c - Point2::new(p0.x, p0.y)).dot(&dxy) / dxy.norm_squared().max(1e-300)).clamp(0.0, 1.0);
                let p = p0 + d * tau;
                let rel = Vector2::new(p.x - c.x, p.y - c.y);
                let rho = rel.norm();
                if rho < 1e-12 {
                    continue;
                }
                let u = rel / rho;
                let zeta = p.z - gz;
                let (radius, dz) = if zeta.abs() <= g.height / 2.0 {
                    (g.root_radius + zeta.abs() * g.cot, -zeta.signum() * g.cot)
                } else {
                    (g.body_radius, 0.0)
                };
                let grad = Vector3::new(u.x, u.y, dz);
                let norm = grad.norm();
                let gap = (rho - radius) / norm;
                if gap > margin {
                    continue;
                }
                // A corner shared by two edges is one contact.
                if out[first..].iter().any(|o| (o.point_mm - p).norm() < 1e-9) {
                    continue;
                }
                out.push(Contact {
                    finger,
                    point_mm: p,
                    normal: grad / norm,
                    gap_mm: gap,
                    force_n: 0.0,
                    friction_n: 0.0,
                });
            }
        }
    }
}

/// The edges near one finger, kept between steps: every edge within the
/// query's reach plus [`NearbyEdges::SLACK_MM`] of the point where the list
/// was made, so that while the finger stays within the slack of that point
/// every edge within reach is in the list (in the edges' order, so that
/// detection finds the same contacts in the same order as a full scan).
#[derive(Debug, Default)]
struct NearbyEdges {
    centre: Option<(Point2<f64>, f64)>,
    edges: Vec<usize>,
}

impl NearbyEdges {
    /// How far (mm, part frame) a finger may move before its list is made again.
    const SLACK_MM: f64 = 2.0;

    fn nearby(&mut self, part: &PartEdges, at: Point2<f64>, reach: f64) -> &[usize] {
        let fresh = self.centre.is_some_and(|(c, r)| r >= reach && (at - c).norm() <= Self::SLACK_MM);
        if !fresh {
            let within = reach + Self::SLACK_MM;
            self.edges.clear();
            self.edges.extend(
                part.segments
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.distance_to_local_point(&at, true) <= within)
                    .map(|(j, _)| j),
            );
            self.centre = Some((at, reach));
        }
        &self.edges
    }
}

/// The groove's profile for one sheet thickness.
#[derive(Debug, Clone, Copy)]
struct Groove {
    root_radius: f64,
    body_radius: f64,
    cot: f64,
    height: f64,
}

impl Groove {
    fn new(p: &MechanicsParams, thickness: f64) -> Result<Groove, Failure> {
        if thickness >= p.groove_height_mm {
            return Err(Failure::SheetTooThick { thickness_mm: thickness, groove_height_mm: p.groove_height_mm });
        }
        let cot = 1.0 / (p.groove_included_angle_rad / 2.0).tan();
        let root_radius = p.finger_radius_mm - thickness / 2.0 * cot;
        if root_radius <= 0.0 {
            return Err(Failure::GrooveTooDeep { root_radius_mm: root_radius });
        }
        Ok(Groove {
            root_radius,
            body_radius: root_radius + p.groove_height_mm / 2.0 * cot,
            cot,
            height: p.groove_height_mm,
        })
    }
}

struct StepSolution {
    dq: [f64; 6],
    ds: Vec<f64>,
    normal: Vec<f64>,
    friction: Vec<f64>,
}

/// The spring of each actuator variable: (stiffness, pull in mm).
struct FingerTerm {
    actuator: usize,
    stiffness: f64,
    pull_mm: f64,
}

/// One conic program: the motion of the part and of the fingers.
#[allow(clippy::too_many_arguments)]
fn solve_step(
    pose: &Isometry3<f64>,
    fingers: &[FingerSetup],
    terms: &[FingerTerm],
    contacts: &[Contact],
    force: [f64; 6],
    stiff: [f64; 6],
    p: &MechanicsParams,
    finger_step: f64,
) -> Result<StepSolution, String> {
    solve_step_with(pose, fingers, terms, contacts, force, stiff, p, finger_step, STEP_ITERATIONS)
}

/// Which solver answers a step's cone program: [`StepSolver::Dense`] is
/// [`crate::conic`], clarabel where it refuses; [`StepSolver::Clarabel`]
/// is clarabel for every step (the reference the dense solver is checked
/// against).
pub use rfa_shared::config::StepSolver;

/// clarabel's interior-point iteration budget for a step program.
const STEP_ITERATIONS: u32 = 200;

/// [`solve_step`] with an interior-point iteration budget (clarabel's;
/// above the default it is a retry and goes to clarabel directly).
#[allow(clippy::too_many_arguments)]
fn solve_step_with(
    pose: &Isometry3<f64>,
    fingers: &[FingerSetup],
    terms: &[FingerTerm],
    contacts: &[Contact],
    force: [f64; 6],
    stiff: [f64; 6],
    p: &MechanicsParams,
    finger_step: f64,
    max_iter: u32,
) -> Result<StepSolution, String> {
    use crate::conic::{Cone, Program};
    let nf = terms.len();
    let n = 6 + nf;
    let l = p.rotation_scale_mm;
    let mut pdiag: Vec<f64> = stiff.to_vec();
    pdiag.extend(terms.iter().map(|t| t.stiffness));
    let mut q: Vec<f64> = force.iter().map(|f| -f).collect();
    q.extend(terms.iter().map(|t| -t.stiffness * t.pull_mm));
    let origin = pose.translation.vector;
    let mu = p.friction_coefficient;
    // A, dense and row-major: one row per cone coordinate.
    let mut a: Vec<f64> = Vec::with_capacity((3 * contacts.len() + 2 * n) * n);
    let mut b: Vec<f64> = Vec::new();
    let mut cones = Vec::new();
    // A row: minus the change of a contact's separation along `dir` per unit z.
    let push_row = |a: &mut Vec<f64>, c: &Contact, dir: &Vector3<f64>, scale: f64| {
        let r = c.point_mm.coords - origin;
        let m = r.cross(dir) / l;
        let at = a.len();
        a.extend([-scale * dir.x, -scale * dir.y, -scale * dir.z, -scale * m.x, -scale * m.y, -scale * m.z]);
        a.resize(at + n, 0.0);
        if let Some(col) = terms.iter().position(|t| t.actuator == fingers[c.finger].actuator) {
            let ap = fingers[c.finger].approach;
            a[at + 6 + col] = scale * dir.dot(&Vector3::new(ap.x, ap.y, 0.0));
        }
    };
    for c in contacts {
        push_row(&mut a, c, &c.normal, 1.0);
        b.push(c.gap_mm);
        if mu > 0.0 {
            let t1 = c.normal.cross(&Vector3::z()).try_normalize(1e-9).unwrap_or(Vector3::x());
            let t2 = c.normal.cross(&t1);
            push_row(&mut a, c, &t1, mu);
            b.push(0.0);
            push_row(&mut a, c, &t2, mu);
            b.push(0.0);
            cones.push(Cone::SecondOrder(3));
        } else {
            cones.push(Cone::NonNegative(1));
        }
    }
    for j in 0..n {
        let bound = if j < 6 { p.trust_region_mm } else { finger_step };
        for sign in [1.0, -1.0] {
            let at = a.len();
            a.resize(at + n, 0.0);
            a[at + j] = sign;
            b.push(bound);
        }
    }
    cones.push(Cone::NonNegative(2 * n));
    let program = Program { p_diag: &pdiag, q: &q, a: &a, b: &b, cones: &cones };
    let dense = (p.step_solver == StepSolver::Dense && max_iter <= STEP_ITERATIONS)
        .then(|| crate::conic::solve(&program).ok())
        .flatten();
    let (x, z) = match dense {
        Some(sol) => (sol.x, sol.z),
        None => solve_with_clarabel(&program, max_iter)?,
    };
    let per = if mu > 0.0 { 3 } else { 1 };
    Ok(StepSolution {
        dq: [x[0], x[1], x[2], x[3] / l, x[4] / l, x[5] / l],
        ds: x[6..].to_vec(),
        normal: (0..contacts.len()).map(|i| z[i * per]).collect(),
        friction: (0..contacts.len())
            .map(|i| if per == 3 { (z[i * 3 + 1].powi(2) + z[i * 3 + 2].powi(2)).sqrt() } else { 0.0 })
            .collect(),
    })
}

/// One step program through clarabel: (x, z).
fn solve_with_clarabel(program: &crate::conic::Program, max_iter: u32) -> Result<(Vec<f64>, Vec<f64>), String> {
    use crate::conic::Cone;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let n = program.p_diag.len();
    let m = program.b.len();
    let pm = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), program.p_diag.to_vec());
    let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..m {
        for j in 0..n {
            let v = program.a[r * n + j];
            if v != 0.0 {
                ti.push(r);
                tj.push(j);
                tv.push(v);
            }
        }
    }
    let am = CscMatrix::new_from_triplets(m, n, ti, tj, tv);
    let cones: Vec<SupportedConeT<f64>> = program
        .cones
        .iter()
        .map(|c| match *c {
            Cone::NonNegative(k) => SupportedConeT::NonnegativeConeT(k),
            Cone::SecondOrder(k) => SupportedConeT::SecondOrderConeT(k),
        })
        .collect();
    let settings =
        DefaultSettingsBuilder::default().verbose(false).max_iter(max_iter).build().map_err(|e| e.to_string())?;
    let mut solver =
        DefaultSolver::new(&pm, program.q, &am, program.b, &cones, settings).map_err(|e| format!("{e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => return Err(format!("{other:?}")),
    }
    Ok((solver.solution.x.clone(), solver.solution.z.clone()))
}

/// How far a twist moves the part (mm): translation plus rotation at the
/// rotation scale.
fn twist_size_mm(dq: &[f64; 6], rotation_scale_mm: f64) -> f64 {
    Vector3::new(dq[0], dq[1], dq[2]).norm() + Vector3::new(dq[3], dq[4], dq[5]).norm() * rotation_scale_mm
}

fn apply_twist(pose: &Isometry3<f64>, dq: &[f64; 6]) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(dq[3], dq[4], dq[5]));
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(dq[0], dq[1], dq[2])),
        rot * pose.rotation,
    )
}

/// The restoring force of the support (or the weight) at `pose`, and the
/// matching diagonal of the step's quadratic (scaled rotations).
fn support(pose: &Isometry3<f64>, rest: &Isometry3<f64>, p: &MechanicsParams) -> ([f64; 6], [f64; 6]) {
    let eps = p.part_damping_n_per_mm;
    let ks = p.support_stiffness_n_per_mm;
    let l = p.rotation_scale_mm;
    if ks > 0.0 {
        let dz = pose.translation.z - rest.translation.z;
        let tilt = (pose.rotation * rest.rotation.inverse()).scaled_axis();
        // Order: x, y, z, rot x, rot y, rot z (rotations scaled by l).
        ([0.0, 0.0, -ks * dz, -ks * l * tilt.x, -ks * l * tilt.y, 0.0], [eps, eps, eps + ks, eps + ks, eps + ks, eps])
    } else {
        ([0.0, 0.0, -p.weight_n, 0.0, 0.0, 0.0], [eps; 6])
    }
}

/// Runs one grasp from `part_in_gripper_before`.
///
/// Behavior: free fingers advance at `finger_speed_mm_s` in steps of the
/// trust region; every step re-detects contacts and solves the step
/// program; when every finger has stalled at its lock force, all lock, each
/// at its position plus `lock_offsets_mm[i]` (the lock's repeatability,
/// drawn by the caller; zeros for an ideal lock). When all fingers are locked and
/// the part is at rest, the part is probed (see the module doc).
///
/// Longer steps (`max_step_scale` > 1): after [`CALM_STEPS`] steps with
/// the same fingers in contact, no servo stalling and no contact sliding
/// (with friction), the step doubles, up to `max_step_scale` trust regions
/// (the fingers' command, the part's trust region and the simulated time
/// alike; the damping, viscous, scaled down by as much); it falls back to
/// one trust region at any change of the fingers in contact, at a stall,
/// while a contact slides and once locked, so that the locks engage as
/// with fixed steps. A long step after which any corner lies deeper than
/// [`LONG_STEP_PENETRATION_MM`] in a flank (a contact the
/// step's program did not hold) is taken again at one trust region.
///
/// Performance: one small conic program (6 + fingers variables, one cone
/// per contact) per step in contact; steps without contact cost a few
/// distance queries.
pub fn run_grasp(
    edges: &PartEdges,
    fingers: &[FingerSetup],
    part_in_gripper_before: Isometry3<f64>,
    p: &MechanicsParams,
    lock_offsets_mm: &[f64],
    observer: &mut dyn FnMut(&Snapshot),
    observe_every: u64,
) -> GraspRun {
    let nf = fingers.len();
    // Actuators: what the servos move (a finger, or a jaw).
    let na = fingers.iter().map(|f| f.actuator + 1).max().unwrap_or(0);
    let delta_1 = p.trust_region_mm;
    let dt = delta_1 / p.finger_speed_mm_s;
    let mut pose = part_in_gripper_before;
    let mut s = vec![0.0f64; na];
    let mut cmd = vec![0.0f64; na];
    let mut locked = vec![false; na];
    let mut contacts: Vec<Contact> = Vec::new();
    let centre = |s: &[f64], i: usize| fingers[i].start_mm + fingers[i].approach * s[fingers[i].actuator];
    // Simulated time (s): steps of h trust regions last h dt.
    let time_s = std::cell::Cell::new(0.0f64);
    let finish = |pose: Isometry3<f64>, s: &[f64], contacts: Vec<Contact>, steps: u64, result| GraspRun {
        part_in_gripper_before,
        part_in_gripper_final: pose,
        finger_travel_mm: fingers.iter().map(|f| s[f.actuator]).collect(),
        contacts,
        steps,
        time_s: time_s.get(),
        result,
    };
    let groove = match Groove::new(p, edges.thickness_mm()) {
        Ok(g) => g,
        Err(f) => return finish(pose, &s, vec![], 0, Err(f)),
    };
    let near: std::cell::RefCell<Vec<NearbyEdges>> = Default::default();
    near.borrow_mut().resize_with(nf, Default::default);
    let detect_all = |pose: &Isometry3<f64>, s: &[f64], margin: f64, out: &mut Vec<Contact>| {
        out.clear();
        let mut near = near.borrow_mut();
        for i in 0..nf {
            let f = &fingers[i];
            edges.detect(pose, i, centre(s, i), f.groove_z_mm, f.tilt_rad, &groove, margin, &mut near[i], out);
        }
    };
    // Fingers must start in free space.
    detect_all(&pose, &s, 0.0, &mut contacts);
    if let Some(worst) = contacts.iter().filter(|c| c.gap_mm < -1e-9).min_by(|a, b| a.gap_mm.total_cmp(&b.gap_mm)) {
        let (finger, penetration_mm) = (worst.finger, -worst.gap_mm);
        return finish(pose, &s, contacts.clone(), 0, Err(Failure::StartsInCollision { finger, penetration_mm }));
    }
    let mut stalled = vec![0u32; na];
    let mut lock_target = vec![0.0f64; na];
    // The servo force at the moment of locking: the lock keeps it.
    let mut lock_preload = vec![0.0f64; na];
    let mut at_rest = 0u32;
    let k = p.finger_stiffness_n_per_mm;
    let max_lag = p.lock_force_n / k;
    let mut step = 0u64;
    // The step scale h (see the doc above) and how many steps in a row
    // have been calm.
    let max_scale = p.max_step_scale.max(1);
    let mut scale = 1u32;
    let mut calm = 0u32;
    let mut touching = vec![false; nf];
    let mut found = Vec::new();
    let mut scaled = p.clone();
    while locked.iter().any(|l| !l) || at_rest < STALL_STEPS {
        if step >= p.max_steps {
            return finish(pose, &s, contacts, step, Err(Failure::StepBudget { steps: step }));
        }
        step += 1;
        let (pose_before, s_before, cmd_before) = (pose, s.clone(), cmd.clone());
        let delta = delta_1 * scale as f64;
        scaled.trust_region_mm = delta;
        // The damping is viscous: over h times the time a step moves the
        // part h times as far at the same speed, against the same force.
        scaled.part_damping_n_per_mm = p.part_damping_n_per_mm / scale as f64;
        for i in 0..na {
            if !locked[i] {
                // The servo force saturates at the lock force.
                cmd[i] = (cmd[i] + delta).min(s[i] + max_lag);
            }
        }
        detect_all(&pose, &s, p.contact_margin_mm, &mut contacts);
        let terms: Vec<FingerTerm> = (0..na)
            .map(|i| {
                if locked[i] {
                    let kl = k * LOCK_STIFFNESS_FACTOR;
                    FingerTerm { actuator: i, stiffness: kl, pull_mm: lock_target[i] - s[i] + lock_preload[i] / kl }
                } else {
                    FingerTerm { actuator: i, stiffness: k, pull_mm: cmd[i] - s[i] }
                }
            })
            .collect();
        let (force, stiff) = support(&pose, &part_in_gripper_before, &scaled);
        let mut moved = 0.0;
        if contacts.is_empty() && force.iter().all(|f| *f == 0.0) {
            for t in &terms {
                s[t.actuator] += t.pull_mm.clamp(-2.0 * delta, 2.0 * delta);
            }
        } else {
            let sol = match solve_step(&pose, fingers, &terms, &contacts, force, stiff, &scaled, 2.0 * delta) {
                Ok(sol) => sol,
                Err(message) => return finish(pose, &s, contacts, step, Err(Failure::Solver { step, message })),
            };
            for (i, c) in contacts.iter_mut().enumerate() {
                c.force_n = sol.normal[i];
                c.friction_n = sol.friction[i];
            }
            pose = apply_twist(&pose, &sol.dq);
            moved = twist_size_mm(&sol.dq, p.rotation_scale_mm);
            for (col, t) in terms.iter().enumerate() {
                s[t.actuator] += sol.ds[col];
            }
        }
        if scale > 1 {
            // A long step is kept only if it ran into nothing the program
            // did not hold: no corner deeper in a flank than a fixed step
            // leaves it. Otherwise it is taken again at the trust region.
            detect_all(&pose, &s, 0.0, &mut found);
            if found.iter().any(|c| c.gap_mm < -LONG_STEP_PENETRATION_MM) {
                (pose, s, cmd) = (pose_before, s_before, cmd_before);
                step -= 1;
                scale = 1;
                calm = 0;
                continue;
            }
        }
        time_s.set(time_s.get() + dt * scale as f64);
        for i in 0..na {
            if locked[i] {
                continue;
            }
            if s[i] > p.travel_limit_mm {
                let finger = fingers.iter().position(|f| f.actuator == i).unwrap_or(i);
                return finish(pose, &s, contacts, step, Err(Failure::TravelLimit { finger, travel_mm: s[i] }));
            }
            let at_force = k * (cmd[i] - s[i]) >= STALL_FORCE_FRACTION * p.lock_force_n;
            let still = (s[i] - s_before[i]).abs() < STALL_SPEED_FRACTION * delta;
            stalled[i] = if at_force && still { stalled[i] + 1 } else { 0 };
        }
        // The next step's scale: doubled after a few steps with the same
        // fingers in contact, no servo stalling (at its force and still) and
        // no contact sliding (its friction on the cone's edge: the convex
        // friction model lifts a sliding contact off by μ times its slide
        // per step, so a long step would change the path); back to one at
        // any change, at a stall, while sliding and once locked.
        let now_touching: Vec<bool> = (0..nf).map(|i| contacts.iter().any(|c| c.finger == i)).collect();
        let none_stalling = (0..na).all(|i| !locked[i] && stalled[i] == 0);
        let mu = p.friction_coefficient;
        let none_sliding = contacts
            .iter()
            .all(|c| c.force_n < SLIDING_MIN_FORCE_N || c.friction_n < SLIDING_CONE_FRACTION * mu * c.force_n);
        if now_touching == touching && none_stalling && (mu == 0.0 || none_sliding) {
            calm += 1;
            if calm >= CALM_STEPS && scale < max_scale {
                scale = (scale * 2).min(max_scale);
                calm = 0;
            }
        } else {
            scale = 1;
            calm = 0;
        }
        touching = now_touching;
        // The grasp is complete when every servo has stalled at its force
        // together: only then do the locks engage, all at once. A finger
        // that stalls while the others still move keeps pushing with its
        // force and follows the part (locking it early would freeze the
        // part wherever the first two fingers happened to squeeze it).
        if locked.iter().any(|l| !l) && (0..na).all(|i| locked[i] || stalled[i] >= STALL_STEPS) {
            for i in 0..na {
                if !locked[i] {
                    locked[i] = true;
                    lock_target[i] = s[i] + lock_offsets_mm.get(i).copied().unwrap_or(0.0);
                    lock_preload[i] = k * (cmd[i] - s[i]);
                }
            }
        }
        let fingers_still = (0..na).all(|i| (s[i] - s_before[i]).abs() < STALL_SPEED_FRACTION * delta);
        at_rest = if locked.iter().all(|l| *l) && moved < STALL_SPEED_FRACTION * delta && fingers_still {
            at_rest + 1
        } else {
            0
        };
        if observe_every > 0 && (step % observe_every == 0 || at_rest >= STALL_STEPS) {
            observer(&Snapshot {
                step,
                time_s: time_s.get(),
                part_in_gripper: pose,
                finger_centres_mm: (0..nf).map(|i| centre(&s, i)).collect(),
                locked: fingers.iter().map(|f| locked[f.actuator]).collect(),
                contacts: contacts.clone(),
            });
        }
    }
    // Final contacts, with the forces of the last step.
    let mut final_contacts = Vec::new();
    detect_all(&pose, &s, p.contact_margin_mm.min(0.01), &mut final_contacts);
    for c in final_contacts.iter_mut() {
        if let Some(o) = contacts.iter().find(|o| o.finger == c.finger && (o.point_mm - c.point_mm).norm() < 0.05) {
            c.force_n = o.force_n;
            c.friction_n = o.friction_n;
        }
    }
    // The deepest penetration of any finger at a moved pose (mm).
    let penetration = |moved: &Isometry3<f64>| {
        let mut found = Vec::new();
        detect_all(moved, &s, 0.0, &mut found);
        found.iter().map(|c| -c.gap_mm).fold(0.0, f64::max)
    };
    let held = probe_held(&pose, fingers, &final_contacts, p, &penetration);
    finish(pose, &s, final_contacts, step, held)
}

/// A probe step that moves some coordinate this close to the trust region
/// was stopped by the trust region, not by a contact: the motion is free
/// at first order.
pub const PROBE_FREE_FRACTION: f64 = 0.99;
/// How far (mm, rotations at the rotation scale) the second-order check
/// moves the part along a motion first order leaves free.
pub const PROBE_SECOND_ORDER_MM: f64 = 0.05;
/// A contact that penetrates by more than this (mm) at that distance
/// blocks the motion (the edges' curvature closes it).
pub const PROBE_PENETRATION_MM: f64 = 1e-6;

/// Pushes the part with forces and torques along the six axes, fingers
/// rigid and the support ignored: it is held when no push moves it.
///
/// Behavior: each push is one step of the contact program with the
/// fingers fixed. Contacts are rigid there, so a held part moves only to
/// close the open gaps of its contacts; a free motion runs into the trust
/// region. A push whose motion reaches the trust region in some
/// coordinate ([`PROBE_FREE_FRACTION`]) is free at first order; the part
/// is then moved [`PROBE_SECOND_ORDER_MM`] along that motion and it is
/// held if a contact penetrates there by more than [`PROBE_PENETRATION_MM`]
/// (second-order closure: the edges' curvature blocks it), and not held
/// otherwise. The threshold is thus the trust region itself, the only
/// bound of an unresisted motion, not a fraction of it. A conic program
/// that does not converge is retried with a tenfold iteration budget, then
/// reported as [`Failure::Solver`] of the held check.
fn probe_held(
    pose: &Isometry3<f64>,
    fingers: &[FingerSetup],
    contacts: &[Contact],
    p: &MechanicsParams,
    second_order: &dyn Fn(&Isometry3<f64>) -> f64,
) -> Result<(), Failure> {
    const NAMES: [&str; 12] =
        ["+x", "-x", "+y", "-y", "+z", "-z", "+rot x", "-rot x", "+rot y", "-rot y", "+rot z", "-rot z"];
    let l = p.rotation_scale_mm;
    for (k, name) in NAMES.iter().enumerate() {
        let mut f = [0.0; 6];
        // Large against the damping: a free direction runs to the trust region.
        f[k / 2] = if k % 2 == 0 { 10.0 } else { -10.0 };
        let eps = [p.part_damping_n_per_mm; 6];
        let sol = match solve_step(pose, fingers, &[], contacts, f, eps, p, 0.0) {
            Ok(sol) => sol,
            Err(_) => solve_step_with(pose, fingers, &[], contacts, f, eps, p, 0.0, 2000).map_err(|message| {
                Failure::Solver { step: 0, message: format!("the held check's push along {name}: {message}") }
            })?,
        };
        let scaled: Vec<f64> = (0..6).map(|j| if j < 3 { sol.dq[j] } else { sol.dq[j] * l }).collect();
        let reach = scaled.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if reach < PROBE_FREE_FRACTION * p.trust_region_mm {
            continue;
        }
        // Free at first order: does the curvature of the edges block it?
        let size = twist_size_mm(&sol.dq, l);
        let step: [f64; 6] = std::array::from_fn(|j| sol.dq[j] / size.max(1e-300) * PROBE_SECOND_ORDER_MM);
        let penetration = second_order(&apply_twist(pose, &step));
        if penetration <= PROBE_PENETRATION_MM {
            return Err(Failure::NotHeld { probe: name, displacement_mm: twist_size_mm(&sol.dq, l) });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::{LoopKind, PartLoop};

    /// A plate with a triangular hole, and three fingers planned in the
    /// hole's corners (centres on the corner bisectors at the finger radius
    /// from both edges), approaching along the bisectors.
    pub(crate) fn setup() -> (PartModel, Vec<(Point2<f64>, Vector2<f64>)>) {
        let tri = [Point2::new(20.0, 20.0), Point2::new(80.0, 20.0), Point2::new(40.0, 70.0)];
        let part = PartModel::from_loops(
            "t",
            1.5,
            vec![
                PartLoop::new(
                    LoopKind::Outer,
                    false,
                    vec![
                        Point2::new(0.0, 0.0),
                        Point2::new(100.0, 0.0),
                        Point2::new(100.0, 100.0),
                        Point2::new(0.0, 100.0),
                    ],
                ),
                PartLoop::new(LoopKind::Hole, true, tri.to_vec()),
            ],
        )
        .unwrap();
        let r = 3.0;
        let fingers = (0..3)
            .map(|i| {
                let v = tri[i];
                let u1 = (tri[(i + 1) % 3] - v).normalize();
                let u2 = (tri[(i + 2) % 3] - v).normalize();
                let bis = (u1 + u2).normalize();
                let half = u1.angle(&u2) / 2.0;
                let centre = v + bis * (r / half.sin());
                (centre, -bis)
            })
            .collect();
        (part, fingers)
    }

    pub(crate) fn params() -> MechanicsParams {
        MechanicsParams {
            finger_radius_mm: 3.0,
            groove_included_angle_rad: std::f64::consts::FRAC_PI_2,
            groove_height_mm: 4.0,
            finger_stiffness_n_per_mm: 200.0,
            lock_force_n: 20.0,
            finger_speed_mm_s: 10.0,
            travel_limit_mm: 8.0,
            trust_region_mm: 0.005,
            contact_margin_mm: 0.05,
            max_steps: 20000,
            part_damping_n_per_mm: 0.2,
            rotation_scale_mm: 50.0,
            friction_coefficient: 0.0,
            support_stiffness_n_per_mm: 0.5,
            weight_n: 0.0,
            step_solver: StepSolver::Dense,
            max_step_scale: 1,
        }
    }

    pub(crate) fn fingers_from(plan: &[(Point2<f64>, Vector2<f64>)], clearance: f64) -> Vec<FingerSetup> {
        plan.iter()
            .enumerate()
            .map(|(i, (c, a))| FingerSetup {
                start_mm: c - a * clearance,
                approach: *a,
                groove_z_mm: 0.0,
                actuator: i,
                tilt_rad: Vector2::zeros(),
            })
            .collect()
    }

    pub(crate) fn pose6(e: [f64; 6]) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(e[0], e[1], e[2]), Vector3::new(e[3], e[4], e[5]))
    }

    fn error6(run: &GraspRun) -> [f64; 6] {
        let t = run.part_in_gripper_final.translation.vector;
        let r = run.part_in_gripper_final.rotation.scaled_axis();
        [t.x, t.y, t.z, r.x, r.y, r.z]
    }

    /// The sheet's mid-plane height (gripper frame) under finger `i`'s contacts.
    fn height_at(run: &GraspRun, i: usize) -> f64 {
        let own: Vec<&Contact> = run.contacts.iter().filter(|k| k.finger == i).collect();
        let mean = own.iter().map(|k| k.point_mm.coords).sum::<Vector3<f64>>() / own.len() as f64;
        let q = run.part_in_gripper_final.inverse_transform_point(&Point3::from(mean));
        (run.part_in_gripper_final * Point3::new(q.x, q.y, 0.0)).z
    }

    #[test]
    fn the_grooves_set_the_sheet_out_of_its_plane_as_the_fingers_and_cut_faces_are() {
        // In a groove of half angle β, a sheet whose bottom corner lies δ
        // nearer the finger axis than its top corner sits δ tan β / 2 higher
        // (docs/prediction.md); a finger set h higher lifts the sheet there by h.
        let (part, plan) = setup();
        let start = pose6([0.3, -0.2, 0.1, 0.001, -0.002, 0.001]);
        let fingers = fingers_from(&plan, 3.0);
        let tan_half = (params().groove_included_angle_rad / 2.0).tan();
        let taper = 0.04;
        let faces = CutFaces { taper_mm: taper, tilt_mm: Vector2::zeros() };
        let run = run_grasp(&PartEdges::with_cut_faces(&part, faces), &fingers, start, &params(), &[], &mut |_| {}, 0);
        assert_eq!(run.result, Ok(()));
        let f = error6(&run);
        assert!((f[2] - taper * tan_half / 2.0).abs() < 2e-3, "taper {taper} mm: ended at {f:?}");
        assert!(f[0].abs() < 1e-3 && f[1].abs() < 1e-3, "a taper moves the sheet in its plane: {f:?}");
        assert!((f[3].abs() + f[4].abs()) * 50.0 < 2e-3, "an even taper tilts the sheet: {f:?}");

        // One finger 0.06 mm higher: the sheet tilts up towards it (the
        // tilted sheet's corners shift a few µm in the other grooves).
        let mut raised = fingers.clone();
        raised[0].groove_z_mm = 0.06;
        let run = run_grasp(&PartEdges::new(&part), &raised, start, &params(), &[], &mut |_| {}, 0);
        assert_eq!(run.result, Ok(()));
        let at = |i: usize| height_at(&run, i);
        assert!(
            (at(0) - 0.06).abs() < 5e-3 && at(1).abs() < 5e-3 && at(2).abs() < 5e-3,
            "{}, {}, {}",
            at(0),
            at(1),
            at(2)
        );

        // Every finger leaning 20 mrad towards its corner: each top flank
        // nearer its edges, so the sheet sinks.
        let mut leaning = fingers.clone();
        for (f, (_, a)) in leaning.iter_mut().zip(&plan) {
            f.tilt_rad = a * 0.02;
        }
        let run = run_grasp(&PartEdges::new(&part), &leaning, start, &params(), &[], &mut |_| {}, 0);
        assert_eq!(run.result, Ok(()));
        // Expected at each finger: -(tilt · u) t tan β / 2, u from its axis to each contact.
        for (i, (_, a)) in plan.iter().enumerate() {
            let own: Vec<&Contact> = run.contacts.iter().filter(|k| k.finger == i).collect();
            let lean: f64 =
                own.iter().map(|k| (a * 0.02).dot(&Vector2::new(k.normal.x, k.normal.y).normalize())).sum::<f64>()
                    / own.len() as f64;
            let expected = -lean * part.thickness_mm * tan_half / 2.0;
            let got = height_at(&run, i);
            assert!(
                expected < -0.005 && (got - expected).abs() < 0.3 * expected.abs(),
                "finger {i}: {got} vs {expected}"
            );
        }
    }

    #[test]
    fn deterministic_positioning_with_every_source_off() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 3.0);
        // The gripper frame is the part frame here: nominal pose = identity.
        // Starts of 0.45 mm and a few mrad in all six directions.
        for e in [
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.45, -0.3, 0.3, 0.002, -0.003, 0.0],
            [-0.5, 0.45, -0.4, -0.003, 0.002, 0.003],
            [0.2, 0.7, 0.45, 0.004, 0.004, -0.004],
            [-0.8, -0.2, -0.45, -0.004, -0.002, 0.002],
        ] {
            let run = run_grasp(&PartEdges::new(&part), &fingers, pose6(e), &params(), &[], &mut |_| {}, 0);
            assert_eq!(run.result, Ok(()), "start {e:?}");
            let f = error6(&run);
            let trans = (f[0].powi(2) + f[1].powi(2) + f[2].powi(2)).sqrt();
            let rot = (f[3].powi(2) + f[4].powi(2) + f[5].powi(2)).sqrt() * 50.0;
            assert!(trans < 1e-3 && rot < 1e-3, "start {e:?} ended at {f:?}");
            // Each finger wedges in its corner: two edges, two flanks each.
            for i in 0..3 {
                assert_eq!(run.contacts.iter().filter(|c| c.finger == i).count(), 4, "{:?}", run.contacts);
            }
            // Contacts lie on the flanks (and, by construction, on the edges).
            for c in &run.contacts {
                assert!(c.gap_mm.abs() < 1e-3, "{c:?}");
            }
        }
    }

    #[test]
    fn friction_leaves_a_dead_zone_that_grows_with_the_coefficient() {
        // Fingers approaching 15° off their corners' bisectors, as a jaw
        // does: each lands on one edge and must slide along it into the
        // corner, which friction resists.
        let (part, plan) = setup();
        let turn = nalgebra::Rotation2::new(15f64.to_radians());
        let edges = PartEdges::new(&part);
        let fingers: Vec<FingerSetup> = plan
            .iter()
            .enumerate()
            .map(|(i, (c, a))| {
                let a = turn * a;
                let back = edges.back_off_mm(c, &a, 3.0, 1.0);
                FingerSetup {
                    start_mm: c - a * back,
                    approach: a,
                    groove_z_mm: 0.0,
                    actuator: i,
                    tilt_rad: Vector2::zeros(),
                }
            })
            .collect();
        let starts = [[0.45, -0.3, 0.3, 0.002, -0.003, 0.001], [-0.4, 0.35, -0.3, -0.002, 0.002, -0.002]];
        let mean_error = |mu: f64| {
            let mut p = params();
            p.friction_coefficient = mu;
            starts
                .iter()
                .map(|e| {
                    let run = run_grasp(&PartEdges::new(&part), &fingers, pose6(*e), &p, &[], &mut |_| {}, 0);
                    assert_eq!(run.result, Ok(()), "mu {mu} start {e:?}");
                    let f = error6(&run);
                    (f[0].powi(2) + f[1].powi(2) + f[2].powi(2)).sqrt()
                })
                .sum::<f64>()
                / starts.len() as f64
        };
        let (e0, e1, e2) = (mean_error(0.0), mean_error(0.8), mean_error(0.9));
        assert!(e0 < 1e-3, "{e0}");
        assert!(e1 > e0 + 1e-3 && e2 > e1, "dead zone: mu 0 {e0}, 0.8 {e1}, 0.9 {e2}");
    }

    #[test]
    fn without_the_part_the_fingers_run_to_their_travel_limit() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 3.0);
        let far = run_grasp(
            &PartEdges::new(&part),
            &fingers,
            pose6([500.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            &params(),
            &[],
            &mut |_| {},
            0,
        );
        assert!(matches!(far.result, Err(Failure::TravelLimit { .. })), "{:?}", far.result);
    }

    #[test]
    fn a_finger_starting_inside_the_material_is_reported() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 0.5);
        let run = run_grasp(
            &PartEdges::new(&part),
            &fingers,
            pose6([0.0, 2.0, 0.0, 0.0, 0.0, 0.0]),
            &params(),
            &[],
            &mut |_| {},
            0,
        );
        assert!(matches!(run.result, Err(Failure::StartsInCollision { .. })), "{:?}", run.result);
        assert!(run.result.unwrap_err().to_string().contains("start_clearance_mm"));
    }

    #[test]
    fn a_sheet_outside_the_groove_is_not_centred() {
        // 2.5 mm too high: the sheet's corners miss the V (groove height 4,
        // sheet 1.5): the body pushes it in the plane only, and z is left.
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 3.0);
        let run = run_grasp(
            &PartEdges::new(&part),
            &fingers,
            pose6([0.2, 0.1, 2.5, 0.0, 0.0, 0.0]),
            &params(),
            &[],
            &mut |_| {},
            0,
        );
        let f = error6(&run);
        assert!(run.result.is_err() || f[2].abs() > 0.5, "{:?} {f:?}", run.result);
    }

    #[test]
    fn a_part_free_along_a_slot_fails_the_probe() {
        // Two fingers on the long sides of a rectangular hole, pushing
        // apart along one line: balanced, but nothing resists a slide
        // along the sides, at any order.
        let part = PartModel::from_loops(
            "slot",
            1.5,
            vec![
                PartLoop::new(
                    LoopKind::Outer,
                    false,
                    vec![
                        Point2::new(0.0, 0.0),
                        Point2::new(100.0, 0.0),
                        Point2::new(100.0, 60.0),
                        Point2::new(0.0, 60.0),
                    ],
                ),
                PartLoop::new(
                    LoopKind::Hole,
                    true,
                    vec![
                        Point2::new(20.0, 20.0),
                        Point2::new(20.0, 40.0),
                        Point2::new(80.0, 40.0),
                        Point2::new(80.0, 20.0),
                    ],
                ),
            ],
        )
        .unwrap();
        let plan =
            vec![(Point2::new(50.0, 23.0), Vector2::new(0.0, -1.0)), (Point2::new(50.0, 37.0), Vector2::new(0.0, 1.0))];
        let run = run_grasp(
            &PartEdges::new(&part),
            &fingers_from(&plan, 2.0),
            Isometry3::identity(),
            &params(),
            &[],
            &mut |_| {},
            0,
        );
        match run.result {
            Err(Failure::NotHeld { probe, .. }) => assert!(probe.contains('x'), "freed along {probe}"),
            other => panic!("a slot must fail the held check: {other:?}"),
        }
    }

    #[test]
    fn one_finger_pushes_the_free_part_away() {
        let (part, plan) = setup();
        let run = run_grasp(
            &PartEdges::new(&part),
            &fingers_from(&plan[..1], 3.0),
            Isometry3::identity(),
            &params(),
            &[],
            &mut |_| {},
            0,
        );
        assert!(matches!(run.result, Err(Failure::TravelLimit { .. })), "{:?}", run.result);
    }
}
