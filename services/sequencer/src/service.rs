//! Zenoh adapter of the sequencer: [`CellPort`] over the bus, and the
//! `sequencer/run` queryable that runs a job on request.
//!
//! A request to a service whose liveliness token is gone pauses the job:
//! status `paused` names the service, and the step is retried when the
//! service is back (up to `cell.pause_timeout_s`).

use crate::job::{run_job, RunOptions};
use crate::journal::Line;
use crate::port::{CellPort, PortError};
use crate::slot::JobSlot;
use rfa_shared::bus::{Bus, BusError, Shutdown};
use rfa_shared::config::{ConfigDir, JobConfig};
use rfa_shared::ids::{JobId, PartId, RobotId, ServiceName};
use rfa_shared::keys;
use rfa_shared::msg::{
    ErrorReply, ExecuteOutcome, ExecuteRequest, JobState, MoveOutcome, MoveRequest, ReleaseOutcome, ReleaseRequest,
    RunRequest, RunSummary, SolveReply, SolveRequest, StatusMsg,
};
use rfa_shared::part::PartModel;
use serde::{de::DeserializeOwned, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The cell's services, reached over the bus.
pub struct BusPort {
    pub bus: Bus,
    pub service_timeout: Duration,
    pub request_timeout: Duration,
    pub pause_timeout: Duration,
    /// The job being run, for `paused` statuses.
    pub job: Option<JobId>,
}

impl BusPort {
    async fn publish_status(
        &self,
        job: &JobId,
        state: JobState,
        trial: Option<u64>,
        detail: &str,
        grasp_rank: Option<usize>,
    ) {
        let msg = StatusMsg {
            job: job.clone(),
            state,
            trial,
            detail: detail.to_string(),
            grasp_rank,
            time_s: SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0),
        };
        tracing::info!(job = %job, state = state.as_str(), trial, "{detail}");
        if let Err(e) = self.bus.put(&keys::sequencer_status(self.bus.cell()), &msg).await {
            tracing::warn!("status not published: {e}");
        }
    }

    /// A request that pauses, rather than fails, while `service` is gone.
    async fn call<Req: Serialize + Sync, Rep: DeserializeOwned>(
        &self,
        service: ServiceName,
        key: &str,
        req: &Req,
    ) -> Result<Rep, PortError> {
        // Since when an alive service has not answered (a hung process keeps
        // its liveliness token until its session's lease runs out).
        let mut unanswered_since: Option<std::time::Instant> = None;
        loop {
            let result = self.bus.request::<Req, Rep>(key, req, self.request_timeout).await;
            if result.is_ok() && unanswered_since.is_some() {
                if let Some(job) = &self.job {
                    self.publish_status(job, JobState::Resumed, None, &format!("{service} answers again"), None).await;
                }
            }
            match result {
                Err(BusError::Timeout { .. } | BusError::Gone { .. })
                    if self.bus.alive_services().await.map(|s| s.contains(&service)).unwrap_or(false) =>
                {
                    // Asked again: every request the sequencer sends may be
                    // repeated (reads, a move to a taught pose with its seed,
                    // a release, a grasp that cell-sim answers from the grasp
                    // already made).
                    let since = *unanswered_since.get_or_insert_with(std::time::Instant::now);
                    let waited = since.elapsed() + self.request_timeout;
                    if waited > self.pause_timeout {
                        return Err(PortError::Hung { service, key: key.to_string(), waited_s: waited.as_secs_f64() });
                    }
                    if let Some(job) = &self.job {
                        self.publish_status(
                            job,
                            JobState::Paused,
                            None,
                            &format!(
                                "waiting for {service}: no answer on {key} within {:.0} s (request_timeout_s) although it is alive; asking again",
                                self.request_timeout.as_secs_f64()
                            ),
                            None,
                        )
                        .await;
                    }
                }
                Err(BusError::Timeout { .. } | BusError::Gone { .. }) => {
                    if let Some(job) = &self.job {
                        self.publish_status(
                            job,
                            JobState::Paused,
                            None,
                            &format!("waiting for {service}: its liveliness token is gone"),
                            None,
                        )
                        .await;
                    }
                    self.bus.wait_for(&[service], self.pause_timeout).await.map_err(port_error)?;
                    if let Some(job) = &self.job {
                        self.publish_status(job, JobState::Resumed, None, &format!("{service} is back"), None).await;
                    }
                    // Said once: the answer that follows is not news again.
                    unanswered_since = None;
                }
                other => return other.map_err(port_error),
            }
        }
    }
}

/// A bus error as the sequencer reports it: a service's error reply kept
/// typed, the transport's failures in its words.
fn port_error(e: BusError) -> PortError {
    match e {
        BusError::Remote { key, reply } => PortError::Refused { key, kind: reply.kind, message: reply.message },
        other => PortError::Transport(other.to_string()),
    }
}

impl CellPort for BusPort {
    async fn wait_for(&self, services: &[ServiceName]) -> Result<(), PortError> {
        self.bus.wait_for(services, self.service_timeout).await.map_err(port_error)
    }
    async fn part(&self, part: &PartId) -> Result<PartModel, PortError> {
        self.call(ServiceName::Geometry, &keys::geometry_part(self.bus.cell(), part), &serde_json::json!({}))
            .await
            .map_err(|e| PortError::Part { part: part.clone(), source: Box::new(e) })
    }
    async fn solve(&self, req: &SolveRequest) -> Result<SolveReply, PortError> {
        self.call(ServiceName::GraspSolver, &keys::grasp_solve(self.bus.cell()), req).await
    }
    async fn execute(&self, robot: &RobotId, req: &ExecuteRequest) -> Result<ExecuteOutcome, PortError> {
        self.call(ServiceName::CellSim, &keys::robot_execute(self.bus.cell(), robot), req).await
    }
    async fn move_tool(&self, robot: &RobotId, req: &MoveRequest) -> Result<MoveOutcome, PortError> {
        self.call(ServiceName::CellSim, &keys::robot_move(self.bus.cell(), robot), req).await
    }
    async fn release(&self, robot: &RobotId) -> Result<(), PortError> {
        self.call::<_, ReleaseOutcome>(
            ServiceName::CellSim,
            &keys::robot_release(self.bus.cell(), robot),
            &ReleaseRequest::default(),
        )
        .await
        .map(|_| ())
    }
    async fn status_with_grasp(
        &self,
        job: &JobConfig,
        state: JobState,
        trial: Option<u64>,
        detail: &str,
        grasp_rank: Option<usize>,
    ) {
        self.publish_status(&job.id, state, trial, detail, grasp_rank).await;
    }
    async fn result(&self, line: &Line) {
        let sent = match line {
            Line::Grasp(r) => self.bus.put(&keys::result(self.bus.cell(), &r.job, r.trial), r).await,
            Line::Assembly(r) => self.bus.put(&keys::result(self.bus.cell(), &r.job, r.trial), r).await,
            Line::Header(_) => Ok(()),
        };
        if let Err(e) = sent {
            tracing::warn!("result not published: {e}");
        }
    }
}

/// Loads the job a request names (or the cell's default job).
pub fn load_job(config: &ConfigDir, req: &RunRequest) -> Result<JobConfig, ErrorReply> {
    let id = req.job.clone().unwrap_or_else(|| config.cell.cell.default_job.clone());
    config.job(&id).map_err(|e| ErrorReply::bad_request(e.to_string()))
}

/// Most trials one `sequencer/run` request may ask for (a day of the
/// simulated cell at a few seconds each); the cell runs one job at a time.
pub const MAX_TRIALS: u64 = 100_000;

/// Where a job's journal lives.
pub fn journal_path(config: &ConfigDir, job: &JobId) -> std::path::PathBuf {
    config.journal_dir().join(format!("{job}.jsonl"))
}

/// The journal a request may write: a `.jsonl` file directly in the
/// cell's journal directory, named by `requested` (a file name, or a path
/// whose directory is the journal directory), else the job's default.
///
/// Requests come off the network: a journal anywhere else would let any
/// client create files on the sequencer's host, and `--resume`-less opens
/// rename an existing file of that name aside. A symbolic link in the
/// journal directory is refused for the same reason.
///
/// # Errors
/// `bad_request` naming the path, the journal directory and what to give.
pub fn resolve_journal(
    config: &ConfigDir,
    job: &JobId,
    requested: Option<&std::path::Path>,
) -> Result<std::path::PathBuf, ErrorReply> {
    use std::path::Component;
    let dir = config.journal_dir();
    let never_through_a_link = |path: std::path::PathBuf, refuse: &dyn Fn(&str) -> ErrorReply| {
        if std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err(refuse("a symbolic link is never written through"));
        }
        Ok(path)
    };
    let Some(p) = requested else {
        let path = journal_path(config, job);
        let shown = path.display().to_string();
        return never_through_a_link(path, &|why| {
            ErrorReply::bad_request(format!(
                "the journal of job {job}, {shown}: {why}; remove the link or give the job another journal (journal = \"my-run.jsonl\")"
            ))
        });
    };
    let refuse = |why: &str| {
        ErrorReply::bad_request(format!(
            "journal = {:?}: {why}; a journal is a .jsonl file in the sequencer's journal directory {} (cell.journal_dir): give a file name such as \"my-run.jsonl\"",
            p.display().to_string(),
            dir.display()
        ))
    };
    let name = match p.file_name() {
        Some(n)
            if p.components()
                .all(|c| matches!(c, Component::Normal(_) | Component::RootDir | Component::Prefix(_))) =>
        {
            n
        }
        _ => return Err(refuse("not a plain file name")),
    };
    if p.components().count() > 1 && p.parent() != Some(dir.as_path()) {
        return Err(refuse("outside the journal directory"));
    }
    let name_ok = name.to_str().is_some_and(|n| {
        n.ends_with(".jsonl")
            && !n.starts_with('.')
            && n.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
    });
    if !name_ok {
        return Err(refuse("a journal's name is letters, digits, '.', '-' and '_', ending in .jsonl"));
    }
    never_through_a_link(dir.join(name), &refuse)
}

/// Serves `sequencer/run` until `shutdown`. Runs one job at a time: a
/// request for another job while one runs is refused at once
/// (`unavailable`, naming the running job); a request to resume the running
/// job's own journal waits for it. On
/// shutdown, a running job finishes its current step, releases its parts
/// and stops; the service exits once it has.
pub async fn run(bus: Bus, config: ConfigDir, instance: String, mut shutdown: Shutdown) -> Result<(), BusError> {
    let slot = Arc::new(JobSlot::default());
    let stop = Arc::new(AtomicBool::new(false));
    let b = bus.clone();
    let described = config.clone();
    let (slot_for_runs, s) = (slot.clone(), stop.clone());
    let task = bus
        .serve(
            &keys::sequencer_run(bus.cell()),
            move |_key, req: RunRequest| {
                let bus = b.clone();
                let config = config.clone();
                let (slot, stop) = (slot_for_runs.clone(), s.clone());
                async move {
                    let job = load_job(&config, &req)?;
                    let journal = resolve_journal(&config, &job.id, req.journal.as_deref())?;
                    if let Some(n) = req.trials.filter(|n| *n > MAX_TRIALS) {
                        return Err(ErrorReply::bad_request(format!(
                            "trials = {n}: a job runs at most {MAX_TRIALS} trials per request; split it into several runs (--resume continues a journal)"
                        )));
                    }
                    let (_one_job, again) = slot.enter(&job.id, &journal, req.resume, req.request_id.as_deref()).await.map_err(|busy| {
                        ErrorReply::unavailable(format!(
                            "{busy}: send job {} again when that one has ended (sequencer/status shows its progress)",
                            job.id
                        ))
                    })?;
                    if stop.load(Ordering::SeqCst) {
                        return Err(ErrorReply::unavailable("the sequencer is shutting down"));
                    }
                    let port = BusPort {
                        bus,
                        service_timeout: Duration::from_secs_f64(config.cell.cell.service_timeout_s),
                        request_timeout: Duration::from_secs_f64(config.cell.cell.request_timeout_s),
                        pause_timeout: Duration::from_secs_f64(config.cell.cell.pause_timeout_s),
                        job: Some(job.id.clone()),
                    };
                    let opts = RunOptions {
                        trials: req.trials,
                        seed: req.seed,
                        // Delivered again: the run it asked for has written
                        // the journal; answer as that journal's resume.
                        resume: req.resume || again,
                        journal: Some(journal),
                        force: req.force,
                    };
                    run_job(&port, &config, &job, &opts, &stop).await.map_err(|e| ErrorReply::failed(e.to_string())).map(|s: RunSummary| s)
                }
            },
            shutdown.clone(),
        )
        .await?;
    let description_key = keys::cell_description(bus.cell());
    let (b, c) = (bus.clone(), described);
    let description = bus
        .serve_read(
            &description_key,
            {
                let k = description_key.clone();
                move || vec![k.clone()]
            },
            move |_key, _req: rfa_shared::msg::CellDescriptionRequest| {
                let (bus, config) = (b.clone(), c.clone());
                async move {
                    let alive = bus.alive_services().await.unwrap_or_default();
                    Ok(crate::describe::describe(&config, alive))
                }
            },
            shutdown.clone(),
        )
        .await?;
    let _alive = bus.declare_alive(ServiceName::Sequencer, &instance).await?;
    tracing::info!("sequencer up");
    shutdown.wait().await;
    // Finish the current step of a running job, then leave.
    stop.store(true, Ordering::SeqCst);
    let _done = slot.drain().await;
    task.abort();
    description.abort();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn a_journal_is_only_ever_a_file_in_the_journal_directory() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
        let mut config = ConfigDir::load(&root).unwrap();
        let dir = std::env::temp_dir().join(format!("rfa-journal-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        config.cell.cell.journal_dir = dir.clone();
        let job = JobId::new("plate-inside-out").unwrap();
        let resolve = |p: Option<&str>| resolve_journal(&config, &job, p.map(Path::new));
        assert_eq!(resolve(None).unwrap(), dir.join("plate-inside-out.jsonl"));
        assert_eq!(resolve(Some("my-run.jsonl")).unwrap(), dir.join("my-run.jsonl"));
        let inside = dir.join("x.jsonl");
        assert_eq!(resolve(Some(inside.to_str().unwrap())).unwrap(), inside);
        std::os::unix::fs::symlink("/etc/passwd", dir.join("link.jsonl")).unwrap();
        for hostile in [
            "/tmp/anything.jsonl",
            "../x.jsonl",
            "sub/x.jsonl",
            ".hidden.jsonl",
            "x.txt",
            "a b.jsonl",
            "link.jsonl",
            "..",
        ] {
            let e = resolve(Some(hostile)).expect_err(hostile);
            assert_eq!(e.kind, rfa_shared::msg::ErrorKind::BadRequest, "{hostile}: {e:?}");
            assert!(e.message.contains(hostile) && e.message.contains("cell.journal_dir"), "{}", e.message);
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
