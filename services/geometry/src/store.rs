//! The loaded parts, with versions.
//!
//! A part's version increases whenever its descriptor changes and imports
//! cleanly. When an import fails, the last good version stays served and the
//! error is kept for the events channel and the log.

use crate::descriptor::{load_descriptor, DescriptorError};
use rfa_shared::ids::PartId;
use rfa_shared::msg::PartSummary;
use rfa_shared::part::PartModel;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

#[derive(Debug, Clone)]
struct Entry {
    part: PartModel,
    modified: Stamp,
}

/// Modification times of a descriptor and of the DXF or mesh it names: an
/// edit to either re-imports the part.
type Stamp = (Option<SystemTime>, Option<SystemTime>);

fn stamp(descriptor: &Path) -> Stamp {
    let mtime = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let source = std::fs::read_to_string(descriptor)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("source").and_then(|s| s.as_str()).map(str::to_string))
        .map(|s| descriptor.parent().unwrap_or(Path::new(".")).join(s));
    (mtime(descriptor), source.as_deref().and_then(mtime))
}

/// What a rescan changed.
#[derive(Debug, Default)]
pub struct ScanReport {
    pub imported: Vec<(PartId, u64)>,
    pub failed: Vec<(PathBuf, String)>,
}

#[derive(Debug, Default)]
pub struct PartStore {
    dir: PathBuf,
    parts: BTreeMap<PartId, Entry>,
    failed_mtimes: BTreeMap<PathBuf, Stamp>,
}

impl PartStore {
    /// Loads every `*.toml` in `dir`. Parts that fail are reported, not fatal.
    pub fn open(dir: impl AsRef<Path>) -> (PartStore, ScanReport) {
        let mut store = PartStore { dir: dir.as_ref().to_path_buf(), ..Default::default() };
        let report = store.rescan();
        (store, report)
    }

    /// Re-imports parts whose descriptor or source file changed.
    pub fn rescan(&mut self) -> ScanReport {
        let mut report = ScanReport::default();
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            report.failed.push((self.dir.clone(), "cannot read the parts directory".into()));
            return report;
        };
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        paths.sort();
        for path in paths {
            let modified = stamp(&path);
            let known = self.parts.values().find(|e| Path::new(&e.part.source) == path).map(|e| e.modified);
            if known == Some(modified) || self.failed_mtimes.get(&path) == Some(&modified) {
                continue;
            }
            match load_descriptor(&path) {
                Ok(mut part) => {
                    self.failed_mtimes.remove(&path);
                    let version = self.parts.get(&part.id).map_or(1, |e| e.part.version + 1);
                    part.version = version;
                    report.imported.push((part.id.clone(), version));
                    self.parts.insert(part.id.clone(), Entry { part, modified });
                }
                Err(e) => {
                    self.failed_mtimes.insert(path.clone(), modified);
                    report.failed.push((path, describe(&e)));
                }
            }
        }
        report
    }

    pub fn get(&self, id: &PartId) -> Option<&PartModel> {
        self.parts.get(id).map(|e| &e.part)
    }

    pub fn list(&self) -> Vec<PartSummary> {
        self.parts
            .values()
            .map(|e| {
                let (w, h) = e.part.size_mm();
                PartSummary {
                    id: e.part.id.clone(),
                    version: e.part.version,
                    name: e.part.name.clone(),
                    size_mm: [w, h],
                    thickness_mm: e.part.thickness_mm,
                }
            })
            .collect()
    }
}

fn describe(e: &DescriptorError) -> String {
    e.to_string()
}
