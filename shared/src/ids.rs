//! Typed identifiers. A part id can never be passed where a robot id is
//! expected, and every id is checked once, where it enters the system, to be
//! a single Zenoh key chunk (no `/`, `*`, `$`, `#`, `?`, or spaces).

use serde::{Deserialize, Serialize};
use std::fmt;

/// Error of an id that cannot be a Zenoh key chunk.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid {what} id {value:?}: use letters, digits, '-', '_' or '.' only (it becomes part of a Zenoh key)")]
pub struct InvalidId {
    pub what: &'static str,
    pub value: String,
}

fn check_chunk(what: &'static str, value: &str) -> Result<(), InvalidId> {
    let ok = !value.is_empty() && value.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.');
    if ok {
        Ok(())
    } else {
        Err(InvalidId { what, value: value.to_string() })
    }
}

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            /// Checks that `value` can be a key chunk.
            pub fn new(value: impl Into<String>) -> Result<Self, InvalidId> {
                let value = value.into();
                check_chunk($what, &value)?;
                Ok(Self(value))
            }
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }
        impl TryFrom<String> for $name {
            type Error = InvalidId;
            fn try_from(value: String) -> Result<Self, InvalidId> {
                Self::new(value)
            }
        }
        impl From<$name> for String {
            fn from(id: $name) -> String {
                id.0
            }
        }
        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }
    };
}

id_type!(
    /// The cell id of `cell-config/cell.toml`; the second chunk of every key.
    CellId, "cell");
id_type!(
    /// A part id: the file stem of `cell-config/parts/<id>.toml`.
    PartId, "part");
id_type!(
    /// A robot id from `[[robots]]` in `cell.toml`.
    RobotId, "robot");
id_type!(
    /// A job id: the file stem of `cell-config/jobs/<id>.toml`.
    JobId, "job");

/// The services of the cell. Their names are used in liveliness keys and on
/// the command line (`rfa serve <name>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ServiceName {
    Geometry,
    GraspSolver,
    CellSim,
    Sequencer,
    Monitor,
}

impl ServiceName {
    pub const ALL: [ServiceName; 5] = [
        ServiceName::Geometry,
        ServiceName::GraspSolver,
        ServiceName::CellSim,
        ServiceName::Sequencer,
        ServiceName::Monitor,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ServiceName::Geometry => "geometry",
            ServiceName::GraspSolver => "grasp-solver",
            ServiceName::CellSim => "cell-sim",
            ServiceName::Sequencer => "sequencer",
            ServiceName::Monitor => "monitor",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

impl fmt::Display for ServiceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_reject_key_metacharacters() {
        assert!(PartId::new("plate-1").is_ok());
        for bad in ["", "a/b", "a*", "$x", "a b", "a?b", "a#"] {
            assert!(PartId::new(bad).is_err(), "{bad:?} accepted");
        }
        let err: Result<RobotId, _> = serde_json::from_str("\"r/1\"");
        assert!(err.unwrap_err().to_string().contains("invalid robot id"));
    }

    #[test]
    fn service_names_round_trip() {
        for s in ServiceName::ALL {
            assert_eq!(ServiceName::parse(s.as_str()), Some(s));
        }
    }
}
