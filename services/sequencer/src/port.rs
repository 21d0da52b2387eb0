//! The cell's services as the sequencer sees them ([`CellPort`]: async
//! calls a job makes, over the bus in `service`, faked in a test) and why a
//! call fails ([`PortError`]).

use crate::journal::Line;
use rfa_shared::config::JobConfig;
use rfa_shared::ids::{PartId, RobotId, ServiceName};
use rfa_shared::msg::{
    ErrorKind, ExecuteOutcome, ExecuteRequest, JobState, MoveOutcome, MoveRequest, SolveReply, SolveRequest,
};
use rfa_shared::part::PartModel;
use std::future::Future;

/// Why a request to one of the cell's services failed, as [`CellPort`]
/// reports it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PortError {
    /// The service answered with an error reply: the request was wrong
    /// (`bad-request`), names nothing known (`not-found`), or failed.
    #[error("{key} answered with an error ({kind}): {message}")]
    Refused { key: String, kind: ErrorKind, message: String },
    /// The service keeps its liveliness token but has not answered for
    /// `waited_s`, longer than `cell.pause_timeout_s`.
    #[error("{service} has not answered {key} for {waited_s:.0} s although its liveliness token is there: the process is hung or overloaded; restart it (rfa serve {service}) and resume the job (rfa job --resume), or raise cell.pause_timeout_s")]
    Hung { service: ServiceName, key: String, waited_s: f64 },
    /// The request did not reach a service or its reply did not come back
    /// (services missing, a timeout, a reply that cannot be read): the
    /// transport's own words.
    #[error("{0}")]
    Transport(String),
    /// A part's request failed: which part, and why.
    #[error("part {:?}: {source}", .part.as_str())]
    Part { part: PartId, source: Box<PortError> },
}

/// The cell's services as the sequencer sees them.
pub trait CellPort: Sync {
    fn wait_for(&self, services: &[ServiceName]) -> impl Future<Output = Result<(), PortError>> + Send;
    fn part(&self, part: &PartId) -> impl Future<Output = Result<PartModel, PortError>> + Send;
    fn solve(&self, req: &SolveRequest) -> impl Future<Output = Result<SolveReply, PortError>> + Send;
    fn execute(
        &self,
        robot: &RobotId,
        req: &ExecuteRequest,
    ) -> impl Future<Output = Result<ExecuteOutcome, PortError>> + Send;
    fn move_tool(
        &self,
        robot: &RobotId,
        req: &MoveRequest,
    ) -> impl Future<Output = Result<MoveOutcome, PortError>> + Send;
    fn release(&self, robot: &RobotId) -> impl Future<Output = Result<(), PortError>> + Send;
    fn status(
        &self,
        job: &JobConfig,
        state: JobState,
        trial: Option<u64>,
        detail: &str,
    ) -> impl Future<Output = ()> + Send {
        self.status_with_grasp(job, state, trial, detail, None)
    }
    fn status_with_grasp(
        &self,
        job: &JobConfig,
        state: JobState,
        trial: Option<u64>,
        detail: &str,
        grasp_rank: Option<usize>,
    ) -> impl Future<Output = ()> + Send;
    fn result(&self, result: &Line) -> impl Future<Output = ()> + Send;
}
