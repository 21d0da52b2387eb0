//! Planar quasi-static contact mechanics of a part between position-
//! controlled fingers.
//!
//! Each step solves (after Pang and Tedrake's convex quasi-static
//! time-stepping) the QP
//!
//! ```text
//! min  ½ ε |δq|² + Σ_i ½ K δs_i² − K (s_cmd,i − s_i) δs_i
//! s.t. φ_c + J_c [δq; δs] ≥ 0         for every contact c (non-penetration)
//!      |δx|, |δy|, L|δθ| ≤ τ          (trust region)
//!      |δs_i| ≤ 2 δ                    (finger step bound)
//! ```
//! where `q = (x, y, θ)` is the part pose in the gripper frame, `s_i` the
//! travel of finger i along its approach vector, `K` the finger's servo
//! stiffness, `ε` a small damping of the free part (it rests on a
//! frictionless support, gravity is normal to the plane), `φ_c` the gap of
//! contact c and `J_c` its linearisation. The multipliers of the contact
//! rows are the contact forces (N). Contacts are re-detected every step.
//!
//! Each finger's servo force saturates at the lock force (a force-limited
//! position servo, like the pneumatic jaw of the seed's gripper): while the
//! part can still slide the fingers keep pushing with at most that force, and
//! a finger locks when it has stalled at that force for a few steps, i.e.
//! when the part no longer lets it advance. The grasp is done
//! when every finger is locked; the part is then probed with small forces
//! along ±x, ±y, ±θ with the fingers locked: it is held when none of the
//! probes can move it.

use nalgebra::{Isometry2, Point2, Vector2};
use parry2d_f64::query::PointQuery;
use parry2d_f64::shape::Segment;
use rfa_shared::part::PartModel;

/// A finger has stalled when it pushes with at least this fraction of the
/// lock force ...
pub const STALL_FORCE_FRACTION: f64 = 0.98;
/// ... and advances less than this fraction of a step ...
pub const STALL_SPEED_FRACTION: f64 = 0.01;
/// ... for this many consecutive steps.
pub const STALL_STEPS: u32 = 10;

/// Parameters of one grasp simulation (mm, N, s).
#[derive(Debug, Clone)]
pub struct MechanicsParams {
    pub finger_radius_mm: f64,
    pub finger_stiffness_n_per_mm: f64,
    pub lock_force_n: f64,
    pub finger_speed_mm_s: f64,
    pub travel_limit_mm: f64,
    pub trust_region_mm: f64,
    pub contact_margin_mm: f64,
    pub max_steps: u64,
    /// Damping of the free part (N/mm); small against the finger stiffness.
    pub part_damping_n_per_mm: f64,
    /// Characteristic length that scales rotation into mm (mm).
    pub rotation_scale_mm: f64,
}

/// A finger's start and direction of travel, in the gripper frame.
#[derive(Debug, Clone, Copy)]
pub struct FingerSetup {
    pub start_mm: Point2<f64>,
    pub approach: Vector2<f64>,
}

/// One contact, in the gripper frame.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    pub finger: usize,
    pub point_mm: Point2<f64>,
    /// Unit normal from the part edge to the finger centre.
    pub normal: Vector2<f64>,
    pub gap_mm: f64,
    pub force_n: f64,
}

/// State handed to the observer while the grasp runs.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub step: u64,
    pub time_s: f64,
    pub part_in_gripper: Isometry2<f64>,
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
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::TravelLimit { finger, travel_mm } => write!(f, "finger {finger} reached its travel limit ({travel_mm:.3} mm) without being stopped by the part: the part left the convergent region"),
            Failure::NotHeld { probe, displacement_mm } => write!(f, "not held: a small force along {probe} moves the part {displacement_mm:.4} mm with the fingers locked"),
            Failure::StepBudget { steps } => write!(f, "step budget exhausted after {steps} steps (raise sim.max_steps)"),
            Failure::Solver { step, message } => write!(f, "contact program failed at step {step}: {message}"),
            Failure::StartsInCollision { finger, penetration_mm } => write!(f, "finger {finger} starts {penetration_mm:.3} mm inside the part: the positioning error exceeds gripper.start_clearance_mm"),
        }
    }
}

#[derive(Debug, Clone)]
pub struct GraspRun {
    pub part_in_gripper_before: Isometry2<f64>,
    pub part_in_gripper_final: Isometry2<f64>,
    pub finger_travel_mm: Vec<f64>,
    pub contacts: Vec<Contact>,
    pub steps: u64,
    pub time_s: f64,
    pub result: Result<(), Failure>,
}

/// The part's edges as parry segments, in the part frame.
pub struct PartEdges {
    segments: Vec<Segment>,
}

impl PartEdges {
    pub fn new(part: &PartModel) -> Self {
        let segments =
            part.loops.iter().flat_map(|l| l.edges().map(|(a, b)| Segment::new(a, b)).collect::<Vec<_>>()).collect();
        PartEdges { segments }
    }

    /// Distance from the part (part frame) of a disc of radius `r` centred at `c`.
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

    /// Contacts of a finger (centre `c` in the gripper frame) with the part
    /// at pose `pose`, for every edge closer than `margin` (gap ≤ margin).
    fn detect(
        &self,
        pose: &Isometry2<f64>,
        finger: usize,
        c: Point2<f64>,
        r: f64,
        margin: f64,
        out: &mut Vec<Contact>,
    ) {
        let local = pose.inverse_transform_point(&c);
        let first = out.len();
        for seg in &self.segments {
            let proj = seg.project_local_point(&local, true);
            let d = (local - proj.point).norm();
            let gap = d - r;
            if gap > margin || d < 1e-12 {
                continue;
            }
            let point = pose.transform_point(&proj.point);
            // The same corner reached from both of its edges is one contact.
            if out[first..].iter().any(|o| (o.point_mm - point).norm() < 1e-9) {
                continue;
            }
            let normal = pose.rotation * ((local - proj.point) / d);
            out.push(Contact { finger, point_mm: point, normal, gap_mm: gap, force_n: 0.0 });
        }
    }
}

struct StepSolution {
    dq: [f64; 3],
    ds: Vec<f64>,
    forces: Vec<f64>,
}

/// One QP: the motion of the part and of the free fingers.
fn solve_step(
    pose: &Isometry2<f64>,
    fingers: &[FingerSetup],
    free: &[usize],
    lag: &[f64],
    contacts: &[Contact],
    ext_force: [f64; 3],
    p: &MechanicsParams,
    finger_step: f64,
) -> Result<StepSolution, String> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let nf = free.len();
    let n = 3 + nf;
    let l = p.rotation_scale_mm;
    let k = p.finger_stiffness_n_per_mm;
    // P: diagonal, upper triangle.
    let mut pdiag = vec![p.part_damping_n_per_mm; 3];
    pdiag.extend(std::iter::repeat(k).take(nf));
    let pm = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), pdiag);
    let mut q = vec![-ext_force[0], -ext_force[1], -ext_force[2]];
    q.extend(free.iter().map(|&i| -k * lag[i]));
    // Rows: contacts, then the boxes.
    let t = pose.translation.vector;
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    for c in contacts {
        let rel = c.point_mm.coords - t;
        let perp = Vector2::new(-rel.y, rel.x);
        // gap + J z >= 0  ->  -J z <= gap
        let mut row = vec![(0, c.normal.x), (1, c.normal.y), (2, c.normal.dot(&perp) / l)];
        if let Some(col) = free.iter().position(|&i| i == c.finger) {
            row.push((3 + col, -c.normal.dot(&fingers[c.finger].approach)));
        }
        rows.push(row);
        b.push(c.gap_mm);
    }
    for j in 0..n {
        let bound = if j < 3 { p.trust_region_mm } else { finger_step };
        rows.push(vec![(j, 1.0)]);
        b.push(bound);
        rows.push(vec![(j, -1.0)]);
        b.push(bound);
    }
    let m = rows.len();
    let mut trip_i = Vec::new();
    let mut trip_j = Vec::new();
    let mut trip_v = Vec::new();
    for (ri, row) in rows.iter().enumerate() {
        for &(cj, v) in row {
            if v != 0.0 {
                trip_i.push(ri);
                trip_j.push(cj);
                trip_v.push(v);
            }
        }
    }
    let am = CscMatrix::new_from_triplets(m, n, trip_i, trip_j, trip_v);
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let settings = DefaultSettingsBuilder::default().verbose(false).max_iter(200).build().map_err(|e| e.to_string())?;
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).map_err(|e| format!("{e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => return Err(format!("{other:?}")),
    }
    let x = &solver.solution.x;
    Ok(StepSolution {
        dq: [x[0], x[1], x[2] / l],
        ds: x[3..].to_vec(),
        forces: solver.solution.z[..contacts.len()].to_vec(),
    })
}

/// Runs one grasp from `part_in_gripper_before`.
///
/// Behavior: fingers advance at `finger_speed_mm_s` in steps of the trust
/// region; every step re-detects contacts and solves the step QP; a finger
/// locks when its servo force reaches the lock force. When all fingers are
/// locked the part is probed (see the module doc).
///
/// Performance: one small QP (3 + fingers variables) per step in contact;
/// steps without contact cost a few distance queries.
pub fn run_grasp(
    part: &PartModel,
    fingers: &[FingerSetup],
    part_in_gripper_before: Isometry2<f64>,
    p: &MechanicsParams,
    observer: &mut dyn FnMut(&Snapshot),
    observe_every: u64,
) -> GraspRun {
    let edges = PartEdges::new(part);
    let nf = fingers.len();
    let r = p.finger_radius_mm;
    let delta = p.trust_region_mm;
    let dt = delta / p.finger_speed_mm_s;
    let mut pose = part_in_gripper_before;
    let mut s = vec![0.0f64; nf];
    let mut cmd = vec![0.0f64; nf];
    let mut locked = vec![false; nf];
    let mut contacts: Vec<Contact> = Vec::new();
    let centre = |s: &[f64], i: usize| fingers[i].start_mm + fingers[i].approach * s[i];
    let finish = |pose: Isometry2<f64>, s: &[f64], contacts: Vec<Contact>, steps: u64, result| GraspRun {
        part_in_gripper_before,
        part_in_gripper_final: pose,
        finger_travel_mm: s.to_vec(),
        contacts,
        steps,
        time_s: steps as f64 * dt,
        result,
    };
    // Fingers must start in free space.
    for i in 0..nf {
        let mut c = Vec::new();
        edges.detect(&pose, i, centre(&s, i), r, 0.0, &mut c);
        if let Some(worst) = c.iter().map(|c| -c.gap_mm).reduce(f64::max) {
            if worst > 1e-9 {
                return finish(pose, &s, c, 0, Err(Failure::StartsInCollision { finger: i, penetration_mm: worst }));
            }
        }
    }
    let mut stalled = vec![0u32; nf];
    let k = p.finger_stiffness_n_per_mm;
    let max_lag = p.lock_force_n / k;
    let mut step = 0u64;
    while locked.iter().any(|l| !l) {
        if step >= p.max_steps {
            return finish(pose, &s, contacts, step, Err(Failure::StepBudget { steps: step }));
        }
        step += 1;
        for i in 0..nf {
            if !locked[i] {
                // The servo force saturates at the lock force.
                cmd[i] = (cmd[i] + delta).min(s[i] + max_lag);
            }
        }
        contacts.clear();
        for i in 0..nf {
            edges.detect(&pose, i, centre(&s, i), r, p.contact_margin_mm, &mut contacts);
        }
        let free: Vec<usize> = (0..nf).filter(|&i| !locked[i]).collect();
        let lag: Vec<f64> = (0..nf).map(|i| cmd[i] - s[i]).collect();
        let s_before = s.clone();
        if contacts.is_empty() {
            for &i in &free {
                s[i] = cmd[i];
            }
        } else {
            let sol = match solve_step(&pose, fingers, &free, &lag, &contacts, [0.0; 3], p, 2.0 * delta) {
                Ok(sol) => sol,
                Err(message) => return finish(pose, &s, contacts, step, Err(Failure::Solver { step, message })),
            };
            for (c, f) in contacts.iter_mut().zip(&sol.forces) {
                c.force_n = *f;
            }
            pose = Isometry2::new(
                pose.translation.vector + Vector2::new(sol.dq[0], sol.dq[1]),
                pose.rotation.angle() + sol.dq[2],
            );
            for (col, &i) in free.iter().enumerate() {
                s[i] += sol.ds[col];
            }
        }
        for i in 0..nf {
            if locked[i] {
                continue;
            }
            if s[i] > p.travel_limit_mm {
                return finish(pose, &s, contacts, step, Err(Failure::TravelLimit { finger: i, travel_mm: s[i] }));
            }
            let at_force = k * (cmd[i] - s[i]) >= STALL_FORCE_FRACTION * p.lock_force_n;
            let still = (s[i] - s_before[i]).abs() < STALL_SPEED_FRACTION * delta;
            stalled[i] = if at_force && still { stalled[i] + 1 } else { 0 };
            if stalled[i] >= STALL_STEPS {
                locked[i] = true;
                cmd[i] = s[i];
            }
        }
        if observe_every > 0 && (step % observe_every == 0 || locked.iter().all(|l| *l)) {
            observer(&Snapshot {
                step,
                time_s: step as f64 * dt,
                part_in_gripper: pose,
                finger_centres_mm: (0..nf).map(|i| centre(&s, i)).collect(),
                locked: locked.clone(),
                contacts: contacts.clone(),
            });
        }
    }
    // Final contacts (forces as at the last step: the fingers hold them).
    let mut final_contacts = Vec::new();
    for i in 0..nf {
        edges.detect(&pose, i, centre(&s, i), r, p.contact_margin_mm.min(0.01), &mut final_contacts);
    }
    for c in final_contacts.iter_mut() {
        c.force_n = contacts
            .iter()
            .filter(|o| o.finger == c.finger && (o.point_mm - c.point_mm).norm() < 0.05)
            .map(|o| o.force_n)
            .fold(0.0, f64::max);
    }
    let held = probe_held(&pose, fingers, &final_contacts, p);
    finish(pose, &s, final_contacts, step, held)
}

/// Pushes the part with small forces along ±x, ±y, ±θ, fingers locked.
fn probe_held(
    pose: &Isometry2<f64>,
    fingers: &[FingerSetup],
    contacts: &[Contact],
    p: &MechanicsParams,
) -> Result<(), Failure> {
    let probes: [(&'static str, [f64; 3]); 6] = [
        ("+x", [1.0, 0.0, 0.0]),
        ("-x", [-1.0, 0.0, 0.0]),
        ("+y", [0.0, 1.0, 0.0]),
        ("-y", [0.0, -1.0, 0.0]),
        ("+rot z", [0.0, 0.0, 1.0]),
        ("-rot z", [0.0, 0.0, -1.0]),
    ];
    for (name, f) in probes {
        // A force large against the damping: a free direction runs to the
        // trust region, a held one barely moves.
        let force = [f[0] * 10.0, f[1] * 10.0, f[2] * 10.0];
        let sol = solve_step(pose, fingers, &[], &[], contacts, force, p, 0.0)
            .map_err(|message| Failure::Solver { step: 0, message })?;
        let disp = (sol.dq[0].powi(2) + sol.dq[1].powi(2)).sqrt() + (sol.dq[2] * p.rotation_scale_mm).abs();
        if disp > 0.25 * p.trust_region_mm {
            return Err(Failure::NotHeld { probe: name, displacement_mm: disp });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::{LoopKind, PartLoop};

    /// A plate with a triangular hole, and three fingers of radius 3 planned
    /// in the hole's corners (centres on the corner bisectors, touching both
    /// edges), approaching along the bisectors.
    fn setup() -> (PartModel, Vec<(Point2<f64>, Vector2<f64>)>) {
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

    fn params() -> MechanicsParams {
        MechanicsParams {
            finger_radius_mm: 3.0,
            finger_stiffness_n_per_mm: 200.0,
            lock_force_n: 20.0,
            finger_speed_mm_s: 10.0,
            travel_limit_mm: 8.0,
            trust_region_mm: 0.005,
            contact_margin_mm: 0.05,
            max_steps: 20000,
            part_damping_n_per_mm: 0.2,
            rotation_scale_mm: 50.0,
        }
    }

    fn fingers_from(plan: &[(Point2<f64>, Vector2<f64>)], clearance: f64) -> Vec<FingerSetup> {
        plan.iter().map(|(c, a)| FingerSetup { start_mm: c - a * clearance, approach: *a }).collect()
    }

    #[test]
    fn the_part_ends_at_its_nominal_pose_whatever_the_initial_error() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 3.0);
        // The gripper frame is the part frame here: nominal pose = identity.
        for (dx, dy, rz) in
            [(0.0, 0.0, 0.0), (0.6, -0.3, 0.0), (-0.5, 0.5, 0.003), (0.2, 0.7, -0.004), (-0.8, -0.2, 0.002)]
        {
            let run = run_grasp(&part, &fingers, Isometry2::new(Vector2::new(dx, dy), rz), &params(), &mut |_| {}, 0);
            assert_eq!(run.result, Ok(()), "error ({dx}, {dy}, {rz})");
            let t = run.part_in_gripper_final.translation.vector;
            let a = run.part_in_gripper_final.rotation.angle();
            assert!(t.norm() < 1e-3 && (a * 50.0).abs() < 1e-3, "error ({dx}, {dy}, {rz}) ended at {t:?}, {a} rad");
            // Each finger wedges in its corner: two contacts per finger.
            for i in 0..3 {
                assert_eq!(run.contacts.iter().filter(|c| c.finger == i).count(), 2, "{:?}", run.contacts);
            }
        }
    }

    #[test]
    fn without_the_part_the_fingers_run_to_their_travel_limit() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 3.0);
        // Part 30 mm away: nothing stops the fingers.
        let run = run_grasp(&part, &fingers, Isometry2::new(Vector2::new(0.0, 30.0), 0.0), &params(), &mut |_| {}, 0);
        assert!(
            matches!(run.result, Err(Failure::StartsInCollision { .. }) | Err(Failure::TravelLimit { .. })),
            "{:?}",
            run.result
        );
        let far = run_grasp(
            &part,
            &fingers_from(&plan, 3.0),
            Isometry2::new(Vector2::new(500.0, 0.0), 0.0),
            &params(),
            &mut |_| {},
            0,
        );
        assert!(matches!(far.result, Err(Failure::TravelLimit { .. })), "{:?}", far.result);
    }

    #[test]
    fn a_finger_starting_inside_the_material_is_reported() {
        let (part, plan) = setup();
        let fingers = fingers_from(&plan, 0.5);
        let run = run_grasp(&part, &fingers, Isometry2::new(Vector2::new(0.0, 2.0), 0.0), &params(), &mut |_| {}, 0);
        assert!(matches!(run.result, Err(Failure::StartsInCollision { .. })), "{:?}", run.result);
        assert!(run.result.unwrap_err().to_string().contains("start_clearance_mm"));
    }

    #[test]
    fn one_finger_pushes_the_free_part_away_and_two_wedged_fingers_hold_it() {
        let (part, plan) = setup();
        let run = run_grasp(&part, &fingers_from(&plan[..1], 3.0), Isometry2::identity(), &params(), &mut |_| {}, 0);
        assert!(matches!(run.result, Err(Failure::TravelLimit { .. })), "{:?}", run.result);
        // Two fingers wedged in two corners give four contacts: planar form closure.
        let run = run_grasp(
            &part,
            &fingers_from(&plan[..2], 3.0),
            Isometry2::new(Vector2::new(0.3, -0.2), 0.001),
            &params(),
            &mut |_| {},
            0,
        );
        assert_eq!(run.result, Ok(()));
        assert_eq!(run.contacts.len(), 4);
    }
}
