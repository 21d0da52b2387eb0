//! `rfa replay`: a results journal turned into a Rerun recording after the
//! fact, read as a resumed run would read it.

use super::{load_config, rerun_mode};
use crate::cli::CommonArgs;
use anyhow::bail;
use rfa_monitor::RerunMode;
use rfa_shared::keys;
use std::path::PathBuf;
use std::process::ExitCode;

/// `rfa replay`: see [`crate::cli::Command::Replay`].
pub fn replay(journal: PathBuf, common: CommonArgs) -> anyhow::Result<ExitCode> {
    use rfa_sequencer::journal::Line;
    let mode = rerun_mode(&common.rerun)?;
    if mode == RerunMode::Off {
        bail!("rfa replay draws a journal in Rerun: give --rerun save FILE.rrd, spawn, connect [URL] or serve [PORT]");
    }
    // Read as a resumed run would read it (rfa_sequencer::journal::read).
    let contents = rfa_sequencer::journal::read(&journal)?;
    match &contents.stopped {
        // A run killed mid-write leaves a torn last line: the rest stands.
        Some(s) if s.lines_after == 0 => eprintln!("{}:{}: torn last line skipped", journal.display(), s.line),
        Some(s) => bail!("{}:{}: not a journal line: {}", journal.display(), s.line, s.error),
        None => {}
    }
    let Some(header) = &contents.header else {
        bail!("{}: no header line first; not a results journal (out/journal/JOB.jsonl)", journal.display());
    };
    let job = header.job.clone();
    let config = load_config(&common.config)?;
    let cell = config.cell.cell.id.clone();
    let mut recorder = rfa_monitor::Recorder::new(&mode, cell.as_str(), &rfa_monitor::CellScene::from_config(&config))?;
    recorder.rotate_files_every(config.cell.monitor.trials_per_file);
    let (mut trials, mut drawn) = (0u64, std::collections::HashSet::new());
    for line in &contents.records {
        let (grasps, payload) = match line {
            Line::Header(_) => bail!("{}: a second header line; not one run's journal", journal.display()),
            Line::Grasp(r) => (vec![r.clone()], serde_json::to_vec(r)?),
            Line::Assembly(a) => (a.grasps.clone(), serde_json::to_vec(a)?),
        };
        // Each part's outline once per robot, from this configuration's parts.
        for g in &grasps {
            if drawn.insert((g.robot.clone(), g.part.clone())) {
                let path = config.parts_dir().join(format!("{}.toml", g.part));
                match rfa_geometry::load_descriptor(&path) {
                    Ok(part) => recorder.log_part(g.robot.as_str(), &part),
                    Err(e) => eprintln!("part {} not drawn: {e}", g.part),
                }
            }
        }
        recorder.handle(&keys::result(&cell, &job, line.trial().unwrap_or(0)), &payload);
        trials += 1;
    }
    recorder.close();
    eprintln!("replayed {trials} trials of job {job} from {}", journal.display());
    Ok(ExitCode::SUCCESS)
}
