//! Property tests of `sequencer/run`'s domain side: a [`RunRequest`]
//! decoded from JSON with any job id and journal path a client may send
//! (separators, `..`, NUL, absolute paths inside and outside the journal
//! directory, symbolic links, unicode, empty strings).
//!
//! The properties: decoding never panics; a job is loaded only from a job
//! file the cell has (`cell-config/jobs/<id>.toml`), and a journal only
//! ever resolves to a `.jsonl` file directly in the journal directory,
//! never through a symbolic link. Bounded for CI by the number of cases
//! (`PROPTEST_CASES` raises it).

use crate::service::{load_job, resolve_journal};
use proptest::prelude::*;
use rfa_shared::config::ConfigDir;
use rfa_shared::msg::RunRequest;
use std::path::Path;

/// Pieces a hostile path or id is made of.
const PIECES: &[&str] = &[
    "/",
    "..",
    ".",
    "x",
    "plate-inside-out",
    "jsonl",
    ".jsonl",
    ".toml",
    "\\",
    "\0",
    " ",
    "é",
    "~",
    "*",
    "$",
    "link",
    "/tmp",
    "/etc/passwd",
    "-",
    "_",
    "%2e%2e",
    "\n",
];

fn hostile_string() -> impl Strategy<Value = String> {
    prop::collection::vec(prop::sample::select(PIECES), 0..8).prop_map(|p| p.concat())
}

fn cases(n: u32) -> ProptestConfig {
    let (cases, seed) = rfa_shared::stats::property_test_budget(n);
    let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
    ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
}

fn config_with_journal_dir() -> (ConfigDir, std::path::PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
    let mut config = ConfigDir::load(&root).unwrap();
    let dir = std::env::temp_dir().join(format!("rfa-journal-prop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("link.jsonl");
    if std::fs::symlink_metadata(&link).is_err() {
        std::os::unix::fs::symlink("/etc/passwd", &link).unwrap();
    }
    config.cell.cell.journal_dir = dir.clone();
    (config, dir)
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn a_run_request_loads_only_the_cells_jobs_and_journals_only_inside_its_directory(
        job in hostile_string(),
        journal in prop::option::of(hostile_string()),
        absolute in any::<bool>(),
    ) {
        let (config, dir) = config_with_journal_dir();
        let journal = journal.map(|j| if absolute { format!("{}/{j}", dir.display()) } else { j });
        let body = serde_json::json!({ "job": job, "trials": 1, "seed": 1, "journal": journal });
        let Ok(req) = rfa_shared::msg::decode::<RunRequest>(body.to_string().as_bytes()) else {
            // Refused as a bad request: nothing to load.
            return Ok(());
        };
        let known = config.job_ids();
        match load_job(&config, &req) {
            Ok(j) => prop_assert!(known.contains(&j.id), "loaded {:?}, not a job of the cell", j.id),
            Err(e) => prop_assert!(!e.message.is_empty()),
        }
        let id = req.job.clone().unwrap_or_else(|| config.cell.cell.default_job.clone());
        if let Ok(path) = resolve_journal(&config, &id, req.journal.as_deref()) {
            prop_assert_eq!(path.parent(), Some(dir.as_path()), "{}", path.display());
            prop_assert!(path.extension().is_some_and(|e| e == "jsonl"), "{}", path.display());
            prop_assert!(!std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_symlink()));
        }
    }
}
