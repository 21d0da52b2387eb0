//! The results journal: one JSON line per trial, flushed and synced to disk
//! before the trial's result is published, so a killed run loses nothing
//! and `--resume` continues it with no trial lost or repeated.
//!
//! Layout: a header line `{"header": {...}}` naming the job, seed, trial
//! count and the geometry of each part grasped ([`PartStamp`]), then one `{"grasp": TrialResult}` or
//! `{"assembly": AssemblyTrialResult}` line per trial. A torn last line (the
//! process died mid-write) is dropped on resume.

use rfa_shared::ids::{JobId, PartId};
use rfa_shared::msg::{AssemblyTrialResult, TrialResult};
use rfa_shared::part::PartModel;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Header {
    pub job: JobId,
    pub seed: u64,
    pub trials: u64,
    /// The parts the trials grasp, as they were when the journal began (a
    /// journal written before parts were stamped has none, and is resumed
    /// unchecked).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<PartStamp>,
}

/// A part's geometry as one value: a resumed journal must go on with the
/// part its trials were run on. The geometry service's `version` cannot say
/// that (it counts re-imports since that service started), so the stamp is
/// a hash of what the trials depend on: thickness, loops and projection.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartStamp {
    pub part: PartId,
    /// FNV-1a (64 bits, hex) of the geometry's JSON encoding.
    pub geometry: String,
}

impl PartStamp {
    pub fn of(model: &PartModel) -> PartStamp {
        // serde_json writes fields in declaration order and floats in their
        // shortest exact form: the same geometry gives the same bytes.
        let bytes = serde_json::to_vec(&(&model.thickness_mm, &model.loops, &model.projection)).unwrap_or_default();
        let hash =
            bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3));
        PartStamp { part: model.id.clone(), geometry: format!("{hash:016x}") }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Line {
    Header(Header),
    Grasp(TrialResult),
    Assembly(AssemblyTrialResult),
}

impl Line {
    pub fn trial(&self) -> Option<u64> {
        match self {
            Line::Header(_) => None,
            Line::Grasp(r) => Some(r.trial),
            Line::Assembly(r) => Some(r.trial),
        }
    }
}

pub struct Journal {
    file: std::fs::File,
    pub path: PathBuf,
}

/// Why a journal could not be opened, read or written.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// A file operation failed: creating the journal's directory or file,
    /// opening, reading or repairing it, keeping the previous journal, or
    /// writing its header (a full disk, a read-only mount, ...).
    // Not a `source` field: the message carries the cause, and an error
    // chain would print it twice.
    #[error("cannot {action} {}: {cause}", .path.display())]
    Io { action: &'static str, path: PathBuf, cause: std::io::Error },
    /// A trial's line could not be written (a full disk, a read-only
    /// mount): the job stops; the lines before it are whole and kept, and a
    /// resume cuts off a line the failure left half-written.
    #[error("cannot write trial {trial}'s line to {}: {cause}; the trials before it are kept in the journal: make room on that disk (or move the journal) and continue with --resume", .path.display())]
    Write { trial: u64, path: PathBuf, cause: std::io::Error },
    /// `--resume` of a file whose first line is not a journal header.
    #[error("{}: not a journal (no header line); remove it or run without --resume", .path.display())]
    NoHeader { path: PathBuf },
    /// A line that serde_json cannot encode (nothing the cell writes today).
    #[error("journal {}: cannot encode a line: {message}", .path.display())]
    Encode { path: PathBuf, message: String },
    /// `--resume` of another job's journal.
    #[error("{}: journal of job {found}, not {wanted}", .path.display())]
    OtherJob { path: PathBuf, found: JobId, wanted: JobId },
    /// `--resume` of a journal whose trials grasped a part whose geometry
    /// has changed since (its files edited or replaced).
    #[error("{}: its trials were run on part {part} as it was then (geometry {then}), and the part has changed since (geometry {now}): resuming would mix two parts in one run's results. Restore the part's files to resume, or run without --resume to start a new journal (this one is kept as .jsonl.prev)", .path.display())]
    PartChanged { path: PathBuf, part: PartId, then: String, now: String },
}

fn io<'p>(action: &'static str, path: &'p Path) -> impl FnOnce(std::io::Error) -> JournalError + 'p {
    move |cause| JournalError::Io { action, path: path.to_path_buf(), cause }
}

/// What was in the journal when it was opened.
pub struct Opened {
    pub journal: Journal,
    pub header: Header,
    pub records: Vec<Line>,
}

impl Journal {
    /// Opens `path`. With `resume`, reads the existing journal (its header
    /// decides seed and trials) and appends; without, starts a new one (an
    /// existing journal is kept as `<path>.prev`).
    pub fn open(path: &Path, header: Header, resume: bool) -> Result<Opened, JournalError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io("create", dir))?;
        }
        if resume && path.exists() {
            let Contents { header: found, records, good_len, .. } = read(path)?;
            let Some(found) = found else {
                return Err(JournalError::NoHeader { path: path.to_path_buf() });
            };
            if found.job != header.job {
                return Err(JournalError::OtherJob { path: path.to_path_buf(), found: found.job, wanted: header.job });
            }
            for then in &found.parts {
                if let Some(now) = header.parts.iter().find(|p| p.part == then.part && p.geometry != then.geometry) {
                    return Err(JournalError::PartChanged {
                        path: path.to_path_buf(),
                        part: then.part.clone(),
                        then: then.geometry.clone(),
                        now: now.geometry.clone(),
                    });
                }
            }
            let file = std::fs::OpenOptions::new().write(true).open(path).map_err(io("open", path))?;
            file.set_len(good_len as u64).map_err(io("repair", path))?;
            let mut file = file;
            use std::io::Seek;
            file.seek(std::io::SeekFrom::End(0)).map_err(io("repair", path))?;
            return Ok(Opened { journal: Journal { file, path: path.to_path_buf() }, header: found, records });
        }
        if path.exists() {
            let prev = path.with_extension("jsonl.prev");
            std::fs::rename(path, &prev).map_err(io("keep the old journal as", &prev))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(path)
            .map_err(io("create", path))?;
        let mut journal = Journal { file, path: path.to_path_buf() };
        journal.append(&Line::Header(header.clone()))?;
        Ok(Opened { journal, header, records: Vec::new() })
    }

    /// Appends one line and syncs it to disk.
    pub fn append(&mut self, line: &Line) -> Result<(), JournalError> {
        let mut bytes = serde_json::to_vec(line)
            .map_err(|e| JournalError::Encode { path: self.path.clone(), message: e.to_string() })?;
        bytes.push(b'\n');
        self.file.write_all(&bytes).and_then(|_| self.file.sync_data()).map_err(|cause| match line.trial() {
            Some(trial) => JournalError::Write { trial, path: self.path.clone(), cause },
            None => JournalError::Io { action: "write the header line to", path: self.path.clone(), cause },
        })
    }
}

/// What a journal file holds, up to its first line that is torn (no
/// newline: a kill mid-write leaves one, last) or unreadable.
pub struct Contents {
    /// The header, when the first line is one.
    pub header: Option<Header>,
    /// The trial lines after the header.
    pub records: Vec<Line>,
    /// Bytes of the lines read (a resumed journal is cut back to this).
    pub good_len: usize,
    /// The first line not read (1-based), why, and how many lines follow it.
    pub stopped: Option<Stopped>,
}

pub struct Stopped {
    pub line: usize,
    pub error: String,
    pub lines_after: usize,
}

/// Reads the journal at `path` (see [`Contents`]).
///
/// Errors: [`JournalError::Io`] when the file cannot be read.
pub fn read(path: &Path) -> Result<Contents, JournalError> {
    let text = std::fs::read(path).map_err(io("read", path))?;
    let raw: Vec<&[u8]> = text.split_inclusive(|b| *b == b'\n').collect();
    let (mut good_len, mut lines, mut stopped) = (0usize, Vec::new(), None);
    for (n, line) in raw.iter().enumerate() {
        let parsed = if line.ends_with(b"\n") {
            serde_json::from_slice::<Line>(line).map_err(|e| e.to_string())
        } else {
            Err("torn: no newline".to_string())
        };
        match parsed {
            Ok(l) => lines.push(l),
            Err(error) => {
                stopped = Some(Stopped { line: n + 1, error, lines_after: raw.len() - n - 1 });
                break;
            }
        }
        good_len += line.len();
    }
    let header = match lines.first() {
        Some(Line::Header(h)) => Some(h.clone()),
        _ => None,
    };
    let records = if header.is_some() { lines.split_off(1) } else { Vec::new() };
    Ok(Contents { header, records, good_len, stopped })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::{LoopKind, PartLoop};

    fn square(side_mm: f64) -> PartModel {
        let v = [(0.0, 0.0), (side_mm, 0.0), (side_mm, side_mm), (0.0, side_mm)];
        let outer =
            PartLoop::new(LoopKind::Outer, false, v.iter().map(|&(x, y)| nalgebra::Point2::new(x, y)).collect());
        PartModel::from_loops("plate", 1.5, vec![outer]).unwrap()
    }

    fn header(parts: Vec<PartStamp>) -> Header {
        Header { job: JobId::new("j").unwrap(), seed: 1, trials: 3, parts }
    }

    #[test]
    fn a_stamp_follows_the_geometry_not_the_import_count_or_the_source() {
        let a = square(100.0);
        let mut reimported = a.clone();
        reimported.version += 4;
        reimported.source = "elsewhere/plate.toml".into();
        assert_eq!(PartStamp::of(&a), PartStamp::of(&reimported));
        assert_ne!(PartStamp::of(&a), PartStamp::of(&square(100.001)));
    }

    #[test]
    fn a_journal_of_a_part_since_changed_is_not_resumed_and_the_error_says_what_to_do() {
        let dir = std::env::temp_dir().join(format!("rfa-journal-stamp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("j.jsonl");
        let then = PartStamp::of(&square(100.0));
        Journal::open(&path, header(vec![then.clone()]), false).unwrap();
        // The same part: resumed.
        let again = Journal::open(&path, header(vec![then.clone()]), true).unwrap();
        assert_eq!(again.header.parts, vec![then.clone()]);
        drop(again);
        // The part edited since: refused, naming it and both ways on.
        let now = PartStamp::of(&square(100.5));
        let err = Journal::open(&path, header(vec![now.clone()]), true).err().expect("a changed part must be refused");
        let said = err.to_string();
        for want in ["part plate", &then.geometry, &now.geometry, "Restore the part's files", "without --resume"] {
            assert!(said.contains(want), "{said} lacks {want:?}");
        }
        // A journal from before stamps is resumed (nothing to check it by).
        let old = dir.join("old.jsonl");
        Journal::open(&old, header(vec![]), false).unwrap();
        assert!(Journal::open(&old, header(vec![now]), true).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
