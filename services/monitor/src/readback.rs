//! Reading a recording back: which trials of the `trial` timeline carry
//! data for an entity. Used by the tests to check that a saved run holds
//! every trial's contacts and final pose.

use rerun::external::arrow::array::Array as _;
use rerun::external::re_log_encoding::rrd::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why a recording could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadbackError {
    /// The file cannot be opened.
    #[error("{}: {source}", .path.display())]
    Open { path: PathBuf, source: std::io::Error },
    /// The file is not an `.rrd` recording, or one cut short (a stream
    /// that was never dropped has no footer).
    #[error("{}: {message}", .path.display())]
    Decode { path: PathBuf, message: String },
    /// A message of the recording holds no valid chunk.
    #[error("{}: {message}", .path.display())]
    Chunk { path: PathBuf, message: String },
}

/// Calls `visit` on every chunk of the recording at `path`.
fn each_chunk(path: &Path, mut visit: impl FnMut(&Chunk)) -> Result<(), ReadbackError> {
    let decode = |e: &dyn std::fmt::Display| ReadbackError::Decode { path: path.to_path_buf(), message: e.to_string() };
    let file = std::fs::File::open(path).map_err(|source| ReadbackError::Open { path: path.to_path_buf(), source })?;
    let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file)).map_err(|e| decode(&e))?;
    for msg in decoder {
        let msg = msg.map_err(|e| decode(&e))?;
        let LogMsg::ArrowMsg(_, arrow) = msg else { continue };
        let chunk = Chunk::from_arrow_msg(&arrow)
            .map_err(|e| ReadbackError::Chunk { path: path.to_path_buf(), message: e.to_string() })?;
        visit(&chunk);
    }
    Ok(())
}

/// For each entity path (e.g. `/trials/robot-a/final_contacts`), the
/// `trial` values at which a non-empty `component` (e.g.
/// `Points3D:positions`) was logged.
///
/// Errors: [`ReadbackError`]: the file cannot be opened, is not a
/// recording or is cut short.
pub fn trials_with(path: &Path, component: &str) -> Result<BTreeMap<String, BTreeSet<i64>>, ReadbackError> {
    let mut out: BTreeMap<String, BTreeSet<i64>> = BTreeMap::new();
    each_chunk(path, |chunk| {
        let Some(trial) = chunk.timelines().iter().find(|(name, _)| name.as_str() == "trial").map(|(_, t)| t) else {
            return;
        };
        for (id, column) in chunk.components().iter() {
            if id.as_str() != component {
                continue;
            }
            let list = &column.list_array;
            for (row, t) in trial.times_raw().iter().enumerate() {
                if list.is_valid(row) && list.value_length(row) > 0 {
                    out.entry(chunk.entity_path().to_string()).or_default().insert(*t);
                }
            }
        }
    })?;
    Ok(out)
}

/// The entity paths that hold a non-empty `component` anywhere in the
/// recording (static data included).
///
/// Errors: [`ReadbackError`]: the file cannot be opened, is not a
/// recording or is cut short.
pub fn entities_with(path: &Path, component: &str) -> Result<BTreeSet<String>, ReadbackError> {
    let mut out = BTreeSet::new();
    each_chunk(path, |chunk| {
        for (id, column) in chunk.components().iter() {
            let list = &column.list_array;
            if id.as_str() == component && (0..list.len()).any(|row| list.is_valid(row) && list.value_length(row) > 0) {
                out.insert(chunk.entity_path().to_string());
            }
        }
    })?;
    Ok(out)
}
