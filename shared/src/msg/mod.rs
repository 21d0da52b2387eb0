//! Every message that crosses the bus. JSON (serde), `application/json`.
//! Units are in the field names: `_mm`, `_rad`, `_n` (newtons), `_s`.
//! Poses use the wire form of [`crate::pose`]. `docs/protocol.md` documents
//! each message with the key it travels on.
//!
//! ## Layout
//! - this module: [`ErrorReply`] (any queryable's error) and [`decode`];
//! - `geometry`, `grasp`, `robot`, `sequencer`: each service's messages,
//!   re-exported here (`rfa_shared::msg::SolveRequest`).

mod geometry;
mod grasp;
mod robot;
mod sequencer;

pub use geometry::*;
pub use grasp::*;
pub use robot::*;
pub use sequencer::*;

use crate::ids::ServiceName;
use serde::{Deserialize, Serialize};

/// Error reply of any queryable: what was wrong with the request.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ErrorReply {
    /// Machine-readable kind (kebab-case on the wire).
    pub kind: ErrorKind,
    /// Human-readable explanation, naming the field or setting at fault.
    pub message: String,
}

/// What kind of error an [`ErrorReply`] is: whether asking again can help.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorKind {
    /// The request is wrong (a field out of range, unknown, malformed):
    /// the same request will fail again.
    BadRequest,
    /// What the request names (a part, a job) does not exist.
    NotFound,
    /// The work failed (no grasp, a job's trial); the message says why.
    Failed,
    /// A service this one needs is not answering, or this one is busy:
    /// the same request may succeed later.
    Unavailable,
    /// A kind this build does not know (a newer peer's).
    #[serde(other)]
    Other,
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ErrorKind::BadRequest => "bad-request",
            ErrorKind::NotFound => "not-found",
            ErrorKind::Failed => "failed",
            ErrorKind::Unavailable => "unavailable",
            ErrorKind::Other => "other",
        })
    }
}

impl ErrorReply {
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::BadRequest, message: message.into() }
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::NotFound, message: message.into() }
    }
    pub fn failed(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Failed, message: message.into() }
    }
    pub fn unavailable(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Unavailable, message: message.into() }
    }
}

/// A liveliness token, decoded from its key.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct AliveService {
    pub service: ServiceName,
    pub instance: String,
}

/// Decodes JSON, naming the message type on failure.
pub fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ErrorReply> {
    serde_json::from_slice(bytes).map_err(|e| {
        let what = std::any::type_name::<T>().rsplit("::").next().unwrap_or("message");
        ErrorReply::bad_request(format!("malformed {what} payload: {e}"))
    })
}
