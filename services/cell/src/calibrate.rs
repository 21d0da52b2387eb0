//! The grasp prediction checked against the simulator (`docs/prediction.md`).
//!
//! A case is a part, a mode and the cell's error sources; its grasp is the
//! solver's first (ordered by prediction) or the rank asked for. Each trial
//! runs the simulator from a seeded start, as a job does (robot error, the
//! station's placement error, a fresh part per trial), and classifies the
//! end state from the simulated contacts alone: planned when every finger
//! touches as many distinct edges as planned. The spreads compare the
//! part's pose error in the gripper (`TrialResult::after`) over the
//! planned-state trials with the prediction's `after_std_*`.
//!
//! ## Entry points
//! - [`run_case`]`(config, case, trials, seed, threads)`: one case's
//!   [`Calibration`]: predicted and simulated side by side.
//! - [`Calibration::check`]: the study's criteria, as failures in words.

use anyhow::Context;
use nalgebra::{Isometry3, Point2, Vector2};
use rfa_shared::config::{ConfigDir, PoseErrorStd};
use rfa_shared::ids::{JobId, PartId, RobotId};
use rfa_shared::msg::{ExecuteRequest, GraspMode, GraspStatus, StdMm, StdMrad};
use rfa_shared::part::PartModel;
use rfa_shared::pose::PoseError6;
use serde::Serialize;

/// One calibration case.
#[derive(Debug, Clone)]
pub struct CalibrationCase {
    pub name: String,
    pub part: PartModel,
    pub mode: GraspMode,
    pub robot: RobotId,
    pub placement_error: Option<PoseErrorStd>,
    /// Which grasp of the solver's order (1 = first).
    pub rank: usize,
}

/// A case's prediction beside its simulation.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub name: String,
    pub part: PartId,
    pub trials: u64,
    pub predicted_planned_probability: f64,
    /// Simulated trials that ended in the planned contact set.
    pub simulated_planned: u64,
    /// Simulated trials that ended held, in any contact set.
    pub simulated_held: u64,
    pub predicted_after_std_mm: StdMm,
    pub predicted_after_std_mrad: StdMrad,
    /// Over the trials in the planned contact set.
    pub simulated_after_std_mm: StdMm,
    pub simulated_after_std_mrad: StdMrad,
    pub predicted_error_p99_mm: f64,
    /// Largest simulated outline error over the held trials (mm).
    pub simulated_max_error_mm: f64,
    /// The simulated 99th percentile of the outline error over all trials
    /// (failed grasps count as infinitely far).
    pub simulated_error_p99_mm: f64,
    /// Predicted fraction within 0.1 mm against the simulated count.
    pub predicted_within_0_1: f64,
    pub simulated_within_0_1: u64,
    /// The end states the prediction gave a probability, in words.
    pub predicted_states: Vec<(String, f64)>,
    /// The fingers those end states leave off their planned contacts.
    pub predicted_state_fingers: Vec<usize>,
    /// The planned grasp: finger centres (mm) and edges touched per finger.
    pub centres_mm: Vec<[f64; 2]>,
    pub planned_edges: Vec<usize>,
    /// Simulated held end states other than planned: edges touched per
    /// finger, with counts (trials not held count in `simulated_held`).
    pub simulated_states: Vec<(Vec<usize>, u64)>,
    pub limits: Vec<String>,
}

impl Calibration {
    /// The study's criteria; each failure in words (empty: all hold).
    ///
    /// - The simulated count of planned end states lies in the binomial
    ///   band of the predicted probability: within 3 σ + 1 trial.
    /// - Every simulated end state other than planned is one the prediction
    ///   gave a probability: each finger off its planned contacts there is
    ///   a finger of a predicted end state.
    /// - Where the planned state has at least 5 simulated trials, each
    ///   axis's predicted spread, in the plane and out of it, is within a
    ///   factor of 2 of the simulated one where either exceeds 0.005 mm
    ///   (rotations at 50 mm), within 0.005 mm otherwise.
    pub fn check(&self) -> Vec<String> {
        let mut out = Vec::new();
        let n = self.trials as f64;
        let p = self.predicted_planned_probability;
        let band = 3.0 * (n * p * (1.0 - p)).sqrt() + 1.0;
        if (self.simulated_planned as f64 - n * p).abs() > band {
            out.push(format!(
                "{}: {} of {} trials ended in the planned contact set, predicted {:.1} ± {band:.1}",
                self.name,
                self.simulated_planned,
                self.trials,
                n * p
            ));
        }
        for (edges, count) in &self.simulated_states {
            let unforeseen: Vec<usize> = (0..edges.len())
                .filter(|&f| self.planned_edges.get(f) != Some(&edges[f]))
                .filter(|f| !self.predicted_state_fingers.contains(f))
                .collect();
            if !unforeseen.is_empty() {
                out.push(format!(
                    "{}: {count} trials ended with finger(s) {unforeseen:?} off their planned contacts (edges per finger {edges:?}, planned {:?}), an end state the prediction gave no probability",
                    self.name, self.planned_edges
                ));
            }
        }
        if self.simulated_planned >= 5 {
            let pairs = [
                ("x", self.predicted_after_std_mm.x, self.simulated_after_std_mm.x),
                ("y", self.predicted_after_std_mm.y, self.simulated_after_std_mm.y),
                ("rz at 50 mm", self.predicted_after_std_mrad.rz * 0.05, self.simulated_after_std_mrad.rz * 0.05),
                ("z", self.predicted_after_std_mm.z, self.simulated_after_std_mm.z),
                ("rx at 50 mm", self.predicted_after_std_mrad.rx * 0.05, self.simulated_after_std_mrad.rx * 0.05),
                ("ry at 50 mm", self.predicted_after_std_mrad.ry * 0.05, self.simulated_after_std_mrad.ry * 0.05),
            ];
            for (axis, predicted, simulated) in pairs {
                let ok = if predicted.max(simulated) > 0.005 {
                    predicted <= 2.0 * simulated && simulated <= 2.0 * predicted
                } else {
                    (predicted - simulated).abs() <= 0.005
                };
                if !ok {
                    out.push(format!(
                        "{}: after spread along {axis}: predicted {predicted:.4} mm, simulated {simulated:.4} mm",
                        self.name
                    ));
                }
            }
        }
        out
    }
}

/// Distinct edges a finger touches in a simulated end state (its final
/// contacts, within 0.01 mm): contacts whose normals in the plane lie
/// within 20° are one edge (the two flanks of a groove, and the pieces of
/// a wavy edge).
fn edges_touched(contacts: &[rfa_shared::msg::ContactReport], finger: usize) -> usize {
    let mut normals: Vec<(Vector2<f64>, f64)> = Vec::new();
    for c in contacts.iter().filter(|c| c.finger == finger) {
        let Some(n) = Vector2::new(c.normal.x, c.normal.y).try_normalize(1e-9) else { continue };
        match normals.iter_mut().find(|(m, _)| m.dot(&n) > 20f64.to_radians().cos()) {
            Some(kept) => kept.1 += c.force_n,
            None => normals.push((n, c.force_n)),
        }
    }
    normals.len()
}

/// Runs one case: solves, predicts, simulates `trials` grasps on `threads`.
///
/// Behavior: the simulator never sees the prediction; the end state comes
/// from its contacts and pose alone.
pub fn run_case(
    config: &ConfigDir,
    case: &CalibrationCase,
    trials: u64,
    seed: u64,
    threads: usize,
) -> anyhow::Result<Calibration> {
    let cell = &config.cell;
    let mut req = cell.gripper.solve_request(case.part.id.clone());
    req.mode = case.mode;
    req.errors = cell.error_sources(&case.robot, case.placement_error.as_ref());
    let (grasps, _) = rfa_grasp_solver::solve_with(&case.part, &req)
        .map_err(|e| NoGrasp { case: case.name.clone(), reason: e.to_string() })?;
    let grasp = grasps
        .get(case.rank.saturating_sub(1))
        .with_context(|| format!("{}: no grasp of rank {}", case.name, case.rank))?
        .clone();
    let prediction = grasp.prediction.clone().with_context(|| format!("{}: the grasp has no prediction", case.name))?;
    let mut robot = rfa_cell_sim::robot::SimRobot::from_config(cell, &case.robot)
        .with_context(|| format!("robot {:?} is not in cell.toml", case.robot.as_str()))?;
    robot.publish_every_steps = 0;
    let nominal = grasp.gripper_in_part.inverse();
    let planned_edges: Vec<usize> = grasp.fingers.iter().map(|f| f.contacts_mm.len().min(2)).collect();
    let job = JobId::new("calibration").expect("a valid id");
    let rows = crate::campaign::parallel_trials(
        trials,
        threads,
        &|t| {
            let req = ExecuteRequest {
                job: job.clone(),
                trial: t,
                seed: rfa_shared::stats::mix_seed(seed, t),
                part: case.part.clone(),
                part_pose_world: Isometry3::identity(),
                grasp: grasp.clone(),
                placement_error: case.placement_error,
            };
            let out = robot.execute(&req, &mut |_, _| {});
            let held = matches!(out.status, GraspStatus::Held);
            let planned =
                held && planned_edges.iter().enumerate().all(|(f, want)| edges_touched(&out.contacts, f) == *want);
            let error = rfa_sequencer::report::max_vertex_error_mm(&case.part, &nominal, &out.part_in_gripper_final);
            let after = PoseError6::between(&nominal, &out.part_in_gripper_final);
            let touched: Vec<usize> = (0..planned_edges.len()).map(|f| edges_touched(&out.contacts, f)).collect();
            (held, planned, error, after, touched)
        },
        &|_| {},
    );
    let planned_after: Vec<PoseError6> = rows.iter().filter(|r| r.1).map(|r| r.3).collect();
    let (simulated_after_std_mm, simulated_after_std_mrad) = rfa_shared::stats::pose_spread(&planned_after);
    let mut all: Vec<f64> = rows.iter().map(|r| if r.0 { r.2 } else { f64::INFINITY }).collect();
    all.sort_by(f64::total_cmp);
    let p99 = all.get(((all.len() as f64 - 1.0) * 0.99).round() as usize).copied().unwrap_or(0.0);
    Ok(Calibration {
        name: case.name.clone(),
        part: case.part.id.clone(),
        trials,
        predicted_planned_probability: prediction.planned_probability,
        simulated_planned: rows.iter().filter(|r| r.1).count() as u64,
        simulated_held: rows.iter().filter(|r| r.0).count() as u64,
        predicted_after_std_mm: prediction.after_std_mm,
        predicted_after_std_mrad: prediction.after_std_mrad,
        simulated_after_std_mm,
        simulated_after_std_mrad,
        predicted_error_p99_mm: prediction.error_p99_mm,
        simulated_max_error_mm: rows.iter().filter(|r| r.0).map(|r| r.2).fold(0.0, f64::max),
        simulated_error_p99_mm: if p99.is_finite() { p99 } else { f64::MAX },
        predicted_within_0_1: prediction.fraction_within(0.1),
        simulated_within_0_1: rows.iter().filter(|r| r.0 && r.2 <= 0.1).count() as u64,
        predicted_states: prediction.other_end_states.iter().map(|s| (s.description.clone(), s.probability)).collect(),
        predicted_state_fingers: prediction.other_end_states.iter().map(|s| s.finger).collect(),
        centres_mm: grasp.fingers.iter().map(|f| [f.centre_mm.x, f.centre_mm.y]).collect(),
        planned_edges: planned_edges.clone(),
        simulated_states: {
            let mut states: Vec<(Vec<usize>, u64)> = Vec::new();
            for r in rows.iter().filter(|r| r.0 && !r.1) {
                match states.iter_mut().find(|s| s.0 == r.4) {
                    Some(s) => s.1 += 1,
                    None => states.push((r.4.clone(), 1)),
                }
            }
            states
        },
        limits: prediction.limits.clone(),
    })
}

/// A rectangular plate with one cut-out whose corners are filleted with
/// `fillet_mm` (0: sharp), rotated by `turn_rad`, and a few rivet holes
/// (not grasped): a part the solver's authors did not design for.
pub fn plate_with_cutout(id: &str, size: (f64, f64), hole: (f64, f64), fillet_mm: f64, turn_rad: f64) -> PartModel {
    use rfa_shared::part::{LoopArc, LoopKind, PartLoop};
    let (w, h) = size;
    let c = Point2::new(w / 2.0, h / 2.0);
    let rot = nalgebra::Rotation2::new(turn_rad);
    let at = |x: f64, y: f64| c + rot * Vector2::new(x, y);
    let outer = PartLoop::new(
        LoopKind::Outer,
        false,
        vec![Point2::new(0.0, 0.0), Point2::new(w, 0.0), Point2::new(w, h), Point2::new(0.0, h)],
    );
    // The cut-out, clockwise (holes run clockwise), corners filleted.
    let (hw, hh) = (hole.0 / 2.0, hole.1 / 2.0);
    let corners = [(-hw, -hh), (-hw, hh), (hw, hh), (hw, -hh)];
    let mut vertices = Vec::new();
    let mut arcs = Vec::new();
    for (k, &(x, y)) in corners.iter().enumerate() {
        if fillet_mm <= 0.0 {
            vertices.push(at(x, y));
            continue;
        }
        let inward = Vector2::new(-x.signum(), -y.signum()) * fillet_mm;
        let centre = Vector2::new(x, y) + inward;
        // Clockwise corners: from the incoming edge's end to the outgoing's start.
        let start_angle = match k {
            0 => std::f64::consts::PI,
            1 => std::f64::consts::FRAC_PI_2,
            2 => 0.0,
            _ => -std::f64::consts::FRAC_PI_2,
        } + std::f64::consts::FRAC_PI_2;
        let first = vertices.len();
        // Chords within 0.005 mm of the arc, as the DXF import samples them.
        let chord = 2.0 * (1.0 - (0.005f64 / fillet_mm).min(1.0)).acos();
        let pieces = (std::f64::consts::FRAC_PI_2 / chord.max(1e-3)).ceil() as usize;
        for i in 0..=pieces {
            let t = start_angle - std::f64::consts::FRAC_PI_2 * i as f64 / pieces as f64 + turn_rad;
            vertices.push(c + rot * centre + Vector2::new(t.cos(), t.sin()) * fillet_mm);
        }
        arcs.push(LoopArc {
            first_vertex: first,
            edge_count: pieces,
            centre_mm: c + rot * centre,
            radius_mm: fillet_mm,
        });
    }
    let mut cut = PartLoop::new(LoopKind::Hole, true, vertices);
    cut.arcs = arcs;
    let rivet = |x: f64, y: f64| {
        let v: Vec<Point2<f64>> = (0..24)
            .map(|k| {
                let t = -(k as f64) * std::f64::consts::TAU / 24.0;
                Point2::new(x + 2.5 * t.cos(), y + 2.5 * t.sin())
            })
            .collect();
        PartLoop::new(LoopKind::Hole, false, v)
    };
    PartModel::from_loops(id, 1.2, vec![outer, cut, rivet(8.0, 8.0), rivet(w - 8.0, 8.0), rivet(w - 8.0, h - 8.0)])
        .expect("a valid test part")
}

/// Why [`run_case`] ran no trial: the solver found no grasp for the case's
/// part with this gripper (a row of the study, not a failure of it).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{case}: the solver found no grasp: {reason}")]
pub struct NoGrasp {
    pub case: String,
    pub reason: String,
}

/// The `.toml` files of `dir`, sorted.
fn toml_files(dir: &std::path::Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    Ok(files)
}

/// The study's cases: every shipped job's parts as its job grasps them,
/// every other shipped part as the default job's robot would grasp it
/// (inside-out, the solver's first grasp), and plates the solver was not
/// tuned on: a sharp-cornered cut-out and laser-cut ones with 5 and 10 mm
/// fillets, turned off the axes.
pub fn study_cases(config: &ConfigDir) -> anyhow::Result<Vec<CalibrationCase>> {
    let mut cases = Vec::new();
    for path in toml_files(&config.jobs_dir())? {
        let id = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        let job = config.job(&JobId::new(&id)?)?;
        let mut sides = vec![(job.part.clone(), job.robot.clone(), job.placement_error)];
        if let Some(a) = &job.assembly {
            sides.push((a.part.clone(), a.robot.clone(), a.placement_error));
        }
        for (part, robot, placement_error) in sides {
            let path = config.parts_dir().join(format!("{part}.toml"));
            let model = rfa_geometry::load_descriptor(&path).with_context(|| format!("loading {}", path.display()))?;
            cases.push(CalibrationCase {
                name: format!("{id}/{part}"),
                part: model,
                mode: job.mode,
                robot,
                placement_error,
                rank: job.solver.rank,
            });
        }
    }
    // The shipped parts no job grasps, as the default job's robot and
    // station would, inside-out with the solver's first grasp: a user's
    // next job may well be one of them.
    let default_job = config.job(&config.cell.cell.default_job)?;
    for path in toml_files(&config.parts_dir())? {
        let model = rfa_geometry::load_descriptor(&path).with_context(|| format!("loading {}", path.display()))?;
        if cases.iter().any(|c| c.part.id == model.id) {
            continue;
        }
        cases.push(CalibrationCase {
            name: format!("{} (no job)", model.id),
            part: model,
            mode: GraspMode::InsideOut,
            robot: default_job.robot.clone(),
            placement_error: default_job.placement_error,
            rank: 1,
        });
    }
    let robot = config.cell.robots.first().map(|r| r.id.clone()).context("cell.toml has no robot")?;
    for (name, fillet, turn) in [("sharp-cutout", 0.0, 0.3), ("fillet-5", 5.0, -0.2), ("fillet-10", 10.0, 0.1)] {
        cases.push(CalibrationCase {
            name: name.into(),
            part: plate_with_cutout(name, (160.0, 110.0), (90.0, 55.0), fillet, turn),
            mode: GraspMode::InsideOut,
            robot: robot.clone(),
            placement_error: None,
            rank: 1,
        });
    }
    Ok(cases)
}
