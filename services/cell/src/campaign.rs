//! `rfa campaign`: the seed paper's experiment (its Section 3 and Tables
//! 1-4) re-run in the simulator.
//!
//! Each case names a shipped part, a grasp mode, the solver settings and the
//! "Before" spread of the part's pose (the paper's Before row); each trial
//! places the gripper with an error drawn from that spread, lets the
//! mechanics close the fingers, measures the part (with the gauges' noise),
//! releases it and displaces it again. The part is one physical part per
//! case (its tolerance and waviness drawn once), as on the paper's bench.
//!
//! The cases live in `cell-config/campaign.toml` with the paper's numbers
//! beside them; this module is domain logic (no bus): it calls the solver
//! and the simulator in process and runs trials on every core.
//!
//! ## Entry points
//! - [`CampaignFile::load`]: the cases.
//! - [`run_case`]: one case's trials, in parallel; [`CaseResult`], [`TrialRow`].
//! - [`print_table`]: the paper's table layout, simulation beside paper.

use anyhow::{bail, Context};
use nalgebra::Isometry3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rfa_shared::config::{parse_toml, CellConfig, ConfigDir, PoseErrorStd};
use rfa_shared::ids::{JobId, PartId, RobotId};
use rfa_shared::msg::{ExecuteRequest, GraspMode, GraspPrediction, GraspStatus, SolutionCriterion};
use rfa_shared::part::PartModel;
use rfa_shared::pose::PoseError6;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The paper's row for a case, in its own units: X, Y, Rot Z, Z, Rot X,
/// Rot Y, all "mm" (rotations as displacements at `paper_rotation_lever_mm`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperRow {
    pub before: [f64; 6],
    pub after: [f64; 6],
    pub successes: u64,
    pub trials: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    pub case: u32,
    pub part: PartId,
    pub mode: GraspMode,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub criterion: SolutionCriterion,
    #[serde(default = "default_spacing")]
    pub spacing_mm: f64,
    /// Which of the solver's ranked grasps (1 = best).
    #[serde(default = "one")]
    pub rank: usize,
    /// The part's pose spread before each grasp (std per axis).
    pub before_std: PoseErrorStd,
    /// Overrides gripper.start_clearance_mm (larger errors need more room).
    #[serde(default)]
    pub start_clearance_mm: Option<f64>,
    pub paper: PaperRow,
}

fn default_spacing() -> f64 {
    1.0
}
fn one() -> usize {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    /// The paper lists rotations in mm: read them as the displacement at
    /// this distance from the part's centre of mass (mm).
    pub paper_rotation_lever_mm: f64,
    #[serde(default = "default_trials")]
    pub trials: u64,
    #[serde(default)]
    pub seed: u64,
    /// Which robot's gripper and mechanics the bench uses.
    pub robot: RobotId,
    /// A trial succeeds when the grasp holds the part and every outline
    /// vertex ends within this distance of its solution place (mm): the
    /// paper's "locate and hold".
    pub located_within_mm: f64,
    /// How the solver orders the grasps `rank` picks from: `score` (the
    /// default: the paper's own order, by perimeter) or `prediction`.
    #[serde(default = "paper_order")]
    pub order: rfa_shared::msg::GraspOrder,
    /// The gripper the bench uses: `parallel-jaw` (shipped: the seed's
    /// own, two fingers on one jaw and one on the other) or `independent`
    /// (the comparison); absent, cell.toml's `gripper.kinematics`. `rfa
    /// campaign --kinematics` overrides both.
    #[serde(default)]
    pub kinematics: Option<rfa_shared::config::GripperKinematics>,
    pub cases: Vec<CaseConfig>,
}

fn default_trials() -> u64 {
    25
}

fn paper_order() -> rfa_shared::msg::GraspOrder {
    rfa_shared::msg::GraspOrder::Score
}

impl CampaignFile {
    /// The gripper the bench runs: `kinematics`, else cell.toml's.
    pub fn gripper(&self, cell: &CellConfig) -> rfa_shared::config::GripperKinematics {
        self.kinematics.unwrap_or(cell.gripper.kinematics)
    }

    pub fn load(config: &Path) -> anyhow::Result<CampaignFile> {
        let path = config.join("campaign.toml");
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let file: CampaignFile = parse_toml(&path, &text)?;
        if file.cases.is_empty() {
            bail!("{}: no [[cases]]", path.display());
        }
        file.check().map_err(|why| anyhow::anyhow!("{}: {why}", path.display()))?;
        Ok(file)
    }

    /// The values a campaign cannot run with: a spread that is not a finite
    /// number ≥ 0 (NaN or 1e308 in a hand edit would reach the simulator as
    /// a pose error), a lever or tolerance that is not positive, a start
    /// clearance or spacing out of range.
    fn check(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 && v <= MAX_SETTING {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be a positive number of at most {MAX_SETTING}"))
            }
        };
        positive("paper_rotation_lever_mm", self.paper_rotation_lever_mm)?;
        positive("located_within_mm", self.located_within_mm)?;
        for (i, c) in self.cases.iter().enumerate() {
            let at = |field: &str| format!("cases[{i}] (case {}) {field}", c.case);
            if let Some((axis, v)) = c.before_std.first_outside(MAX_SETTING) {
                return Err(format!(
                    "{} = {v} must be a spread between 0 and {MAX_SETTING} (mm or mrad)",
                    at(&format!("before_std.{axis}"))
                ));
            }
            if let Some(clearance) = c.start_clearance_mm {
                positive(&at("start_clearance_mm"), clearance)?;
            }
            positive(&at("spacing_mm"), c.spacing_mm)?;
            if c.rank == 0 {
                return Err(format!("{} = 0: ranks count from 1 (the best grasp)", at("rank")));
            }
        }
        Ok(())
    }
}

/// The largest spread, lever, tolerance or clearance (mm or mrad) a
/// campaign may name: far beyond any bench, finite enough to simulate.
const MAX_SETTING: f64 = 1000.0;

/// Standard deviations in the six directions (mm, mrad).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, Default)]
pub struct Std6 {
    pub x_mm: f64,
    pub y_mm: f64,
    pub z_mm: f64,
    pub rx_mrad: f64,
    pub ry_mrad: f64,
    pub rz_mrad: f64,
}

impl Std6 {
    fn of(errors: &[PoseError6]) -> Std6 {
        let (mm, mrad) = rfa_shared::stats::pose_spread(errors);
        Std6 { x_mm: mm.x, y_mm: mm.y, z_mm: mm.z, rx_mrad: mrad.rx, ry_mrad: mrad.ry, rz_mrad: mrad.rz }
    }

    /// From the paper's row order (X, Y, Rot Z, Z, Rot X, Rot Y; mm).
    pub fn from_paper(row: &[f64; 6], lever_mm: f64) -> Std6 {
        let mrad = |mm: f64| mm / lever_mm * 1e3;
        Std6 {
            x_mm: row[0],
            y_mm: row[1],
            rz_mrad: mrad(row[2]),
            z_mm: row[3],
            rx_mrad: mrad(row[4]),
            ry_mrad: mrad(row[5]),
        }
    }

    fn row(&self) -> [f64; 6] {
        [self.x_mm, self.y_mm, self.rz_mrad, self.z_mm, self.rx_mrad, self.ry_mrad]
    }
}

/// One trial, as written to the CSV.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRow {
    pub case: u32,
    pub trial: u64,
    pub seed: u64,
    /// The grasp held the part: force closure at its end (the probe).
    pub held: bool,
    /// Held, and every outline vertex within `located_within_mm` of its
    /// place in the solution: the paper's success.
    pub located: bool,
    pub reason: Option<String>,
    /// Measured (gauges' noise and resolution included) pose error before and after.
    pub before: PoseError6,
    pub after: PoseError6,
    /// Largest displacement of an outline vertex from its nominal place (true pose).
    pub final_error_mm: f64,
    pub steps: u64,
    pub compute_s: f64,
    /// How the grasp ended, as the mechanics left it (not in trials.csv,
    /// whose poses are the gauges' readings): for comparing simulations.
    #[serde(skip)]
    pub end: GraspEnd,
}

/// The end of one trial's grasp in the simulator's own terms.
#[derive(Debug, Clone)]
pub struct GraspEnd {
    /// The part's true pose in the gripper frame (mm, rad).
    pub part_in_gripper: Isometry3<f64>,
    /// The contacts at the end (gripper frame, mm) with the last step's
    /// normal forces (N).
    pub contacts: Vec<rfa_shared::msg::ContactReport>,
    /// Each finger's travel along its approach at the end (mm).
    pub finger_travel_mm: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: u32,
    pub mode: GraspMode,
    /// The gripper that ran the case (campaign.toml's `kinematics`, else
    /// cell.toml's; `--kinematics` overrides both).
    pub gripper: rfa_shared::config::GripperKinematics,
    pub part: PartId,
    pub trials: u64,
    /// Trials that located and held the part (see `located_within_mm`).
    pub successes: u64,
    /// Trials that held the part (force closure), located or not.
    pub held: u64,
    /// Why the case ran no trial: the solver found no grasp (every other
    /// field then describes no trial).
    pub no_grasp: Option<String>,
    pub before_std: Std6,
    /// Over the successful trials.
    pub after_std: Std6,
    pub max_final_error_mm: f64,
    pub grasp_perimeter_mm: f64,
    pub paper_before_std: Std6,
    pub paper_after_std: Std6,
    pub paper_successes: u64,
    pub paper_trials: u64,
    /// Why trials failed, with counts.
    pub failures: Vec<(String, u64)>,
    /// The solver's prediction for the case's grasp, at the centroid and
    /// read by the gauges as the simulation is (their noise and resolution).
    pub predicted_after_std: Std6,
    /// Predicted trials ending within `located_within_mm`.
    pub predicted_successes: f64,
    pub predicted_planned_probability: f64,
    pub predicted_error_p99_mm: f64,
}

impl CaseResult {
    /// A case's row before any trial: what the paper reports for it.
    fn before_trials(file: &CampaignFile, case: &CaseConfig, part: &PartModel, cell: &CellConfig) -> CaseResult {
        let lever = file.paper_rotation_lever_mm;
        CaseResult {
            case: case.case,
            mode: case.mode,
            gripper: cell.gripper.kinematics,
            part: part.id.clone(),
            trials: 0,
            successes: 0,
            held: 0,
            no_grasp: None,
            before_std: Std6::default(),
            after_std: Std6::default(),
            max_final_error_mm: 0.0,
            grasp_perimeter_mm: 0.0,
            paper_before_std: Std6::from_paper(&case.paper.before, lever),
            paper_after_std: Std6::from_paper(&case.paper.after, lever),
            paper_successes: case.paper.successes,
            paper_trials: case.paper.trials,
            failures: Vec::new(),
            predicted_after_std: Std6::default(),
            predicted_successes: 0.0,
            predicted_planned_probability: 0.0,
            predicted_error_p99_mm: GraspPrediction::UNKNOWN_ERROR_MM,
        }
    }

    /// A case that ran no trial because there was no grasp to run: `why`.
    fn without_grasp(
        file: &CampaignFile,
        case: &CaseConfig,
        part: &PartModel,
        cell: &CellConfig,
        why: String,
    ) -> CaseResult {
        CaseResult { no_grasp: Some(why), ..Self::before_trials(file, case, part, cell) }
    }
}

/// The part's pose error (actual against nominal, both part-in-gripper)
/// in the part's frame at its centroid: where the seed's gauges measured.
fn error_at_centroid(nominal: &Isometry3<f64>, actual: &Isometry3<f64>, c: &nalgebra::Point2<f64>) -> PoseError6 {
    let about = nalgebra::Translation3::new(c.x, c.y, 0.0);
    let d = about.inverse() * (nominal.inverse() * actual) * about;
    PoseError6::between(&Isometry3::identity(), &d)
}

/// Per-trial seed: one stream per (case, trial).
fn trial_seed(seed: u64, case: u32, trial: u64) -> u64 {
    rfa_shared::stats::mix_seed(seed, (case as u64) << 32 | trial)
}

/// Runs one case: solves the grasp, then `trials` grasps on `threads`
/// threads; `progress(done)` is called as trials finish.
///
/// Behavior: the simulator never sees the planned outcome; the part's
/// final pose is the mechanics' result. Both measurements are read as the
/// gauges read them: with their noise (`sim.gauge_noise_mm`) and rounded to
/// their resolution (`sim.gauge_resolution_mm`); a rotation as its
/// displacement at the rotation lever.
pub fn run_case(
    config: &ConfigDir,
    file: &CampaignFile,
    case: &CaseConfig,
    trials: u64,
    seed: u64,
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<(CaseResult, Vec<TrialRow>)> {
    let part_path = config.root.join("parts").join(format!("{}.toml", case.part));
    let part = rfa_geometry::load_descriptor(&part_path)
        .with_context(|| format!("case {}: loading part {} ({})", case.case, case.part, part_path.display()))?;
    // The bench's gripper: the campaign's kinematics and the case's start
    // clearance over cell.toml's.
    let mut cell = config.cell.clone();
    cell.gripper.kinematics = file.gripper(&config.cell);
    if let Some(c) = case.start_clearance_mm {
        cell.gripper.start_clearance_mm = c;
    }
    let mut req = cell.gripper.solve_request(part.id.clone());
    req.mode = case.mode;
    req.criterion = case.criterion;
    req.spacing_mm = case.spacing_mm;
    req.order = file.order;
    // The bench's error sources: the case's start spread (the robot places
    // exactly), the gripper's and the part's as configured.
    let mut errors = cell.error_sources(&file.robot, None);
    errors.start_std = case.before_std;
    // One physical part per case (as the simulator's part_instance_seed below).
    errors.same_part_every_grasp = true;
    req.errors = errors;
    // A case without a grasp is a row of the table with its reason, not
    // the end of the campaign.
    let grasps = match rfa_grasp_solver::solve_with(&part, &req) {
        Ok((grasps, _)) => grasps,
        Err(e) => {
            return Ok((
                CaseResult::without_grasp(file, case, &part, &cell, format!("the solver found no grasp: {e}")),
                Vec::new(),
            ))
        }
    };
    let Some(grasp) = grasps.get(case.rank.saturating_sub(1)).cloned() else {
        let why = format!("rank = {} but the solver returned {} grasps", case.rank, grasps.len());
        return Ok((CaseResult::without_grasp(file, case, &part, &cell, why), Vec::new()));
    };
    let mut robot = rfa_cell_sim::robot::SimRobot::from_config(&cell, &file.robot)
        .with_context(|| format!("campaign robot {:?} is not in cell.toml", file.robot.as_str()))?;
    // The paper displaced the part, not the robot: the spread is drawn in
    // the part's frame about its centroid, the robot places exactly.
    robot.robot.pose_error = PoseErrorStd { x_mm: 0.0, y_mm: 0.0, rz_mrad: 0.0, z_mm: 0.0, rx_mrad: 0.0, ry_mrad: 0.0 };
    robot.publish_every_steps = 0;
    let centroid = rfa_cell_sim::robot::part_centroid(&part);
    // One physical part per case.
    robot.part_instance_seed = Some(trial_seed(seed, case.case, u64::MAX));
    let nominal = grasp.gripper_in_part.inverse();
    let gauge = cell.sim.gauge_noise_mm;
    let resolution = cell.sim.gauge_resolution_mm;
    let lever = file.paper_rotation_lever_mm;
    let job = JobId::new(&format!("campaign-case-{}", case.case)).expect("a valid id");
    let rows = parallel_trials(
        trials,
        threads,
        &|t| {
            let trial_seed = trial_seed(seed, case.case, t);
            let req = ExecuteRequest {
                job: job.clone(),
                trial: t,
                seed: trial_seed,
                part: part.clone(),
                part_pose_world: Isometry3::identity(),
                grasp: grasp.clone(),
                placement_error: Some(case.before_std),
            };
            let out = robot.execute(&req, &mut |_, _| {});
            let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(trial_seed ^ 0x6761_7567_65);
            let mut measure = |e: PoseError6| gauge_reading(e, gauge, resolution, lever, &mut noise);
            let before = measure(error_at_centroid(&nominal, &out.part_in_gripper_before, &centroid));
            let after = measure(error_at_centroid(&nominal, &out.part_in_gripper_final, &centroid));
            let final_error_mm =
                rfa_sequencer::report::max_vertex_error_mm(&part, &nominal, &out.part_in_gripper_final);
            let (held, located, reason) = match &out.status {
                GraspStatus::Held if final_error_mm <= file.located_within_mm => (true, true, None),
                GraspStatus::Held => (
                    true,
                    false,
                    Some(format!(
                        "held, but not located: the part ended {final_error_mm:.3} mm from the solution (located_within_mm = {})",
                        file.located_within_mm
                    )),
                ),
                GraspStatus::Failed { reason } => (false, false, Some(reason.clone())),
            };
            let row = TrialRow {
                case: case.case,
                trial: t,
                seed: trial_seed,
                held,
                located,
                reason,
                before,
                after,
                final_error_mm,
                steps: out.steps,
                compute_s: out.compute_time_s,
                end: GraspEnd {
                    part_in_gripper: out.part_in_gripper_final,
                    contacts: out.contacts,
                    finger_travel_mm: out.finger_travel_mm,
                },
            };
            row
        },
        progress,
    );
    let located: Vec<&TrialRow> = rows.iter().filter(|r| r.located).collect();
    let failures = failure_kinds(rows.iter().filter(|r| !r.located).map(|r| r.reason.clone().unwrap_or_default()));
    let (prediction, samples) = rfa_grasp_solver::predict::predict_with_samples(&part, &grasp, &req);
    // The prediction as the gauges would read it: at the centroid, with
    // their noise and resolution.
    let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(trial_seed(seed, case.case, u64::MAX - 1));
    let at_centroid: Vec<PoseError6> = samples
        .iter()
        .map(|p| {
            let at = PoseError6 {
                x_mm: p.x_mm - p.rz_rad * centroid.y,
                y_mm: p.y_mm + p.rz_rad * centroid.x,
                z_mm: p.z_mm + p.rx_rad * centroid.y - p.ry_rad * centroid.x,
                ..*p
            };
            gauge_reading(at, gauge, resolution, lever, &mut noise)
        })
        .collect();
    let result = CaseResult {
        trials,
        successes: located.len() as u64,
        held: rows.iter().filter(|r| r.held).count() as u64,
        before_std: Std6::of(&rows.iter().map(|r| r.before).collect::<Vec<_>>()),
        after_std: Std6::of(&located.iter().map(|r| r.after).collect::<Vec<_>>()),
        max_final_error_mm: located.iter().map(|r| r.final_error_mm).fold(0.0, f64::max),
        grasp_perimeter_mm: grasp.perimeter_mm,
        failures,
        predicted_after_std: Std6::of(&at_centroid),
        predicted_successes: prediction.fraction_within(file.located_within_mm) * trials as f64,
        predicted_planned_probability: prediction.planned_probability,
        predicted_error_p99_mm: prediction.error_p99_mm,
        ..CaseResult::before_trials(file, case, &part, &cell)
    };
    Ok((result, rows))
}

/// A pose error (at the centroid) as the bench's gauges read it: each
/// reading (mm; a rotation as its displacement at `lever_mm`) with the
/// gauges' noise, rounded to their resolution (0: not rounded).
fn gauge_reading(
    e: PoseError6,
    noise_mm: f64,
    resolution_mm: f64,
    lever_mm: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> PoseError6 {
    let mut read = |mm: f64| {
        let noisy = if noise_mm > 0.0 { mm + Normal::new(0.0, noise_mm).unwrap().sample(rng) } else { mm };
        if resolution_mm > 0.0 {
            (noisy / resolution_mm).round() * resolution_mm
        } else {
            noisy
        }
    };
    PoseError6 {
        x_mm: read(e.x_mm),
        y_mm: read(e.y_mm),
        z_mm: read(e.z_mm),
        rx_rad: read(e.rx_rad * lever_mm) / lever_mm,
        ry_rad: read(e.ry_rad * lever_mm) / lever_mm,
        rz_rad: read(e.rz_rad * lever_mm) / lever_mm,
    }
}

/// Runs `run(t)` for every trial `t` in `0..trials` on `threads` threads,
/// calling `progress(done)` as each ends; returns the results in trial order.
pub fn parallel_trials<R: Send>(
    trials: u64,
    threads: usize,
    run: &(dyn Fn(u64) -> R + Sync),
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let rows = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let t = next.fetch_add(1, Ordering::SeqCst) as u64;
                if t >= trials {
                    break;
                }
                let row = run(t);
                rows.lock().unwrap().push((t, row));
                progress(done.fetch_add(1, Ordering::SeqCst) as u64 + 1);
            });
        }
    });
    let mut rows = rows.into_inner().unwrap();
    rows.sort_by_key(|r| r.0);
    rows.into_iter().map(|r| r.1).collect()
}

/// The paper's table layout with the simulation beside the paper.
pub fn print_table(r: &CaseResult, out: &mut dyn std::io::Write) -> std::io::Result<()> {
    let mode = match r.mode {
        GraspMode::InsideOut => "inside-out",
        GraspMode::OutsideIn => "outside-in",
    };
    if let Some(why) = &r.no_grasp {
        writeln!(out, "Case {} ({mode}, part {}): no trials: {why}", r.case, r.part)?;
        return writeln!(out, "  paper: {}/{} located and held\n", r.paper_successes, r.paper_trials);
    }
    writeln!(
        out,
        "Case {} ({mode}, part {}): {}/{} located and held, {} held (paper: {}/{} located and held); largest final error {:.4} mm",
        r.case,
        r.part,
        r.successes,
        r.trials,
        r.held,
        r.paper_successes,
        r.paper_trials,
        r.max_final_error_mm
    )?;
    writeln!(out, "  Standard deviation   |  Planar                         |  Non-planar")?;
    writeln!(out, "                       |  X mm     Y mm     Rot Z mrad    |  Z mm     Rot X mrad  Rot Y mrad")?;
    for (label, s) in [
        ("Before  simulation", r.before_std),
        ("Before  paper", r.paper_before_std),
        ("After   simulation", r.after_std),
        ("After   predicted", r.predicted_after_std),
        ("After   paper", r.paper_after_std),
    ] {
        let v = s.row();
        writeln!(
            out,
            "  {label:<20} |  {:<8.4} {:<8.4} {:<13.4} |  {:<8.4} {:<11.4} {:<8.4}",
            v[0], v[1], v[2], v[3], v[4], v[5]
        )?;
    }
    writeln!(
        out,
        "  predicted: {:.1}/{} located and held, planned end state {:.0} %, 99 % error {}",
        r.predicted_successes,
        r.trials,
        r.predicted_planned_probability * 100.0,
        predicted_error_words(r.predicted_error_p99_mm)
    )?;
    for (why, n) in &r.failures {
        writeln!(out, "  failed {n}x: {why}")?;
    }
    writeln!(out)
}

/// Writes `trials.csv` and `summary.json` into `dir`.
pub fn write_outputs(dir: &Path, results: &[CaseResult], rows: &[TrialRow]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "case,trial,seed,held,located,before_x_mm,before_y_mm,before_z_mm,before_rx_mrad,before_ry_mrad,before_rz_mrad,after_x_mm,after_y_mm,after_z_mm,after_rx_mrad,after_ry_mrad,after_rz_mrad,final_error_mm,steps,compute_s,reason\n",
    );
    for r in rows {
        let e = |p: &PoseError6| {
            format!(
                "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                p.x_mm,
                p.y_mm,
                p.z_mm,
                p.rx_rad * 1e3,
                p.ry_rad * 1e3,
                p.rz_rad * 1e3
            )
        };
        csv += &format!(
            "{},{},{},{},{},{},{},{:.6},{},{:.4},\"{}\"\n",
            r.case,
            r.trial,
            r.seed,
            r.held,
            r.located,
            e(&r.before),
            e(&r.after),
            r.final_error_mm,
            r.steps,
            r.compute_s,
            r.reason.clone().unwrap_or_default().replace('"', "'")
        );
    }
    std::fs::write(dir.join("trials.csv"), csv)?;
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&serde_json::json!({ "cases": results }))?)?;
    Ok(())
}

#[cfg(test)]
mod property_tests {
    //! `campaign.toml` hand-edited: one setting replaced by a hostile value.
    //! The property: the load fails naming the file, or every spread,
    //! lever and tolerance it returns is a finite, non-negative number.
    use super::CampaignFile;
    use proptest::prelude::*;

    const HOSTILE: &[&str] = &["nan", "inf", "-inf", "1e308", "-1", "0", "-0.0", "\"\"", "[]", "{}", "true"];

    fn cases(n: u32) -> ProptestConfig {
        let (cases, seed) = rfa_shared::stats::property_test_budget(n);
        let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
        ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
    }

    proptest! {
        #![proptest_config(cases(128))]

        #[test]
        fn a_hand_edited_campaign_loads_runnable_values_or_is_refused_naming_the_file(
            pick in any::<prop::sample::Index>(),
            value in prop::sample::select(HOSTILE),
            inline in any::<prop::sample::Index>(),
        ) {
            let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config/campaign.toml");
            let text = std::fs::read_to_string(&shipped).unwrap();
            let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
            let settings: Vec<usize> =
                (0..lines.len()).filter(|&i| lines[i].contains(" = ") && !lines[i].trim_start().starts_with('#')).collect();
            let at = settings[pick.index(settings.len())];
            // A top-level setting, or one value of an inline table (before_std).
            let line = lines[at].clone();
            let fields: Vec<(usize, &str)> = line.match_indices(" = ").collect();
            let (start, _) = fields[inline.index(fields.len())];
            let end = line[start + 3..].find([',', '}']).map_or(line.len(), |e| start + 3 + e);
            lines[at] = format!("{} = {value}{}", &line[..start], &line[end..]);
            let dir = std::env::temp_dir().join(format!("rfa-campaign-prop-{}-{}", std::process::id(), at));
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join("campaign.toml"), lines.join("\n")).unwrap();
            let loaded = CampaignFile::load(&dir);
            let _ = std::fs::remove_dir_all(&dir);
            match loaded {
                Err(e) => prop_assert!(format!("{e:#}").contains("campaign.toml"), "{e:#}"),
                Ok(f) => {
                    prop_assert!(f.paper_rotation_lever_mm.is_finite() && f.paper_rotation_lever_mm > 0.0);
                    prop_assert!(f.located_within_mm.is_finite() && f.located_within_mm > 0.0);
                    for c in &f.cases {
                        let e = c.before_std;
                        for v in [e.x_mm, e.y_mm, e.z_mm, e.rx_mrad, e.ry_mrad, e.rz_mrad] {
                            prop_assert!(v.is_finite() && v >= 0.0, "case {}: a spread of {}", c.case, v);
                        }
                    }
                }
            }
        }
    }
}

/// A predicted 99 % error for a table: "0.0859 mm", or, where the model
/// found no balance for the planned contacts (or there was no grasp) and
/// the value is [`GraspPrediction::UNKNOWN_ERROR_MM`], words saying so
/// instead of that number.
pub fn predicted_error_words(mm: f64) -> String {
    match known_error_mm(mm) {
        Some(mm) => format!("{mm:.4} mm"),
        None => "unknown (no grasp, or the model finds no balance for its planned contacts)".to_string(),
    }
}

/// A predicted error (mm), unless it is the placeholder of one the model
/// could not give ([`GraspPrediction::UNKNOWN_ERROR_MM`], as
/// [`GraspPrediction::is_unbalanced`] reads it) or not finite.
pub fn known_error_mm(mm: f64) -> Option<f64> {
    (mm < GraspPrediction::UNKNOWN_ERROR_MM).then_some(mm).filter(|mm| mm.is_finite())
}

/// Trials' failure reasons grouped by kind (the text with its numbers
/// taken out), each kind once with its count and every number shown as
/// the range the group spans ("the part ended 0.31 to 0.52 mm from the
/// solution"), in order of first appearance.
fn failure_kinds(reasons: impl Iterator<Item = String>) -> Vec<(String, u64)> {
    // (kind with '#' for each number, count, each number's least and largest)
    let mut kinds: Vec<(String, u64, Vec<(f64, f64, String, String)>)> = Vec::new();
    for reason in reasons {
        let (mut kind, mut numbers, mut number) = (String::new(), Vec::new(), String::new());
        let close = |number: &mut String, numbers: &mut Vec<String>| {
            if !number.is_empty() {
                numbers.push(std::mem::take(number));
            }
        };
        let chars: Vec<char> = reason.chars().collect();
        for (i, &c) in chars.iter().enumerate() {
            let next_is_digit = chars.get(i + 1).is_some_and(|d| d.is_ascii_digit());
            let starts_negative = c == '-' && number.is_empty() && next_is_digit && (i == 0 || chars[i - 1] == ' ');
            if c.is_ascii_digit() || starts_negative || (c == '.' && !number.is_empty() && next_is_digit) {
                if number.is_empty() {
                    kind.push('#');
                }
                number.push(c);
            } else {
                close(&mut number, &mut numbers);
                kind.push(c);
            }
        }
        close(&mut number, &mut numbers);
        let values: Vec<(f64, String)> = numbers.into_iter().map(|t| (t.parse().unwrap_or(f64::NAN), t)).collect();
        match kinds.iter_mut().find(|(k, _, slots)| *k == kind && slots.len() == values.len()) {
            Some((_, count, slots)) => {
                *count += 1;
                for (slot, (v, t)) in slots.iter_mut().zip(values) {
                    if v < slot.0 {
                        (slot.0, slot.2) = (v, t.clone());
                    }
                    if v > slot.1 {
                        (slot.1, slot.3) = (v, t);
                    }
                }
            }
            None => {
                let slots = values.into_iter().map(|(v, t)| (v, v, t.clone(), t)).collect();
                kinds.push((kind, 1, slots));
            }
        }
    }
    kinds
        .into_iter()
        .map(|(kind, count, slots)| {
            let mut slots = slots.into_iter();
            let mut text = String::new();
            for c in kind.chars() {
                match (c, if c == '#' { slots.next() } else { None }) {
                    ('#', Some((lo, hi, lo_text, hi_text))) if lo < hi => {
                        text.push_str(&format!("{lo_text} to {hi_text}"))
                    }
                    ('#', Some((_, _, lo_text, _))) => text.push_str(&lo_text),
                    (c, _) => text.push(c),
                }
            }
            (text, count)
        })
        .collect()
}

#[cfg(test)]
mod failure_tests {
    use super::failure_kinds;

    #[test]
    fn failures_of_one_kind_are_counted_once_with_the_range_of_their_numbers() {
        let reasons = [
            "held, but not located: the part ended 0.52 mm from the solution (located_within_mm = 0.25)",
            "finger 2 reached its travel limit (16.000 mm) without being stopped by the part",
            "held, but not located: the part ended 0.31 mm from the solution (located_within_mm = 0.25)",
            "held, but not located: the part ended 0.40 mm from the solution (located_within_mm = 0.25)",
        ];
        let kinds = failure_kinds(reasons.iter().map(|r| r.to_string()));
        assert_eq!(
            kinds,
            vec![
                (
                    "held, but not located: the part ended 0.31 to 0.52 mm from the solution (located_within_mm = 0.25)"
                        .to_string(),
                    3
                ),
                ("finger 2 reached its travel limit (16.000 mm) without being stopped by the part".to_string(), 1),
            ]
        );
        // A negative number, and "+x" with no number, keep their signs.
        let kinds =
            failure_kinds(["not held: a small force along +x moves the part -0.0045 mm".to_string()].into_iter());
        assert_eq!(kinds[0].0, "not held: a small force along +x moves the part -0.0045 mm");
    }
}
