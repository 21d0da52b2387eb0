//! Helpers shared by the end-to-end test files: the `rfa` binary, the
//! shipped configuration, free loopback ports, and child processes that are
//! killed when a test ends, pass or fail.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Output};

pub fn rfa() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rfa"))
}

/// `rfa run` with the configuration in `config`, listening on a fresh
/// loopback port, then `args` (job, trials, --json, ...).
pub fn rfa_run(config: &std::path::Path, args: &[&str]) -> Command {
    let mut run = rfa();
    run.args(["run", "--listen", &format!("tcp/127.0.0.1:{}", free_port()), "--config"]).arg(config).args(args);
    run
}

pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cell-config")
}

/// A free port on 127.0.0.1 (bound, then released).
pub fn free_port() -> u16 {
    // The kernel may hand the same free port to two tests of one binary
    // (each releases it before its router binds it); two routers on one
    // port mix two cells. Never hand out a port twice in one process.
    static GIVEN: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());
    let mut given = GIVEN.lock().unwrap();
    loop {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        if !given.contains(&port) {
            given.push(port);
            return port;
        }
    }
}

/// Child processes, killed on drop.
pub struct Procs(pub Vec<Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The one JSON object a `--json` run prints on stdout; panics with stderr
/// when there is none.
pub fn json_stdout(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("not one JSON object ({e}): {stdout}\n{}", String::from_utf8_lossy(&out.stderr)))
}
