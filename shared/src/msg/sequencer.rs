//! Messages of the sequencer (`sequencer/...`): the cell's description, job states, trial results and run summaries.

use super::grasp::{GraspMode, StdMm, StdMrad};
use super::robot::ContactReport;
use crate::ids::{JobId, PartId, RobotId, ServiceName};
use crate::pose::{self, PoseError6};
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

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
    /// The client's own name for this request, the same on every delivery
    /// of it (any string, unique per request: `rfa job` takes its host,
    /// process and start time). A request the sequencer runs already,
    /// delivered again (a query can arrive twice: a client's quick retry of
    /// one that seemed unanswered, a router that went away and came back),
    /// waits for that run and then answers as its resume would, instead of
    /// being refused as another job. `null`: no such check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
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
