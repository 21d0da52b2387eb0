//! Jobs as explicit state machines over the cell's services.
//!
//! Grasp trials (the seed's experiment): `checking-services` →
//! `fetching-part` → `solving` → `grasp-chosen` → per trial `grasping` →
//! `measuring` → `releasing` → `done`.
//!
//! Assembly: `checking-services` → `fetching-part` (both) → `solving` (both,
//! cached per part version) → per trial `grasping` (both robots at once) →
//! `estimating` → `presenting` (robot A, then robot B: one robot at a time in
//! the joining zone) → `verifying` → `joining` → `releasing`; a failed grasp
//! or an over-tolerance assembly leads to `regrasping` the part at fault, up
//! to the retry limit, else the trial is `rejected`. `failed` ends a job with
//! its reason; `stopped` when asked to stop between steps.
//!
//! Every trial's result is journaled (flushed to disk) before it is published.

use crate::journal::{Header, Journal, JournalError, Line, PartStamp};
pub use crate::port::{CellPort, PortError};
use crate::report::{max_vertex_error_mm, predicted_beside, summarize, RunContext};
use nalgebra::{Isometry2, Isometry3, Point2, Point3, Vector2};
use rfa_shared::config::{AssemblyConfig, ConfigDir, JobConfig, JobKind, JobSolver, PoseErrorStd};
use rfa_shared::diagnosis::{alternatives, explain, summarize_checks, verdict, Solved, Verdict};
use rfa_shared::ids::{JobId, PartId, RobotId, ServiceName};
use rfa_shared::msg::{
    AssemblyStats, AssemblyTrialResult, ExecuteOutcome, ExecuteRequest, Grasp, GraspStatus, JobState, MeanMax,
    MoveRequest, RunSummary, TrialResult,
};
use rfa_shared::part::PartModel;
use rfa_shared::pose::{from_planar, PoseError6};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Overrides of a job's settings for one run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub trials: Option<u64>,
    pub seed: Option<u64>,
    /// Continue the journal at `journal` instead of starting anew.
    pub resume: bool,
    /// Where the journal goes (default: none).
    pub journal: Option<PathBuf>,
    /// Run even when the chosen grasp is predicted not to locate the part
    /// within the job's tolerance.
    pub force: bool,
}

/// Per-trial seed: distinct, reproducible streams for every (seed, trial).
pub fn trial_seed(seed: u64, trial: u64) -> u64 {
    rfa_shared::stats::mix_seed(seed, trial)
}

/// Estimates the part's pose in the gripper from the finger centres the
/// gripper's encoders read at lock and the planned centres in the part
/// frame (least-squares rigid fit, 2-D Kabsch). With the fingers wedged in
/// the part's corners this is the part's pose: deterministic positioning
/// turned into a measurement.
pub fn estimate_part_in_gripper(
    planned_in_part: &[Point2<f64>],
    measured_in_gripper: &[Point2<f64>],
) -> Option<Isometry3<f64>> {
    let n = planned_in_part.len();
    if n < 2 || measured_in_gripper.len() != n {
        return None;
    }
    let cp = planned_in_part.iter().map(|p| p.coords).sum::<Vector2<f64>>() / n as f64;
    let cm = measured_in_gripper.iter().map(|p| p.coords).sum::<Vector2<f64>>() / n as f64;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, m) in planned_in_part.iter().zip(measured_in_gripper) {
        let (a, b) = (p.coords - cp, m.coords - cm);
        dot += a.dot(&b);
        cross += a.x * b.y - a.y * b.x;
    }
    let angle = cross.atan2(dot);
    let rot = nalgebra::Rotation2::new(angle);
    let t = cm - rot * cp;
    Some(from_planar(&Isometry2::new(t, angle)))
}

/// What one side of a job (a robot and its part) needs to grasp.
struct Side<'a> {
    robot: &'a RobotId,
    part: PartModel,
    grasp: Grasp,
    station: Isometry3<f64>,
    placement_error: Option<PoseErrorStd>,
}

impl Side<'_> {
    fn planned_centres(&self) -> Vec<Point2<f64>> {
        self.grasp.fingers.iter().map(|f| f.centre_mm).collect()
    }
    fn nominal_in_gripper(&self) -> Isometry3<f64> {
        self.grasp.gripper_in_part.inverse()
    }
}

/// What a job grasps on one side: the part, by which robot, from a
/// station with which placement error, with which solver settings.
struct Target<'a> {
    part: &'a PartId,
    robot: &'a RobotId,
    placement_error: Option<&'a PoseErrorStd>,
    solver: &'a JobSolver,
}

/// Fetches the part, solves its grasps with the cell's error sources and
/// chooses the job's rank. Unless `opts.force`, a grasp whose predicted
/// 99 % outline error exceeds the job's tolerance ends the job here, before
/// any robot moves, with the diagnosis and the changes that were checked
/// by solving them.
async fn fetch_and_solve<P: CellPort>(
    port: &P,
    config: &ConfigDir,
    job: &JobConfig,
    target: Target<'_>,
    opts: &RunOptions,
) -> Result<(PartModel, Grasp), JobError> {
    let Target { part, robot, placement_error, solver } = target;
    port.status(job, JobState::FetchingPart, None, part.as_str()).await;
    let mut model = port.part(part).await?;
    port.status(job, JobState::Solving, None, &format!("{} v{}", model.id, model.version)).await;
    let mut sreq = config.cell.gripper.solve_request(model.id.clone());
    sreq.mode = job.mode;
    sreq.ranking = solver.ranking;
    sreq.spacing_mm = solver.spacing_mm;
    sreq.criterion = solver.criterion;
    sreq.min_perimeter_fraction = solver.min_perimeter_fraction;
    sreq.algorithm = solver.algorithm;
    sreq.min_convergent_region_mm = solver.min_convergent_region_mm;
    sreq.max_results = solver.rank.max(sreq.max_results);
    sreq.order = solver.order;
    sreq.errors = config.cell.error_sources(robot, placement_error);
    // The solver reads the part from geometry itself: an edit landing
    // between the two reads would pair a grasp of one version with the
    // model of another. The job runs on one version, the one it solved.
    let mut solved = port.solve(&sreq).await?;
    for _ in 0..3 {
        if solved.part_version == model.version {
            break;
        }
        port.status(
            job,
            JobState::Solving,
            None,
            &format!(
                "{} changed while it was solved (v{} → v{}): solving again",
                model.id, model.version, solved.part_version
            ),
        )
        .await;
        model = port.part(part).await?;
        solved = port.solve(&sreq).await?;
    }
    if solved.part_version != model.version {
        return Err(JobError::PartKeepsChanging {
            job: job.id.clone(),
            part: model.id.clone(),
            fetched: model.version,
            solved: solved.part_version,
        });
    }
    let Some(grasp) = solved.grasps.iter().find(|g| g.rank == solver.rank).cloned() else {
        return Err(JobError::NoGraspOfRank {
            job: job.id.clone(),
            part: model.id.clone(),
            grasps: solved.grasps.len(),
            rank: solver.rank,
        });
    };
    port.status_with_grasp(
        job,
        JobState::GraspChosen,
        None,
        &format!(
            "{}: rank {} of {}, perimeter {:.1} mm",
            model.id,
            grasp.rank,
            solved.grasps.len(),
            grasp.perimeter_mm
        ),
        Some(grasp.rank),
    )
    .await;
    if let Verdict::DoesNotLocate { .. } = verdict(&grasp, job.tolerance_mm) {
        let why = explain(&model, &grasp, &sreq, job.tolerance_mm);
        if opts.force {
            port.status(job, JobState::GraspChosen, None, &format!("run anyway (--force): {why}")).await;
        } else {
            port.status(job, JobState::CheckingAlternatives, None, &why).await;
            let mut checked = Vec::new();
            for alt in alternatives(&model, &sreq, Some(&grasp)) {
                let result = match port.solve(&alt.request).await {
                    Ok(reply) => Solved::best_of(&reply.grasps),
                    Err(e) => Solved::Failed(e),
                };
                checked.push((alt, result));
            }
            return Err(JobError::CannotLocate {
                job: job.id.clone(),
                part: model.id.clone(),
                tolerance_mm: job.tolerance_mm,
                why,
                checked: summarize_checks(&checked, job.tolerance_mm),
            });
        }
    }
    Ok((model, grasp))
}

/// Why a job ended without its summary.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// `stop` was set (the sequencer shutting down): the job stopped between
    /// trials, every finished trial journaled.
    #[error("stopped before trial {before_trial}; continue with --resume")]
    Stopped { before_trial: u64 },
    /// A request to a service failed (a service missing, hung, or refusing).
    #[error(transparent)]
    Port(#[from] PortError),
    /// The part changed between its fetch and its solve, three times running.
    #[error("job {job}: part {part} keeps changing (version {fetched} fetched, {solved} solved); run the job once its files are saved")]
    PartKeepsChanging { job: JobId, part: PartId, fetched: u64, solved: u64 },
    /// The solver returned no grasp of the rank the job asks for.
    #[error("job {job}: solver returned {grasps} grasps for {part}, none of rank {rank} (lower solver.rank)")]
    NoGraspOfRank { job: JobId, part: PartId, grasps: usize, rank: usize },
    /// The chosen grasp is predicted not to locate the part within the
    /// job's tolerance (`why`), and the alternatives solved (`checked`);
    /// `--force` runs anyway. Said before any trial.
    #[error("job {job}: the cell cannot locate {part} within {tolerance_mm} mm, so no trial was run: {why}. {checked}. Change the setting that locates it, or run anyway with --force")]
    CannotLocate { job: JobId, part: PartId, tolerance_mm: f64, why: String, checked: String },
    /// A robot reported no finger positions, so its part's pose in the
    /// gripper cannot be estimated (assembly with compensation).
    #[error("robot {robot} reported no finger positions; cannot estimate its part")]
    NoFingerPositions { robot: RobotId },
    /// The job's assembly does not fit its parts (a join off the material
    /// of either, no `[assembly]`): the message names the setting.
    #[error("{0}")]
    Assembly(String),
    /// The results journal cannot be opened, read or written (a full disk,
    /// a read-only mount, another job's journal given to `--resume`).
    #[error(transparent)]
    Journal(#[from] JournalError),
}

/// Runs `job` to the end (or until `stop` is set between steps).
///
/// Errors: [`JobError::Stopped`] when `stop` was set,
/// [`JobError::Journal`] when the journal cannot be opened or written,
/// [`JobError::Port`] when a request to a service fails, else the variant
/// saying why the job's parts cannot be run.
pub async fn run_job<P: CellPort>(
    port: &P,
    config: &ConfigDir,
    job: &JobConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunSummary, JobError> {
    let started = Instant::now();
    port.status(job, JobState::CheckingServices, None, "waiting for geometry, grasp-solver, cell-sim").await;
    if let Err(e) = port.wait_for(&[ServiceName::Geometry, ServiceName::GraspSolver, ServiceName::CellSim]).await {
        port.status(job, JobState::Failed, None, &e.to_string()).await;
        return Err(e.into());
    }
    // A run that was interrupted (the sequencer killed mid-trial) may have
    // left parts in the grippers: start from empty grippers.
    let mut robots = vec![&job.robot];
    robots.extend(job.assembly.as_ref().map(|a| &a.robot));
    for robot in robots {
        if let Err(e) = port.release(robot).await {
            port.status(job, JobState::Failed, None, &e.to_string()).await;
            return Err(e.into());
        }
    }
    let result = match job.kind {
        JobKind::GraspTrials => run_grasp_trials(port, config, job, opts, stop, started).await,
        JobKind::Assembly => run_assembly(port, config, job, opts, stop, started).await,
    };
    match &result {
        Ok(s) => {
            port.status(
                job,
                JobState::Done,
                None,
                &format!("{}/{} within {} mm", s.successes, s.trials, job.tolerance_mm),
            )
            .await
        }
        Err(e @ JobError::Stopped { .. }) => port.status(job, JobState::Stopped, None, &e.to_string()).await,
        Err(e) => port.status(job, JobState::Failed, None, &e.to_string()).await,
    }
    result
}

/// Opens the journal if one is configured; returns it and the records of
/// trials already done.
fn open_journal(
    job: &JobConfig,
    opts: &RunOptions,
    parts: &[&PartModel],
) -> Result<(Option<Journal>, u64, u64, Vec<Line>), JournalError> {
    let seed = opts.seed.unwrap_or(job.seed);
    let trials = opts.trials.unwrap_or(job.trials);
    let Some(path) = &opts.journal else { return Ok((None, seed, trials, Vec::new())) };
    let parts = parts.iter().map(|m| PartStamp::of(m)).collect();
    let opened = Journal::open(path, Header { job: job.id.clone(), seed, trials, parts }, opts.resume)?;
    // A resumed run keeps the journal's seed (so trials stay reproducible)
    // and trial count unless overridden.
    let seed = if opts.resume { opts.seed.unwrap_or(opened.header.seed) } else { seed };
    let trials = if opts.resume { opts.trials.unwrap_or(opened.header.trials) } else { trials };
    Ok((Some(opened.journal), seed, trials, opened.records))
}

async fn record<P: CellPort>(port: &P, journal: &mut Option<Journal>, line: Line) -> Result<(), JournalError> {
    if let Some(j) = journal {
        j.append(&line)?;
    }
    port.result(&line).await;
    Ok(())
}

fn grasp_result(job: &JobConfig, trial: u64, side: &Side<'_>, out: &ExecuteOutcome) -> TrialResult {
    let nominal = side.nominal_in_gripper();
    let (held, reason) = match &out.status {
        GraspStatus::Held => (true, None),
        GraspStatus::Failed { reason } => (false, Some(reason.clone())),
    };
    let final_error_mm = max_vertex_error_mm(&side.part, &nominal, &out.part_in_gripper_final);
    TrialResult {
        job: job.id.clone(),
        trial,
        robot: side.robot.clone(),
        part: side.part.id.clone(),
        mode: job.mode,
        held,
        reason,
        before: PoseError6::between(&nominal, &out.part_in_gripper_before),
        after: PoseError6::between(&nominal, &out.part_in_gripper_final),
        final_error_mm,
        within_tolerance: held && final_error_mm <= job.tolerance_mm,
        part_in_gripper_final: out.part_in_gripper_final,
        contacts: out.contacts.clone(),
        simulated_time_s: out.simulated_time_s,
        compute_time_s: out.compute_time_s,
    }
}

async fn grasp<P: CellPort>(
    port: &P,
    job: &JobConfig,
    trial: u64,
    attempt: u32,
    seed: u64,
    side: &Side<'_>,
) -> Result<ExecuteOutcome, PortError> {
    port.status(
        job,
        if attempt == 0 { JobState::Grasping } else { JobState::Regrasping },
        Some(trial),
        &format!("robot {} takes {}", side.robot, side.part.id),
    )
    .await;
    let req = ExecuteRequest {
        job: job.id.clone(),
        trial,
        // Each attempt is a fresh placement at the station.
        seed: trial_seed(seed ^ u64::from(attempt).wrapping_mul(0x5851_F42D_4C95_7F2D), trial),
        part: side.part.clone(),
        part_pose_world: side.station,
        grasp: side.grasp.clone(),
        placement_error: side.placement_error,
    };
    port.execute(side.robot, &req).await
}

async fn run_grasp_trials<P: CellPort>(
    port: &P,
    config: &ConfigDir,
    job: &JobConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
    started: Instant,
) -> Result<RunSummary, JobError> {
    let target = Target {
        part: &job.part,
        robot: &job.robot,
        placement_error: job.placement_error.as_ref(),
        solver: &job.solver,
    };
    let (part, chosen) = fetch_and_solve(port, config, job, target, opts).await?;
    let side = Side {
        robot: &job.robot,
        part,
        grasp: chosen,
        station: job.station.pose(),
        placement_error: job.placement_error,
    };
    let (mut journal, seed, trials, done) = open_journal(job, opts, &[&side.part])?;
    let mut results: Vec<TrialResult> =
        done.into_iter().filter_map(|l| if let Line::Grasp(r) = l { Some(r) } else { None }).collect();
    let mut simulated: f64 = results.iter().map(|r| r.simulated_time_s).sum();
    for trial in 0..trials {
        if results.iter().any(|r| r.trial == trial) {
            continue;
        }
        if stop.load(Ordering::SeqCst) {
            return Err(JobError::Stopped { before_trial: trial });
        }
        let out = grasp(port, job, trial, 0, seed, &side).await?;
        simulated += out.simulated_time_s;
        port.status(job, JobState::Measuring, Some(trial), "").await;
        let result = grasp_result(job, trial, &side, &out);
        // Ungrasp: the next trial starts from a fresh placement.
        if result.held {
            port.status(job, JobState::Releasing, Some(trial), "").await;
            port.release(side.robot).await?;
        }
        record(port, &mut journal, Line::Grasp(result.clone())).await?;
        results.push(result);
    }
    results.sort_by_key(|r| r.trial);
    let ctx = RunContext {
        tolerance_mm: job.tolerance_mm,
        grasp_perimeter_mm: side.grasp.perimeter_mm,
        compute_time_s: started.elapsed().as_secs_f64(),
        simulated_motion_s: simulated,
    };
    let mut summary = summarize(&results, &ctx, job.id.clone(), side.part.id.clone(), job.mode);
    summary.predicted.extend(predicted_beside(&side.grasp, &results, &side.part.id, side.robot, job.tolerance_mm));
    Ok(summary)
}

/// Largest displacement of part B's outline vertices between where it is
/// (`actual_b_in_a`) and where it should be (`nominal_b_in_a`), in A's frame.
fn assembly_error_mm(part_b: &PartModel, nominal_b_in_a: &Isometry3<f64>, actual_b_in_a: &Isometry3<f64>) -> f64 {
    max_vertex_error_mm(part_b, nominal_b_in_a, actual_b_in_a)
}

/// Checks that every join point lies on the material of both parts once mated.
fn check_joins(job: &JobConfig, asm: &AssemblyConfig, a: &PartModel, b: &PartModel) -> Result<(), String> {
    let b_in_a = asm.b_in_a.pose();
    let on_material = |part: &PartModel, p: &Point2<f64>| {
        part.loops.iter().enumerate().all(|(i, l)| rfa_shared::part::point_in_loop(p, l) == (i == 0))
    };
    for (k, j) in asm.joins.iter().enumerate() {
        let pa = Point2::new(j.at_mm[0], j.at_mm[1]);
        let pb3 = b_in_a.inverse() * Point3::new(pa.x, pa.y, 0.0);
        let pb = Point2::new(pb3.x, pb3.y);
        if !on_material(a, &pa) || !on_material(b, &pb) {
            return Err(format!(
                "job {}: assembly.joins[{k}] ({}) at ({:.1}, {:.1}) mm in part A's frame is not on the material of both {} and {} (move it, or change assembly.b_in_a)",
                job.id, j.kind, pa.x, pa.y, a.id, b.id
            ));
        }
    }
    Ok(())
}

async fn run_assembly<P: CellPort>(
    port: &P,
    config: &ConfigDir,
    job: &JobConfig,
    opts: &RunOptions,
    stop: &AtomicBool,
    started: Instant,
) -> Result<RunSummary, JobError> {
    let asm = job.assembly.as_ref().ok_or_else(|| JobError::Assembly("assembly job without [assembly]".into()))?;
    let target_a = Target {
        part: &job.part,
        robot: &job.robot,
        placement_error: job.placement_error.as_ref(),
        solver: &job.solver,
    };
    let (part_a, grasp_a) = fetch_and_solve(port, config, job, target_a, opts).await?;
    let target_b = Target {
        part: &asm.part,
        robot: &asm.robot,
        placement_error: asm.placement_error.as_ref(),
        solver: &asm.solver,
    };
    let (part_b, grasp_b) = fetch_and_solve(port, config, job, target_b, opts).await?;
    check_joins(job, asm, &part_a, &part_b).map_err(JobError::Assembly)?;
    let a = Side {
        robot: &job.robot,
        part: part_a,
        grasp: grasp_a,
        station: job.station.pose(),
        placement_error: job.placement_error,
    };
    let b = Side {
        robot: &asm.robot,
        part: part_b,
        grasp: grasp_b,
        station: asm.station.pose(),
        placement_error: asm.placement_error,
    };
    let joining = asm.joining_pose.pose();
    let b_in_a = asm.b_in_a.pose();
    let (mut journal, seed, trials, done) = open_journal(job, opts, &[&a.part, &b.part])?;
    let mut records: Vec<AssemblyTrialResult> =
        done.into_iter().filter_map(|l| if let Line::Assembly(r) = l { Some(r) } else { None }).collect();
    for trial in 0..trials {
        if records.iter().any(|r| r.trial == trial) {
            continue;
        }
        if stop.load(Ordering::SeqCst) {
            return Err(JobError::Stopped { before_trial: trial });
        }
        let t0 = Instant::now();
        let r = assembly_trial(port, job, asm, trial, seed, &a, &b, &joining, &b_in_a).await?;
        let r = AssemblyTrialResult { compute_time_s: t0.elapsed().as_secs_f64(), ..r };
        record(port, &mut journal, Line::Assembly(r.clone())).await?;
        records.push(r);
    }
    records.sort_by_key(|r| r.trial);
    // The foundation's summary over every grasp of the run, then the
    // assembly statistics.
    let grasps: Vec<TrialResult> = records.iter().flat_map(|r| r.grasps.iter().cloned()).collect();
    let simulated: f64 = records.iter().map(|r| r.simulated_motion_s).sum();
    let ctx = RunContext {
        tolerance_mm: job.tolerance_mm,
        grasp_perimeter_mm: a.grasp.perimeter_mm,
        compute_time_s: started.elapsed().as_secs_f64(),
        simulated_motion_s: simulated,
    };
    let mut summary = summarize(&grasps, &ctx, job.id.clone(), a.part.id.clone(), job.mode);
    let accepted: Vec<&AssemblyTrialResult> = records.iter().filter(|r| r.accepted).collect();
    let mean_max = |f: fn(&AssemblyTrialResult) -> f64| {
        let v: Vec<f64> = accepted.iter().map(|r| f(r)).collect();
        MeanMax { mean: rfa_shared::stats::mean(&v), max: v.iter().copied().fold(0.0, f64::max) }
    };
    summary.trials = records.len() as u64;
    summary.successes = accepted.len() as u64;
    summary.assembly = Some(AssemblyStats {
        assembly_error_mm: mean_max(|r| r.assembly_error_mm),
        uncompensated_error_mm: mean_max(|r| r.uncompensated_error_mm),
        compensate: asm.compensate,
        retries: records.iter().map(|r| u64::from(r.retries)).sum(),
        rejected: records.iter().filter(|r| !r.accepted).count() as u64,
        joins_per_assembly: asm.joins.len(),
    });
    for side in [&a, &b] {
        summary.predicted.extend(predicted_beside(&side.grasp, &grasps, &side.part.id, side.robot, job.tolerance_mm));
    }
    Ok(summary)
}

/// One assembly: both grasps, presenting, verifying, joining, releasing.
#[allow(clippy::too_many_arguments)]
async fn assembly_trial<P: CellPort>(
    port: &P,
    job: &JobConfig,
    asm: &AssemblyConfig,
    trial: u64,
    seed: u64,
    a: &Side<'_>,
    b: &Side<'_>,
    joining: &Isometry3<f64>,
    b_in_a: &Isometry3<f64>,
) -> Result<AssemblyTrialResult, JobError> {
    let mut grasps = Vec::new();
    let mut retries = 0u32;
    let mut simulated = 0.0;
    let mut attempt = [0u32, 0u32];
    // A grasp released by the assembly check is journaled there, as held
    // (the gripper did hold it), so the re-grasp loop must not list it again.
    let mut journaled = [false, false];
    let reject = |grasps: Vec<TrialResult>, retries, simulated, reason: String| AssemblyTrialResult {
        job: job.id.clone(),
        trial,
        accepted: false,
        reason: Some(reason),
        retries,
        assembly_error_mm: f64::NAN,
        uncompensated_error_mm: f64::NAN,
        grasps,
        compute_time_s: 0.0,
        simulated_motion_s: simulated,
    };
    // Both robots grasp at once.
    let (oa, ob) = tokio::join!(grasp(port, job, trial, 0, seed, a), grasp(port, job, trial, 0, seed ^ 0xB, b));
    let mut outs = [oa?, ob?];
    let sides = [a, b];
    loop {
        // Re-grasp whichever grasp failed.
        for k in 0..2 {
            while outs[k].status != GraspStatus::Held {
                if !std::mem::take(&mut journaled[k]) {
                    grasps.push(grasp_result(job, trial, sides[k], &outs[k]));
                    simulated += outs[k].simulated_time_s;
                }
                if retries >= job.retry.max_regrasps {
                    let _ = release_all(port, job, trial, &sides).await;
                    let reason =
                        format!("grasp of {} by {} failed {} times", sides[k].part.id, sides[k].robot, attempt[k] + 1);
                    port.status(job, JobState::Rejected, Some(trial), &reason).await;
                    return Ok(reject(grasps, retries, simulated, reason));
                }
                retries += 1;
                attempt[k] += 1;
                outs[k] = grasp(port, job, trial, attempt[k], seed ^ if k == 0 { 0 } else { 0xB }, sides[k]).await?;
            }
        }
        port.status(job, JobState::Estimating, Some(trial), "part poses from the fingers' lock positions").await;
        let estimate = |k: usize| -> Result<Isometry3<f64>, JobError> {
            if !asm.compensate {
                return Ok(sides[k].nominal_in_gripper());
            }
            estimate_part_in_gripper(&sides[k].planned_centres(), &outs[k].finger_centres_mm)
                .ok_or_else(|| JobError::NoFingerPositions { robot: sides[k].robot.clone() })
        };
        let (est_a, est_b) = (estimate(0)?, estimate(1)?);
        // One robot at a time in the joining zone: A presents, then B.
        port.status(job, JobState::Presenting, Some(trial), &format!("robot {} enters the joining zone", a.robot))
            .await;
        let move_a = port
            .move_tool(
                a.robot,
                &MoveRequest {
                    trial,
                    seed: trial_seed(seed ^ 0xA11, trial + 1000 * u64::from(retries)),
                    tool_target_world: joining * est_a.inverse(),
                },
            )
            .await?;
        let desired_b = joining * b_in_a;
        port.status(
            job,
            JobState::Presenting,
            Some(trial),
            &format!("robot {} brings {} to {}", b.robot, b.part.id, a.part.id),
        )
        .await;
        let move_b = port
            .move_tool(
                b.robot,
                &MoveRequest {
                    trial,
                    seed: trial_seed(seed ^ 0xB11, trial + 1000 * u64::from(retries)),
                    tool_target_world: desired_b * est_b.inverse(),
                },
            )
            .await?;
        simulated += move_a.simulated_time_s + move_b.simulated_time_s;
        let (Some(meas_a), Some(meas_b)) = (move_a.part_pose_world, move_b.part_pose_world) else {
            // A robot lost its part (its simulator restarted): grasp again.
            for (k, m) in [&move_a, &move_b].iter().enumerate() {
                if m.part_pose_world.is_none() {
                    outs[k].status = GraspStatus::Failed { reason: "part lost from the gripper".into() };
                }
            }
            continue;
        };
        port.status(job, JobState::Verifying, Some(trial), "").await;
        let error = assembly_error_mm(&b.part, b_in_a, &(meas_a.inverse() * meas_b));
        // Counterfactual: the same measurements had both robots assumed the
        // nominal grasp poses (equal move errors).
        let nom_a = joining * a.nominal_in_gripper().inverse() * est_a * joining.inverse() * meas_a;
        let nom_b = desired_b * b.nominal_in_gripper().inverse() * est_b * desired_b.inverse() * meas_b;
        let uncompensated = assembly_error_mm(&b.part, b_in_a, &(nom_a.inverse() * nom_b));
        if error > job.tolerance_mm {
            // The part at fault is the one farther from where it was sent.
            let off_a = max_vertex_error_mm(&a.part, joining, &meas_a);
            let off_b = max_vertex_error_mm(&b.part, &desired_b, &meas_b);
            let k = if off_a >= off_b { 0 } else { 1 };
            port.status(
                job,
                JobState::OverTolerance,
                Some(trial),
                &format!("assembly error {error:.4} mm > {} mm; {} at fault", job.tolerance_mm, sides[k].part.id),
            )
            .await;
            if retries >= job.retry.max_regrasps {
                let _ = release_all(port, job, trial, &sides).await;
                let reason =
                    format!("assembly error {error:.4} mm over {} mm after {retries} re-grasps", job.tolerance_mm);
                port.status(job, JobState::Rejected, Some(trial), &reason).await;
                for (k, o) in outs.iter().enumerate() {
                    grasps.push(grasp_result(job, trial, sides[k], o));
                }
                return Ok(reject(grasps, retries, simulated, reason));
            }
            port.release(sides[k].robot).await?;
            let mut released = grasp_result(job, trial, sides[k], &outs[k]);
            released.reason = Some(format!("released: assembly error {error:.4} mm over {} mm", job.tolerance_mm));
            grasps.push(released);
            journaled[k] = true;
            simulated += outs[k].simulated_time_s;
            outs[k].status = GraspStatus::Failed { reason: format!("assembly over tolerance ({error:.4} mm)") };
            continue;
        }
        let joins: Vec<String> =
            asm.joins.iter().map(|j| format!("{} at ({:.1}, {:.1})", j.kind, j.at_mm[0], j.at_mm[1])).collect();
        port.status(job, JobState::Joining, Some(trial), &joins.join(", ")).await;
        release_all(port, job, trial, &sides).await?;
        for (k, o) in outs.iter().enumerate() {
            grasps.push(grasp_result(job, trial, sides[k], o));
            simulated += o.simulated_time_s;
        }
        return Ok(AssemblyTrialResult {
            job: job.id.clone(),
            trial,
            accepted: true,
            reason: None,
            retries,
            assembly_error_mm: error,
            uncompensated_error_mm: uncompensated,
            grasps,
            compute_time_s: 0.0,
            simulated_motion_s: simulated,
        });
    }
}

async fn release_all<P: CellPort>(
    port: &P,
    job: &JobConfig,
    trial: u64,
    sides: &[&Side<'_>; 2],
) -> Result<(), PortError> {
    port.status(job, JobState::Releasing, Some(trial), "").await;
    let (ra, rb) = tokio::join!(port.release(sides[0].robot), port.release(sides[1].robot));
    ra.and(rb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_rigid_motion() {
        let planned = [Point2::new(10.0, 0.0), Point2::new(-5.0, 8.0), Point2::new(-5.0, -8.0)];
        let truth = Isometry2::new(Vector2::new(0.3, -0.2), 0.004);
        let measured: Vec<Point2<f64>> = planned.iter().map(|p| truth * p).collect();
        let est = estimate_part_in_gripper(&planned, &measured).unwrap();
        let e = PoseError6::between(&from_planar(&truth), &est);
        assert!(e.x_mm.abs() < 1e-12 && e.y_mm.abs() < 1e-12 && e.rz_rad.abs() < 1e-12);
    }
}
