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
    each_store_chunk(path, |_, chunk| visit(chunk))
}

/// Calls `visit` on every chunk of the file at `path` with the store it
/// belongs to (the recording, or a layout).
fn each_store_chunk(path: &Path, mut visit: impl FnMut(&rerun::StoreId, &Chunk)) -> Result<(), ReadbackError> {
    let decode = |e: &dyn std::fmt::Display| ReadbackError::Decode { path: path.to_path_buf(), message: e.to_string() };
    let file = std::fs::File::open(path).map_err(|source| ReadbackError::Open { path: path.to_path_buf(), source })?;
    let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file)).map_err(|e| decode(&e))?;
    for msg in decoder {
        let msg = msg.map_err(|e| decode(&e))?;
        let LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        let chunk = Chunk::from_arrow_msg(&arrow)
            .map_err(|e| ReadbackError::Chunk { path: path.to_path_buf(), message: e.to_string() })?;
        visit(&store, &chunk);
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

/// A view of the layout a recording carries, as the viewer will read it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewRecord {
    /// `view/<id>`.
    pub path: String,
    pub name: String,
    /// `3D`, `TimeSeries`, `TextLog`, `TextDocument`, ...
    pub class: String,
    pub origin: String,
    /// Its query expressions.
    pub contents: Vec<String>,
    /// It carries its own camera.
    pub has_eye: bool,
    /// Entities it hides until a person switches them on.
    pub hidden: Vec<String>,
}

impl ViewRecord {
    /// Whether the view shows `entity` (`/a/b`): the last query expression
    /// that matches it decides (`+` or none includes, `-` excludes; a
    /// trailing `/**` matches the path and everything under it).
    pub fn shows(&self, entity: &str) -> bool {
        let origin = format!("/{}", self.origin.trim_start_matches('/'));
        let mut shown = false;
        for q in &self.contents {
            let q = q.trim();
            let (include, pattern) = match q.strip_prefix('-') {
                Some(rest) => (false, rest.trim()),
                None => (true, q.strip_prefix('+').unwrap_or(q).trim()),
            };
            let pattern = pattern.replace("$origin", &origin);
            let pattern = format!("/{}", pattern.trim_start_matches('/'));
            let matches = match pattern.strip_suffix("/**") {
                Some(prefix) => entity == prefix || entity.starts_with(&format!("{prefix}/")) || prefix.is_empty(),
                None => entity == pattern,
            };
            if matches {
                shown = include;
            }
        }
        shown
    }
}

/// The views of the last layout (blueprint) the recording at `path`
/// carries, in the order they were written.
///
/// Errors: [`ReadbackError`]: the file cannot be opened, is not a
/// recording or is cut short.
pub fn views(path: &Path) -> Result<Vec<ViewRecord>, ReadbackError> {
    use rerun::external::arrow::array::StringArray;
    // Per layout store, its views by path (later values win).
    let mut stores: Vec<(rerun::StoreId, BTreeMap<String, ViewRecord>)> = Vec::new();
    each_store_chunk(path, |store, chunk| {
        if store.kind() != rerun::StoreKind::Blueprint {
            return;
        }
        if !stores.iter().any(|(s, _)| s == store) {
            stores.push((store.clone(), BTreeMap::new()));
        }
        let Some((_, views)) = stores.iter_mut().find(|(s, _)| s == store) else { return };
        let entity = chunk.entity_path().to_string();
        let parts: Vec<&str> = entity.trim_start_matches('/').split('/').collect();
        if parts.first() != Some(&"view") || parts.len() < 2 {
            return;
        }
        let view_path = format!("view/{}", parts[1]);
        let record =
            views.entry(view_path.clone()).or_insert_with(|| ViewRecord { path: view_path, ..Default::default() });
        for (component, column) in chunk.components().iter() {
            let list = &column.list_array;
            let texts: Vec<String> = (0..list.len())
                .filter(|row| list.is_valid(*row))
                .flat_map(|row| {
                    let values = list.value(row);
                    values
                        .as_any()
                        .downcast_ref::<StringArray>()
                        .map(|s| s.iter().flatten().map(str::to_string).collect::<Vec<_>>())
                        .unwrap_or_default()
                })
                .collect();
            let last = texts.last().cloned().unwrap_or_default();
            match (parts.len(), component.as_str()) {
                (2, "ViewBlueprint:class_identifier") => record.class = last,
                (2, "ViewBlueprint:display_name") => record.name = last,
                (2, "ViewBlueprint:space_origin") => record.origin = last,
                (3, "ViewContents:query") if parts[2] == "ViewContents" => record.contents = texts,
                (3, c) if parts[2] == "EyeControls3D" && c.starts_with("EyeControls3D:") => record.has_eye = true,
                (n, "EntityBehavior:visible") if n > 5 && parts[2] == "ViewContents" && parts[3] == "overrides" => {
                    let hidden = format!("/{}", parts[4..n - 1].join("/"));
                    if !record.hidden.contains(&hidden) {
                        record.hidden.push(hidden);
                    }
                }
                _ => {}
            }
        }
    })?;
    Ok(stores.pop().map(|(_, v)| v.into_values().filter(|v| !v.class.is_empty()).collect()).unwrap_or_default())
}

/// The entity paths of the recording itself (not its layout) that hold a
/// non-empty value of any component.
///
/// Errors: [`ReadbackError`], as [`views`].
pub fn entities_with_data(path: &Path) -> Result<BTreeSet<String>, ReadbackError> {
    let mut out = BTreeSet::new();
    each_store_chunk(path, |store, chunk| {
        let has_data = chunk.components().iter().any(|(_, column)| {
            let list = &column.list_array;
            (0..list.len()).any(|row| list.is_valid(row) && list.value_length(row) > 0)
        });
        if store.kind() == rerun::StoreKind::Recording && has_data {
            out.insert(chunk.entity_path().to_string());
        }
    })?;
    Ok(out)
}
