//! The results journal: one JSON line per trial, flushed and synced to disk
//! before the trial's result is published, so a killed run loses nothing
//! and `--resume` continues it with no trial lost or repeated.
//!
//! Layout: a header line `{"header": {...}}` naming the job, seed and
//! trial count, then one `{"grasp": TrialResult}` or
//! `{"assembly": AssemblyTrialResult}` line per trial. A torn last line (the
//! process died mid-write) is dropped on resume.

use rfa_shared::ids::JobId;
use rfa_shared::msg::{AssemblyTrialResult, TrialResult};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Header {
    pub job: JobId,
    pub seed: u64,
    pub trials: u64,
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
    pub fn open(path: &Path, header: Header, resume: bool) -> Result<Opened, String> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        if resume && path.exists() {
            let text = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            let mut good_len = 0usize;
            let mut lines = Vec::new();
            for line in text.split_inclusive(|b| *b == b'\n') {
                // A line without its newline was torn by a kill mid-write.
                if !line.ends_with(b"\n") {
                    break;
                }
                match serde_json::from_slice::<Line>(line) {
                    Ok(l) => lines.push(l),
                    Err(_) => break,
                }
                good_len += line.len();
            }
            let Some(Line::Header(found)) = lines.first().cloned() else {
                return Err(format!(
                    "{}: not a journal (no header line); remove it or run without --resume",
                    path.display()
                ));
            };
            if found.job != header.job {
                return Err(format!("{}: journal of job {}, not {}", path.display(), found.job, header.job));
            }
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
            file.set_len(good_len as u64).map_err(|e| format!("cannot repair {}: {e}", path.display()))?;
            let mut file = file;
            use std::io::Seek;
            file.seek(std::io::SeekFrom::End(0)).map_err(|e| e.to_string())?;
            let records = lines.into_iter().skip(1).collect();
            return Ok(Opened { journal: Journal { file, path: path.to_path_buf() }, header: found, records });
        }
        if path.exists() {
            let prev = path.with_extension("jsonl.prev");
            std::fs::rename(path, &prev)
                .map_err(|e| format!("cannot keep the old journal as {}: {e}", prev.display()))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(path)
            .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut journal = Journal { file, path: path.to_path_buf() };
        journal.append(&Line::Header(header.clone()))?;
        Ok(Opened { journal, header, records: Vec::new() })
    }

    /// Appends one line and syncs it to disk.
    pub fn append(&mut self, line: &Line) -> Result<(), String> {
        let mut bytes = serde_json::to_vec(line).map_err(|e| e.to_string())?;
        bytes.push(b'\n');
        self.file
            .write_all(&bytes)
            .and_then(|_| self.file.sync_data())
            .map_err(|e| format!("journal {}: {e}", self.path.display()))
    }
}

/// Reads a journal's trial records (for tests and reports).
pub fn read_trials(path: &Path) -> Result<Vec<Line>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    for line in std::io::BufReader::new(f).lines() {
        let line = line.map_err(|e| e.to_string())?;
        if let Ok(l) = serde_json::from_str::<Line>(&line) {
            if l.trial().is_some() {
                out.push(l);
            }
        }
    }
    Ok(out)
}
