//! The job sequence, as an explicit state machine over the cell's services.
//!
//! States, published on every transition: `checking-services` →
//! `fetching-part` → `solving` → (`grasping` → `measuring`)ᴺ → `done`, or
//! `failed` with the reason.

use crate::report::{max_vertex_error_mm, summarize, RunContext};
use rfa_shared::config::{ConfigDir, JobConfig};
use rfa_shared::ids::ServiceName;
use rfa_shared::ids::RobotId;
use rfa_shared::msg::{ExecuteOutcome, ExecuteRequest, GraspStatus, MoveOutcome, MoveRequest, RunSummary, SolveReply, SolveRequest, TrialResult};
use rfa_shared::part::PartModel;
use rfa_shared::pose::{PoseError6, planar};
use std::future::Future;
use std::time::Instant;

/// The cell's services as the sequencer sees them.
pub trait CellPort: Sync {
    fn wait_for(&self, services: &[ServiceName]) -> impl Future<Output = Result<(), String>> + Send;
    fn part(&self, job: &JobConfig) -> impl Future<Output = Result<PartModel, String>> + Send;
    fn solve(&self, req: &SolveRequest) -> impl Future<Output = Result<SolveReply, String>> + Send;
    fn execute(&self, robot: &RobotId, req: &ExecuteRequest) -> impl Future<Output = Result<ExecuteOutcome, String>> + Send;
    fn move_tool(&self, robot: &RobotId, req: &MoveRequest) -> impl Future<Output = Result<MoveOutcome, String>> + Send;
    fn release(&self, robot: &RobotId) -> impl Future<Output = Result<(), String>> + Send;
    fn status(&self, job: &JobConfig, state: &str, trial: Option<u64>, detail: &str) -> impl Future<Output = ()> + Send {
        self.status_with_grasp(job, state, trial, detail, None)
    }
    fn status_with_grasp(&self, job: &JobConfig, state: &str, trial: Option<u64>, detail: &str, grasp_rank: Option<usize>) -> impl Future<Output = ()> + Send;
    fn result(&self, result: &TrialResult) -> impl Future<Output = ()> + Send;
}

/// Overrides of a job's settings for one run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub trials: Option<u64>,
    pub seed: Option<u64>,
}

/// Per-trial seed: distinct, reproducible streams for every (seed, trial).
pub fn trial_seed(seed: u64, trial: u64) -> u64 {
    // SplitMix64 of the pair.
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ trial.wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs `job` to the end.
///
/// Errors: a service missing, the part unknown, no grasp, or a request
/// failing; each message says which.
pub async fn run_job<P: CellPort>(port: &P, config: &ConfigDir, job: &JobConfig, opts: &RunOptions) -> Result<RunSummary, String> {
    let started = Instant::now();
    let fail = |e: String| e;
    port.status(job, "checking-services", None, "waiting for geometry, grasp-solver, cell-sim").await;
    if let Err(e) = port.wait_for(&[ServiceName::Geometry, ServiceName::GraspSolver, ServiceName::CellSim]).await {
        port.status(job, "failed", None, &e).await;
        return Err(fail(e));
    }
    port.status(job, "fetching-part", None, job.part.as_str()).await;
    let part = match port.part(job).await {
        Ok(p) => p,
        Err(e) => {
            port.status(job, "failed", None, &e).await;
            return Err(e);
        }
    };
    port.status(job, "solving", None, &format!("{} v{}", part.id, part.version)).await;
    let mut sreq = SolveRequest::new(part.id.clone());
    sreq.mode = job.mode;
    sreq.finger_radius_mm = config.cell.gripper.finger_radius_mm;
    sreq.spacing_mm = job.solver.spacing_mm;
    sreq.criterion = job.solver.criterion;
    sreq.min_perimeter_fraction = job.solver.min_perimeter_fraction;
    sreq.max_results = job.solver.rank.max(sreq.max_results);
    let solved = match port.solve(&sreq).await {
        Ok(s) => s,
        Err(e) => {
            port.status(job, "failed", None, &e).await;
            return Err(e);
        }
    };
    let Some(grasp) = solved.grasps.iter().find(|g| g.rank == job.solver.rank).cloned() else {
        let e = format!("job {}: solver returned {} grasps, none of rank {} (lower solver.rank)", job.id, solved.grasps.len(), job.solver.rank);
        port.status(job, "failed", None, &e).await;
        return Err(e);
    };
    port.status_with_grasp(job, "grasp-chosen", None, &format!("rank {} of {}, perimeter {:.1} mm", grasp.rank, solved.grasps.len(), grasp.perimeter_mm), Some(grasp.rank)).await;
    let nominal = grasp.gripper_in_part.inverse();
    let station = planar(job.station.x_mm, job.station.y_mm, job.station.rz_rad)
        * nalgebra::Translation3::new(0.0, 0.0, job.station.z_mm);
    let trials = opts.trials.unwrap_or(job.trials);
    let seed = opts.seed.unwrap_or(job.seed);
    let mut results = Vec::new();
    let mut simulated = 0.0;
    for trial in 0..trials {
        port.status(job, "grasping", Some(trial), &format!("robot {}", job.robot)).await;
        let req = ExecuteRequest {
            job: job.id.clone(),
            trial,
            seed: trial_seed(seed, trial),
            part: part.clone(),
            part_pose_world: station,
            grasp: grasp.clone(),
        };
        let out = match port.execute(&job.robot, &req).await {
            Ok(o) => o,
            Err(e) => {
                port.status(job, "failed", Some(trial), &e).await;
                return Err(e);
            }
        };
        simulated += out.simulated_time_s;
        port.status(job, "measuring", Some(trial), "").await;
        let (held, reason) = match &out.status {
            GraspStatus::Held => (true, None),
            GraspStatus::Failed { reason } => (false, Some(reason.clone())),
        };
        let final_error_mm = max_vertex_error_mm(&part, &nominal, &out.part_in_gripper_final);
        let result = TrialResult {
            job: job.id.clone(),
            trial,
            robot: job.robot.clone(),
            part: part.id.clone(),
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
        };
        // Ungrasp: the next trial starts from a fresh placement.
        if held {
            port.status(job, "releasing", Some(trial), "").await;
            if let Err(e) = port.release(&job.robot).await {
                port.status(job, "failed", Some(trial), &e).await;
                return Err(e);
            }
        }
        port.result(&result).await;
        results.push(result);
    }
    let ctx = RunContext {
        tolerance_mm: job.tolerance_mm,
        grasp_perimeter_mm: grasp.perimeter_mm,
        compute_time_s: started.elapsed().as_secs_f64(),
        simulated_motion_s: simulated,
    };
    let summary = summarize(&results, &ctx, job.id.clone(), part.id.clone(), job.mode);
    port.status(job, "done", None, &format!("{}/{} within {} mm", summary.successes, summary.trials, job.tolerance_mm)).await;
    Ok(summary)
}
