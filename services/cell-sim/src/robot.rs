//! The simulated robot: places the gripper with a seeded positioning error,
//! then runs the gripper's fingers through [`crate::mechanics`].

use crate::mechanics::{run_grasp, CutFaces, FingerSetup, MechanicsParams, PartEdges, Snapshot};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rfa_shared::config::{CellConfig, GripperKinematics, RobotConfig};
use rfa_shared::ids::RobotId;
use rfa_shared::msg::{ContactReport, ExecuteOutcome, ExecuteRequest, GraspStatus};
use rfa_shared::part::PartModel;
use rfa_shared::pose::to_planar;
use std::time::Instant;

/// Why [`SimRobot::check_request`] refuses an execute request: the field at
/// fault and its value (mm, rad), before anything is simulated.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// The request's part model is not a valid part.
    #[error("part in the request is invalid: {0}")]
    Part(rfa_shared::part::PartError),
    /// Fewer than 2 or more than [`MAX_FINGERS`] fingers.
    #[error("grasp has {fingers} fingers; this gripper executes grasps of 2 to {MAX_FINGERS}")]
    FingerCount { fingers: usize },
    /// A radius outside (0, [`MAX_FINGER_RADIUS_MM`]] (or not a number).
    #[error("grasp.finger_radius_mm = {radius_mm}: a finger's radius lies in (0, {MAX_FINGER_RADIUS_MM}] mm")]
    FingerRadius { radius_mm: f64 },
    /// A finger's approach that is not a unit vector.
    #[error("grasp.fingers[{finger}].approach = ({}, {}) is not a unit vector", .approach.x, .approach.y)]
    Approach { finger: usize, approach: Vector2<f64> },
    /// A finger further than [`rfa_shared::part::MAX_COORDINATE_MM`] from the part's origin.
    #[error("grasp.fingers[{finger}] at ({:.3e}, {:.3e}) mm, height {height_mm:.3e} mm, lies more than {} mm from the part's origin", .centre_mm.x, .centre_mm.y, rfa_shared::part::MAX_COORDINATE_MM)]
    FingerTooFar { finger: usize, centre_mm: Point2<f64>, height_mm: f64 },
    /// A pose (`field`) further than [`rfa_shared::part::MAX_COORDINATE_MM`] from its frame's origin.
    #[error("{field} at ({:.3e}, {:.3e}, {:.3e}) mm lies more than {} mm from its frame's origin", .translation_mm.x, .translation_mm.y, .translation_mm.z, rfa_shared::part::MAX_COORDINATE_MM)]
    PoseTooFar { field: &'static str, translation_mm: Vector3<f64> },
    /// A placement error's standard deviation outside [0, [`MAX_PLACEMENT_STD`]].
    #[error("placement_error.{axis} = {std}: each standard deviation lies in [0, {MAX_PLACEMENT_STD}] (mm or mrad)")]
    PlacementError { axis: &'static str, std: f64 },
    /// This gripper is the parallel jaw and no layout of it reaches the
    /// grasp (plan it with `gripper.kinematics = "parallel-jaw"`).
    #[error("the parallel jaw cannot execute this grasp ({0}); plan it for this gripper (solver requests with gripper = parallel-jaw)")]
    JawUnreachable(rfa_shared::gripper::Unreachable),
}

/// Everything the simulator needs to know about one robot and its gripper.
#[derive(Debug, Clone)]
pub struct SimRobot {
    pub robot: RobotConfig,
    pub mechanics: MechanicsParams,
    pub start_clearance_mm: f64,
    pub groove_height_mm: f64,
    pub finger_position_std_mm: f64,
    pub lock_repeatability_mm: f64,
    /// Each finger's groove height off the plan, per grasp (std, mm).
    pub finger_height_std_mm: f64,
    /// Each finger axis's lean per direction, per grasp (std, rad).
    pub finger_tilt_std_rad: f64,
    /// The parallel jaw: each jaw's offset across its axis, shared by its
    /// fingers, per grasp (std, mm).
    pub jaw_play_std_mm: f64,
    pub part_errors: PartErrors,
    pub publish_every_steps: u64,
    pub gravity_mm_s2: f64,
    pub density_kg_mm3: f64,
    /// Draw the part's tolerance and waviness from this seed rather than
    /// each request's: the same physical part grasped again and again.
    pub part_instance_seed: Option<u64>,
    pub kinematics: GripperKinematics,
    /// The real part last made from a drawing for `part_instance_seed`.
    part_made: PartMade,
}

/// A real part made from its drawing, kept with what it was made from: with
/// `part_instance_seed` every grasp is of one physical part, which needs
/// making (subdividing, waving and validating its edges: a twentieth of a
/// grasp's time) once, not per grasp. Shared by the robot's clones, which
/// a campaign's threads hold.
#[derive(Debug, Clone, Default)]
struct PartMade(std::sync::Arc<std::sync::Mutex<Option<MadeFrom>>>);

#[derive(Debug)]
struct MadeFrom {
    drawing: PartModel,
    errors: PartErrors,
    seed: u64,
    part: std::sync::Arc<PartModel>,
}

/// How real parts differ from their drawing (standard deviation of the edge
/// offset, waviness amplitude and wavelength, mm); zeros: as drawn.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PartErrors {
    pub edge_offset_std_mm: f64,
    pub waviness_mm: f64,
    pub wavelength_mm: f64,
    /// The cut faces' taper and the beam's lean (std each, mm over the thickness).
    pub squareness_std_mm: f64,
}

/// The most fingers a grasp may have: the mechanics handle any number, but
/// a gripper carries a few; more is a malformed request.
pub const MAX_FINGERS: usize = 8;
/// The largest finger radius (mm) a request may name.
pub const MAX_FINGER_RADIUS_MM: f64 = 100.0;
/// The largest placement error spread (mm or mrad per axis) a request may
/// name: beyond it the part is not on the station at all.
pub const MAX_PLACEMENT_STD: f64 = 1000.0;

/// Distinct random streams drawn from one request seed.
const FINGER_STREAM: u64 = 0x66_69_6e_67_65_72;
const MOVE_STREAM: u64 = 0x6d_6f_76_65;
const PLACEMENT_STREAM: u64 = 0x70_6c_61_63_65;
const LOCK_STREAM: u64 = 0x6c_6f_63_6b;
const PART_STREAM: u64 = 0x70_61_72_74;
const HEIGHT_STREAM: u64 = 0x68_65_69_67_68_74;
const TILT_STREAM: u64 = 0x74_69_6c_74;
const CUT_STREAM: u64 = 0x63_75_74;
const JAW_STREAM: u64 = 0x6a_61_77;

fn rng(seed: u64, stream: u64) -> rand_chacha::ChaCha8Rng {
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

fn normal(rng: &mut rand_chacha::ChaCha8Rng, std: f64) -> f64 {
    if std > 0.0 {
        Normal::new(0.0, std).unwrap().sample(rng)
    } else {
        0.0
    }
}

impl SimRobot {
    pub fn from_config(cell: &CellConfig, robot: &RobotId) -> Option<SimRobot> {
        let rc = cell.robots.iter().find(|r| &r.id == robot)?.clone();
        let g = &cell.gripper;
        Some(SimRobot {
            robot: rc,
            mechanics: MechanicsParams {
                finger_radius_mm: g.finger_radius_mm,
                groove_included_angle_rad: g.groove_included_angle_rad,
                groove_height_mm: g.groove_height_mm,
                friction_coefficient: cell.sim.friction_coefficient,
                support_stiffness_n_per_mm: cell.sim.support_stiffness_n_per_mm,
                support_friction_coefficient: cell.sim.support_friction_coefficient,
                weight_n: 0.0,
                finger_stiffness_n_per_mm: g.finger_stiffness_n_per_mm,
                lock_force_n: g.lock_force_n,
                finger_speed_mm_s: g.finger_speed_mm_s,
                travel_limit_mm: g.travel_limit_mm,
                trust_region_mm: cell.sim.trust_region_mm,
                contact_margin_mm: cell.sim.contact_margin_mm,
                max_steps: cell.sim.max_steps,
                part_damping_n_per_mm: g.finger_stiffness_n_per_mm * 1e-3,
                rotation_scale_mm: 50.0,
                step_solver: cell.sim.step_solver,
                max_step_scale: cell.sim.max_step_scale,
            },
            start_clearance_mm: g.start_clearance_mm,
            groove_height_mm: g.groove_height_mm,
            finger_position_std_mm: g.finger_position_std_mm,
            lock_repeatability_mm: g.lock_repeatability_mm,
            finger_height_std_mm: g.finger_height_std_mm,
            finger_tilt_std_rad: g.finger_tilt_std_mrad * 1e-3,
            jaw_play_std_mm: g.jaw_play_std_mm,
            part_errors: PartErrors {
                edge_offset_std_mm: cell.sim.part_edge_offset_std_mm,
                waviness_mm: cell.sim.edge_waviness_mm,
                wavelength_mm: cell.sim.edge_waviness_wavelength_mm,
                squareness_std_mm: cell.sim.edge_squareness_std_mm,
            },
            publish_every_steps: cell.sim.publish_every_steps,
            gravity_mm_s2: cell.sim.gravity_mm_s2,
            density_kg_mm3: cell.sim.density_kg_mm3,
            part_instance_seed: None,
            kinematics: g.kinematics,
            part_made: PartMade::default(),
        })
    }

    /// The real part of `drawing` drawn from `seed` (see [`perturb_part`]):
    /// made again unless it is the one physical part of
    /// `part_instance_seed` made last time from the same drawing and errors.
    fn real_part(&self, drawing: &PartModel, seed: u64) -> std::sync::Arc<PartModel> {
        let make = || std::sync::Arc::new(perturb_part(drawing, &self.part_errors, &mut rng(seed, PART_STREAM)));
        if self.part_instance_seed != Some(seed) {
            return make();
        }
        // A poisoned lock only lost a cache entry: make the part again.
        let Ok(mut made) = self.part_made.0.lock() else {
            return make();
        };
        if let Some(m) = made.as_ref() {
            if m.seed == seed && m.errors == self.part_errors && m.drawing == *drawing {
                return m.part.clone();
            }
        }
        let part = make();
        *made = Some(MadeFrom { drawing: drawing.clone(), errors: self.part_errors, seed, part: part.clone() });
        part
    }

    /// The robot's base pose in the world (mm, rad).
    pub fn base_pose_world(&self) -> nalgebra::Isometry3<f64> {
        self.robot.base_pose_world()
    }

    /// Samples the robot's positioning error for one placement: a pose
    /// (mm, rad) drawn from independent normals per axis, seeded; the
    /// in-plane draws come first, so a planar configuration keeps its draws.
    pub fn sample_error(&self, seed: u64) -> nalgebra::Isometry3<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let e = self.robot.pose_error;
        let (x, y, rz) = (normal(&mut rng, e.x_mm), normal(&mut rng, e.y_mm), normal(&mut rng, e.rz_mrad * 1e-3));
        let (z, rx, ry) =
            (normal(&mut rng, e.z_mm), normal(&mut rng, e.rx_mrad * 1e-3), normal(&mut rng, e.ry_mrad * 1e-3));
        nalgebra::Isometry3::new(Vector3::new(x, y, z), Vector3::new(rx, ry, rz))
    }

    /// Moves the tool to a taught pose with the robot's repeatability error.
    ///
    /// Returns the tool pose reached and the simulated time, from the
    /// straight-line distance at the robot's speed.
    pub fn move_tool(
        &self,
        from: &nalgebra::Isometry3<f64>,
        target: &nalgebra::Isometry3<f64>,
        seed: u64,
    ) -> (nalgebra::Isometry3<f64>, f64) {
        let mut r = rng(seed, MOVE_STREAM);
        let s = self.robot.repeatability_mm;
        let error = nalgebra::Translation3::new(normal(&mut r, s), normal(&mut r, s), normal(&mut r, s));
        let reached = error * target;
        let distance = (target.translation.vector - from.translation.vector).norm();
        (reached, distance / self.robot.speed_mm_s.max(1e-9))
    }

    /// Refuses an execute request the gripper cannot carry out, before any
    /// simulation: the part invalid, a grasp this gripper does not have
    /// fingers for, or values no gripper reaches (a finger radius or
    /// position past 100 m, an approach that is not a unit vector, a
    /// negative error spread).
    ///
    /// Errors: the first [`RequestError`] found, naming the field and its
    /// value (mm, rad).
    pub fn check_request(&self, req: &ExecuteRequest) -> Result<(), RequestError> {
        use rfa_shared::part::MAX_COORDINATE_MM;
        req.part.clone().validate().map_err(RequestError::Part)?;
        let g = &req.grasp;
        let n = g.fingers.len();
        if !(2..=MAX_FINGERS).contains(&n) {
            return Err(RequestError::FingerCount { fingers: n });
        }
        if !(g.finger_radius_mm > 0.0 && g.finger_radius_mm <= MAX_FINGER_RADIUS_MM) {
            return Err(RequestError::FingerRadius { radius_mm: g.finger_radius_mm });
        }
        let far = |v: f64| !(v.abs() <= MAX_COORDINATE_MM);
        for (i, f) in g.fingers.iter().enumerate() {
            let off = (f.approach.norm() - 1.0).abs();
            if !(off <= 1e-6) {
                return Err(RequestError::Approach { finger: i, approach: f.approach });
            }
            if far(f.centre_mm.x) || far(f.centre_mm.y) || far(f.height_mm) {
                return Err(RequestError::FingerTooFar { finger: i, centre_mm: f.centre_mm, height_mm: f.height_mm });
            }
        }
        for (field, pose) in [("grasp.gripper_in_part", &g.gripper_in_part), ("part_pose_world", &req.part_pose_world)]
        {
            if pose.translation.vector.iter().any(|v| far(*v)) {
                return Err(RequestError::PoseTooFar { field, translation_mm: pose.translation.vector });
            }
        }
        if let Some((axis, std)) = req.placement_error.and_then(|e| e.first_outside(MAX_PLACEMENT_STD)) {
            return Err(RequestError::PlacementError { axis, std });
        }
        if self.kinematics == GripperKinematics::ParallelJaw {
            rfa_shared::gripper::jaw_layout(&g.fingers, g.mode).map_err(RequestError::JawUnreachable)?;
        }
        Ok(())
    }

    /// Executes a grasp command.
    ///
    /// Behavior: the gripper goes to `part_pose_world · gripper_in_part`
    /// composed with the sampled error; fingers start `start_clearance_mm`
    /// before their planned centres (gripper frame) and move along their
    /// approach vectors. The part's final pose is the mechanics' result.
    pub fn execute(
        &self,
        req: &ExecuteRequest,
        observer: &mut dyn FnMut(&Snapshot, &nalgebra::Isometry3<f64>),
    ) -> ExecuteOutcome {
        let started = Instant::now();
        let grasp = &req.grasp;
        let target = req.part_pose_world * grasp.gripper_in_part;
        let gripper_world = target * self.sample_error(req.seed);
        // Where the part really lies: the station pose with its placement error.
        // The error is drawn in the part's frame about its centroid (where
        // the seed's gauges measured), in-plane axes first.
        let part_world = match &req.placement_error {
            Some(e) => {
                let mut r = rng(req.seed, PLACEMENT_STREAM);
                let (x, y, rz) = (normal(&mut r, e.x_mm), normal(&mut r, e.y_mm), normal(&mut r, e.rz_mrad * 1e-3));
                let (z, rx, ry) =
                    (normal(&mut r, e.z_mm), normal(&mut r, e.rx_mrad * 1e-3), normal(&mut r, e.ry_mrad * 1e-3));
                let c = part_centroid(&req.part);
                let about = nalgebra::Translation3::new(c.x, c.y, 0.0);
                req.part_pose_world
                    * about
                    * nalgebra::Isometry3::new(Vector3::new(x, y, z), Vector3::new(rx, ry, rz))
                    * about.inverse()
            }
            None => req.part_pose_world,
        };
        let before = gripper_world.inverse() * part_world;
        let part_to_planned_gripper = to_planar(&grasp.gripper_in_part.inverse());
        // The real part: its drawing with this part's tolerance and waviness.
        let part_seed = self.part_instance_seed.unwrap_or(req.seed);
        let real_part = self.real_part(&req.part, part_seed);
        let cut_faces = {
            let mut r = rng(part_seed, CUT_STREAM);
            let std = self.part_errors.squareness_std_mm;
            CutFaces { taper_mm: normal(&mut r, std), tilt_mm: Vector2::new(normal(&mut r, std), normal(&mut r, std)) }
        };
        // Each finger starts back along its approach line until it clears the
        // planned part's edges by the start clearance (the gripper knows the
        // plan, not where the part really is), and sits slightly off its
        // planned line (an error source).
        let mut finger_rng = rng(req.seed, FINGER_STREAM);
        let mut height_rng = rng(req.seed, HEIGHT_STREAM);
        let mut tilt_rng = rng(req.seed, TILT_STREAM);
        let planned_edges = crate::mechanics::PartEdges::new(&req.part);
        // Approach directions: the plan's (independent fingers), or the
        // jaws' (two fingers on one jaw, one on the other, the jaws moving
        // symmetrically along one axis).
        // (`check_request` refuses a grasp no layout of the jaw reaches
        // before it is queued; a caller that skips it gets the same answer
        // as a failed grasp.)
        let jaw = match self.kinematics {
            GripperKinematics::ParallelJaw => match rfa_shared::gripper::jaw_layout(&grasp.fingers, grasp.mode) {
                Ok(layout) => Some(layout),
                // Not the independent fingers in its place: a grasp the jaw
                // cannot reach fails as that, before any motion.
                Err(why) => {
                    let status = GraspStatus::Failed { reason: RequestError::JawUnreachable(why).to_string() };
                    return self.outcome(req, status, gripper_world, before, None, started);
                }
            },
            GripperKinematics::Independent => None,
        };
        let approach_part = |i: usize| match &jaw {
            Some(layout) => layout.approaches[i],
            None => grasp.fingers[i].approach,
        };
        let backs: Vec<f64> = (0..grasp.fingers.len())
            .map(|i| {
                planned_edges.back_off_mm(
                    &grasp.fingers[i].centre_mm,
                    &approach_part(i),
                    grasp.finger_radius_mm,
                    self.start_clearance_mm,
                )
            })
            .collect();
        // Coupled jaws travel alike, so they start equally far back.
        let common_back = backs.iter().cloned().fold(0.0, f64::max);
        // Each jaw sits off its line across the axis by its play, and the
        // fingers fixed on it move with it (gripper frame, mm).
        let jaw_offset_mm: Vec<Vector2<f64>> = match &jaw {
            Some(layout) => {
                let mut r = rng(req.seed, JAW_STREAM);
                let a = part_to_planned_gripper.rotation * layout.axis;
                let across = Vector2::new(-a.y, a.x);
                let (pair, single) = (normal(&mut r, self.jaw_play_std_mm), normal(&mut r, self.jaw_play_std_mm));
                (0..grasp.fingers.len())
                    .map(|i| across * if layout.pair.contains(&i) { pair } else { single })
                    .collect()
            }
            None => vec![Vector2::zeros(); grasp.fingers.len()],
        };
        let fingers: Vec<FingerSetup> = grasp
            .fingers
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let back = if jaw.is_some() { common_back } else { backs[i] };
                let c = part_to_planned_gripper.transform_point(&f.centre_mm);
                let a = part_to_planned_gripper.rotation * approach_part(i);
                let across = Vector2::new(-a.y, a.x) * normal(&mut finger_rng, self.finger_position_std_mm);
                // The groove is set to the plan's finger height (the sheet's
                // height at the planned contacts), as well as the finger's
                // mount repeats.
                let groove_z_mm = f.height_mm + normal(&mut height_rng, self.finger_height_std_mm);
                let t = self.finger_tilt_std_rad;
                let tilt_rad = Vector2::new(normal(&mut tilt_rng, t), normal(&mut tilt_rng, t));
                let actuator = if jaw.is_some() { 0 } else { i };
                let start_mm = c - a * back + across + jaw_offset_mm[i];
                FingerSetup { start_mm, approach: a, groove_z_mm, actuator, tilt_rad }
            })
            .collect();
        let mut mech = self.mechanics.clone();
        mech.finger_radius_mm = grasp.finger_radius_mm;
        mech.weight_n = part_weight_n(&real_part, self.density_kg_mm3, self.gravity_mm_s2);
        // Independent fingers each engage a lock, off by its repeatability.
        // The seed's jaw has none: it stalls at its force and stays there
        // with that force behind it (Section 2.4: the fingers "cannot be
        // forced back"), so nothing moves it off its stall to loosen the
        // grip (a 2 µm lock offset against the lock's stiffness would take
        // its whole 20 N preload away).
        let mut lock_rng = rng(req.seed, LOCK_STREAM);
        let lock_offsets: Vec<f64> = match jaw {
            Some(_) => vec![0.0; fingers.len()],
            None => fingers.iter().map(|_| normal(&mut lock_rng, self.lock_repeatability_mm)).collect(),
        };
        let run = run_grasp(
            &PartEdges::with_cut_faces(&real_part, cut_faces),
            &fingers,
            before,
            &mech,
            &lock_offsets,
            &mut |snap| observer(snap, &gripper_world),
            self.publish_every_steps,
        );
        let status = match &run.result {
            Ok(()) => GraspStatus::Held,
            Err(f) => GraspStatus::Failed { reason: f.to_string() },
        };
        self.outcome(req, status, gripper_world, before, Some((&fingers, run)), started)
    }

    /// What [`Self::execute`] reports: the grasp's start, and the
    /// mechanics' run with the fingers it moved (`None`: refused before
    /// any motion, the part where it started).
    fn outcome(
        &self,
        req: &ExecuteRequest,
        status: GraspStatus,
        gripper_world: nalgebra::Isometry3<f64>,
        before: nalgebra::Isometry3<f64>,
        run: Option<(&[FingerSetup], crate::mechanics::GraspRun)>,
        started: Instant,
    ) -> ExecuteOutcome {
        let mut outcome = ExecuteOutcome {
            robot: self.robot.id.clone(),
            trial: req.trial,
            status,
            gripper_pose_world: gripper_world,
            part_in_gripper_before: before,
            part_in_gripper_final: before,
            contacts: Vec::new(),
            finger_centres_mm: Vec::new(),
            finger_travel_mm: Vec::new(),
            steps: 0,
            simulated_time_s: 0.0,
            compute_time_s: 0.0,
            grasp_compliance: None,
        };
        if let Some((fingers, run)) = run {
            outcome.part_in_gripper_final = run.part_in_gripper_final;
            outcome.contacts = run.contacts.iter().map(contact_report).collect();
            outcome.finger_centres_mm =
                fingers.iter().zip(&run.finger_travel_mm).map(|(f, s)| f.start_mm + f.approach * *s).collect();
            outcome.finger_travel_mm = run.finger_travel_mm;
            outcome.steps = run.steps;
            outcome.simulated_time_s = run.time_s;
            outcome.grasp_compliance = run.compliance;
        }
        outcome.compute_time_s = started.elapsed().as_secs_f64();
        outcome
    }
}

pub fn contact_report(c: &crate::mechanics::Contact) -> ContactReport {
    ContactReport { finger: c.finger, point_mm: c.point_mm, normal: c.normal, force_n: c.force_n }
}

/// Area centroid of the part's sheet (outline minus holes), part frame
/// (mm); the frame's origin for a part without area.
pub fn part_centroid(part: &PartModel) -> Point2<f64> {
    part.sheet_inertia().map_or(Point2::origin(), |sheet| sheet.centroid_mm)
}

/// The part's weight (N): net area × thickness × density × gravity.
pub fn part_weight_n(part: &PartModel, density_kg_mm3: f64, gravity_mm_s2: f64) -> f64 {
    let area: f64 = part.loops.iter().map(|l| l.exact_signed_area_mm2()).sum();
    area.abs() * part.thickness_mm * density_kg_mm3 * gravity_mm_s2 * 1e-3
}

/// A real part made from its drawing: every edge moved into the free space
/// by one offset drawn for this part plus a sine of the given amplitude
/// along the edge (random phase per loop). Corners stay corners (mitred).
/// Returns the drawing itself when both sources are off, or when the
/// perturbed loops would not be a valid part.
pub fn perturb_part(part: &PartModel, e: &PartErrors, rng: &mut rand_chacha::ChaCha8Rng) -> PartModel {
    use rand::Rng;
    let offset = normal(rng, e.edge_offset_std_mm);
    if offset == 0.0 && e.waviness_mm <= 0.0 {
        return part.clone();
    }
    let mut out = part.clone();
    let step = if e.waviness_mm > 0.0 { (e.wavelength_mm / 16.0).max(0.05) } else { f64::INFINITY };
    for l in &mut out.loops {
        let phase: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let v = &l.vertices_mm;
        let n = v.len();
        // Subdivide edges (keeping the corners) so the waves are sampled.
        let h = |i: usize| l.sheet_height_mm.get(i % n).copied().unwrap_or(0.0);
        let mut pts: Vec<(Point2<f64>, f64)> = Vec::new();
        for i in 0..n {
            let (a, b) = (v[i], v[(i + 1) % n]);
            let pieces = ((b - a).norm() / step).ceil().max(1.0) as usize;
            for k in 0..pieces {
                let t = k as f64 / pieces as f64;
                pts.push((a + (b - a) * t, h(i) * (1.0 - t) + h(i + 1) * t));
            }
        }
        let m = pts.len();
        let mut s_along = 0.0;
        let mut new = Vec::with_capacity(m);
        for j in 0..m {
            let (prev, here, next) = (pts[(j + m - 1) % m].0, pts[j].0, pts[(j + 1) % m].0);
            if j > 0 {
                s_along += (here - prev).norm();
            }
            // Free space is on the right of the direction of travel.
            let right = |d: Vector2<f64>| Vector2::new(d.y, -d.x).normalize();
            let (n1, n2) = (right(here - prev), right(next - here));
            let bis = (n1 + n2).try_normalize(1e-12).unwrap_or(n1);
            let miter = 1.0 / bis.dot(&n1).max(0.2);
            let wave = e.waviness_mm * (std::f64::consts::TAU * s_along / e.wavelength_mm + phase).sin();
            new.push(here + bis * (offset + wave) * miter);
        }
        l.vertices_mm = new;
        // Exact arcs no longer match the moved samples; heights follow them.
        l.arcs.clear();
        if !l.sheet_height_mm.is_empty() {
            l.sheet_height_mm = pts.iter().map(|p| p.1).collect();
        }
        l.sheet_angle_rad.clear();
    }
    match out.validate() {
        Ok(()) => out,
        Err(_) => part.clone(),
    }
}

/// Lifts a 2-D point of the gripper frame into 3-D.
pub fn lift(p: &Point2<f64>) -> Point3<f64> {
    Point3::new(p.x, p.y, 0.0)
}
