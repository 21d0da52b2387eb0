//! Zenoh adapter of the sequencer: [`CellPort`] over the bus, and the
//! `sequencer/run` queryable that runs a job on request.

use crate::job::{run_job, CellPort, RunOptions};
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::{ConfigDir, JobConfig};
use rfa_shared::ids::ServiceName;
use rfa_shared::keys;
use rfa_shared::ids::RobotId;
use rfa_shared::msg::{ErrorReply, ExecuteOutcome, ExecuteRequest, MoveOutcome, MoveRequest, ReleaseOutcome, ReleaseRequest, RunRequest, RunSummary, SolveReply, SolveRequest, StatusMsg, TrialResult};
use rfa_shared::part::PartModel;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The cell's services, reached over the bus.
pub struct BusPort {
    pub bus: Bus,
    pub service_timeout: Duration,
    pub request_timeout: Duration,
}

impl CellPort for BusPort {
    async fn wait_for(&self, services: &[ServiceName]) -> Result<(), String> {
        self.bus.wait_for(services, self.service_timeout).await.map_err(|e| e.to_string())
    }
    async fn part(&self, job: &JobConfig) -> Result<PartModel, String> {
        self.bus
            .request(&keys::geometry_part(self.bus.cell(), &job.part), &serde_json::json!({}), self.request_timeout)
            .await
            .map_err(|e| format!("job {}: part {:?}: {e}", job.id, job.part.as_str()))
    }
    async fn solve(&self, req: &SolveRequest) -> Result<SolveReply, String> {
        self.bus.request(&keys::grasp_solve(self.bus.cell()), req, self.request_timeout).await.map_err(|e| e.to_string())
    }
    async fn execute(&self, robot: &RobotId, req: &ExecuteRequest) -> Result<ExecuteOutcome, String> {
        self.bus.request(&keys::robot_execute(self.bus.cell(), robot), req, self.request_timeout).await.map_err(|e| e.to_string())
    }
    async fn move_tool(&self, robot: &RobotId, req: &MoveRequest) -> Result<MoveOutcome, String> {
        self.bus.request(&keys::robot_move(self.bus.cell(), robot), req, self.request_timeout).await.map_err(|e| e.to_string())
    }
    async fn release(&self, robot: &RobotId) -> Result<(), String> {
        self.bus
            .request::<_, ReleaseOutcome>(&keys::robot_release(self.bus.cell(), robot), &ReleaseRequest::default(), self.request_timeout)
            .await
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    async fn status_with_grasp(&self, job: &JobConfig, state: &str, trial: Option<u64>, detail: &str, grasp_rank: Option<usize>) {
        let msg = StatusMsg {
            job: job.id.clone(),
            state: state.to_string(),
            trial,
            detail: detail.to_string(),
            grasp_rank,
            time_s: SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0),
        };
        tracing::info!(job = %job.id, state, trial, "{detail}");
        if let Err(e) = self.bus.put(&keys::sequencer_status(self.bus.cell()), &msg).await {
            tracing::warn!("status not published: {e}");
        }
    }
    async fn result(&self, result: &TrialResult) {
        if let Err(e) = self.bus.put(&keys::result(self.bus.cell(), &result.job, result.trial), result).await {
            tracing::warn!("result not published: {e}");
        }
    }
}

/// Loads the job a request names (or the cell's default job).
pub fn load_job(config: &ConfigDir, req: &RunRequest) -> Result<JobConfig, ErrorReply> {
    let id = req.job.clone().unwrap_or_else(|| config.cell.cell.default_job.clone());
    config.job(&id).map_err(|e| ErrorReply::bad_request(e.to_string()))
}

/// Serves `sequencer/run` until `shutdown`. Runs one job at a time.
pub async fn run(bus: Bus, config: ConfigDir, instance: String, mut shutdown: Shutdown) -> Result<(), BusError> {
    let lock = std::sync::Arc::new(tokio::sync::Mutex::new(()));
    let b = bus.clone();
    let task = bus
        .serve(&keys::sequencer_run(bus.cell()), move |_key, req: RunRequest| {
            let bus = b.clone();
            let config = config.clone();
            let lock = lock.clone();
            async move {
                let job = load_job(&config, &req)?;
                let _one_job = lock.lock().await;
                let port = BusPort {
                    bus,
                    service_timeout: Duration::from_secs_f64(config.cell.cell.service_timeout_s),
                    request_timeout: Duration::from_secs_f64(config.cell.cell.request_timeout_s),
                };
                let opts = RunOptions { trials: req.trials, seed: req.seed };
                run_job(&port, &config, &job, &opts).await.map_err(ErrorReply::failed).map(|s: RunSummary| s)
            }
        }, shutdown.clone())
        .await?;
    let _alive = bus.declare_alive(ServiceName::Sequencer, &instance).await?;
    tracing::info!("sequencer up");
    shutdown.wait().await;
    task.abort();
    Ok(())
}
