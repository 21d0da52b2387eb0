//! The simulated robot: places the gripper with a seeded positioning error,
//! then runs the gripper's fingers through [`crate::mechanics`].

use crate::mechanics::{run_grasp, FingerSetup, MechanicsParams, Snapshot};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rfa_shared::config::{CellConfig, RobotConfig};
use rfa_shared::ids::RobotId;
use rfa_shared::msg::{ContactReport, ExecuteOutcome, ExecuteRequest, GraspStatus};
use rfa_shared::pose::{from_planar, planar, to_planar};
use std::time::Instant;

/// Everything the simulator needs to know about one robot and its gripper.
#[derive(Debug, Clone)]
pub struct SimRobot {
    pub robot: RobotConfig,
    pub mechanics: MechanicsParams,
    pub start_clearance_mm: f64,
    pub groove_height_mm: f64,
    pub finger_position_std_mm: f64,
    pub publish_every_steps: u64,
}

/// Distinct random streams drawn from one request seed.
const FINGER_STREAM: u64 = 0x66_69_6e_67_65_72;
const MOVE_STREAM: u64 = 0x6d_6f_76_65;
const PLACEMENT_STREAM: u64 = 0x70_6c_61_63_65;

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
                finger_stiffness_n_per_mm: g.finger_stiffness_n_per_mm,
                lock_force_n: g.lock_force_n,
                finger_speed_mm_s: g.finger_speed_mm_s,
                travel_limit_mm: g.travel_limit_mm,
                trust_region_mm: cell.sim.trust_region_mm,
                contact_margin_mm: cell.sim.contact_margin_mm,
                max_steps: cell.sim.max_steps,
                part_damping_n_per_mm: g.finger_stiffness_n_per_mm * 1e-3,
                rotation_scale_mm: 50.0,
            },
            start_clearance_mm: g.start_clearance_mm,
            groove_height_mm: g.groove_height_mm,
            finger_position_std_mm: g.finger_position_std_mm,
            publish_every_steps: cell.sim.publish_every_steps,
        })
    }

    /// Samples the robot's positioning error for one placement: a planar
    /// pose (mm, rad) drawn from independent normals, seeded.
    /// The robot's base pose in the world (mm, rad).
    pub fn base_pose_world(&self) -> nalgebra::Isometry3<f64> {
        let b = self.robot.base_xyz_mm;
        nalgebra::Isometry3::new(Vector3::new(b[0], b[1], b[2]), Vector3::new(0.0, 0.0, self.robot.base_rz_rad))
    }

    pub fn sample_error(&self, seed: u64) -> nalgebra::Isometry3<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let e = self.robot.pose_error;
        let (x, y, rz) = (normal(&mut rng, e.x_mm), normal(&mut rng, e.y_mm), normal(&mut rng, e.rz_mrad * 1e-3));
        planar(x, y, rz)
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
        let part_world = match &req.placement_error {
            Some(e) => {
                let mut r = rng(req.seed, PLACEMENT_STREAM);
                req.part_pose_world
                    * planar(normal(&mut r, e.x_mm), normal(&mut r, e.y_mm), normal(&mut r, e.rz_mrad * 1e-3))
            }
            None => req.part_pose_world,
        };
        let before = gripper_world.inverse() * part_world;
        let part_to_planned_gripper = to_planar(&grasp.gripper_in_part.inverse());
        // Each finger starts back along its approach line until it clears the
        // planned part's edges by the start clearance (the gripper knows the
        // plan, not where the part really is), and sits slightly off its
        // planned line (an error source).
        let mut finger_rng = rng(req.seed, FINGER_STREAM);
        let planned_edges = crate::mechanics::PartEdges::new(&req.part);
        let fingers: Vec<FingerSetup> = grasp
            .fingers
            .iter()
            .map(|f| {
                let back = planned_edges.back_off_mm(
                    &f.centre_mm,
                    &f.approach,
                    grasp.finger_radius_mm,
                    self.start_clearance_mm,
                );
                let c = part_to_planned_gripper.transform_point(&f.centre_mm);
                let a = part_to_planned_gripper.rotation * f.approach;
                let across = Vector2::new(-a.y, a.x) * normal(&mut finger_rng, self.finger_position_std_mm);
                FingerSetup { start_mm: c - a * back + across, approach: a }
            })
            .collect();
        let mut mech = self.mechanics.clone();
        mech.finger_radius_mm = grasp.finger_radius_mm;
        let run = run_grasp(
            &req.part,
            &fingers,
            to_planar(&before),
            &mech,
            &mut |snap| observer(snap, &gripper_world),
            self.publish_every_steps,
        );
        let status = match &run.result {
            Ok(()) => GraspStatus::Held,
            Err(f) => GraspStatus::Failed { reason: f.to_string() },
        };
        ExecuteOutcome {
            robot: self.robot.id.clone(),
            trial: req.trial,
            status,
            gripper_pose_world: gripper_world,
            part_in_gripper_before: before,
            part_in_gripper_final: from_planar(&run.part_in_gripper_final),
            contacts: run.contacts.iter().map(contact_report).collect(),
            finger_centres_mm: fingers
                .iter()
                .zip(&run.finger_travel_mm)
                .map(|(f, s)| f.start_mm + f.approach * *s)
                .collect(),
            finger_travel_mm: run.finger_travel_mm,
            steps: run.steps,
            simulated_time_s: run.time_s,
            compute_time_s: started.elapsed().as_secs_f64(),
        }
    }
}

pub fn contact_report(c: &crate::mechanics::Contact) -> ContactReport {
    ContactReport {
        finger: c.finger,
        point_mm: Point3::new(c.point_mm.x, c.point_mm.y, 0.0),
        normal: Vector3::new(c.normal.x, c.normal.y, 0.0),
        force_n: c.force_n,
    }
}

/// Lifts a 2-D point of the gripper frame into 3-D.
pub fn lift(p: &Point2<f64>) -> Point3<f64> {
    Point3::new(p.x, p.y, 0.0)
}
