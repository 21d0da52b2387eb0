//! Helpers shared by the end-to-end test files: the `rfa` binary, the
//! shipped configuration, routers and cells on loopback ports the system
//! chooses (never a port picked, released and bound again), and child
//! processes that are killed when a test ends, pass or fail.

#![allow(dead_code)]

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest any one command of a test may run before it is killed and the
/// test fails: far above the slowest (a campaign, a few minutes on two
/// busy cores), so it only ever catches a hang.
pub const COMMAND_LIMIT: Duration = Duration::from_secs(900);

/// [`Command::output`] with an outer bound: a command still running after
/// `limit` is killed and the test fails, with what it printed so far.
pub trait OutputWithin {
    fn output_within(&mut self, limit: Duration) -> Output;
}

impl OutputWithin for Command {
    fn output_within(&mut self, limit: Duration) -> Output {
        let mut child = self.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let drain = |mut r: Box<dyn Read + Send>| {
            std::thread::spawn(move || {
                let mut b = Vec::new();
                let _ = r.read_to_end(&mut b);
                b
            })
        };
        let stdout = drain(Box::new(child.stdout.take().unwrap()));
        let stderr = drain(Box::new(child.stderr.take().unwrap()));
        let started = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                let err = String::from_utf8_lossy(&stderr.join().unwrap_or_default()).into_owned();
                panic!("{self:?} still running after {limit:?}: killed. Its stderr:\n{err}");
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        Output { status, stdout: stdout.join().unwrap(), stderr: stderr.join().unwrap() }
    }
}

pub fn rfa() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rfa"))
}

/// `rfa run` with the configuration in `config`, listening on a loopback
/// port the system chooses (nothing connects to it), then `args` (job,
/// trials, --json, ...).
pub fn rfa_run(config: &std::path::Path, args: &[&str]) -> Command {
    let mut run = rfa();
    run.args(["run", "--listen", "tcp/127.0.0.1:0", "--config"]).arg(config).args(args);
    run
}

pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cell-config")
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

/// `rfa router` on a port the system chooses (`--listen tcp/127.0.0.1:0`,
/// the port it chose read back from its stderr): never a port picked,
/// released and bound again. Returns the process and its endpoint.
pub fn router_on_port_0() -> (Child, String) {
    let mut router = rfa();
    router.args(["router", "--listen", "tcp/127.0.0.1:0"]).stdout(Stdio::null());
    spawn_reporting_endpoint(&mut router, None)
}

/// Starts `command` (an `rfa router` or `rfa up` told to listen on port 0)
/// and waits up to 30 s for the endpoint it says it listens on ("...
/// listening on tcp/127.0.0.1:41773 ..." on stderr). Its stderr is drained
/// to the end (a full pipe would hang it), into `log` when given. Returns
/// the process and the endpoint; panics, killing it, when none is said.
pub fn spawn_reporting_endpoint(command: &mut Command, log: Option<PathBuf>) -> (Child, String) {
    use std::io::{BufRead as _, Write as _};
    let mut child = command.stderr(Stdio::piped()).spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut log = log.map(|p| std::fs::File::create(p).unwrap());
        let mut tx = Some(tx);
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(log) = log.as_mut() {
                let _ = writeln!(log, "{line}");
            }
            let endpoint = line.split("listening on ").nth(1).and_then(|e| e.split([' ', ';', ',']).next());
            if let (Some(ep), Some(_)) = (endpoint, tx.as_ref()) {
                let _ = tx.take().unwrap().send(ep.to_string());
            }
        }
    });
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(ep) if !ep.ends_with(":0") => (child, ep),
        other => {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{command:?} did not report the port it listens on within 30 s: {other:?}");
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

/// A fresh directory of this test process under the system's temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rfa-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A copy of cell-config/ (parts, jobs, zenoh configurations, cell.toml)
/// with text replacements applied to cell.toml. Journals of a sequencer
/// started on it go to the copy's `out/journal/`.
pub fn config_copy(name: &str, cell_edits: &[(&str, &str)]) -> PathBuf {
    let dir = temp_dir(name).join("cell-config");
    for sub in ["parts", "jobs", "zenoh", "zenoh/tls"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        for e in std::fs::read_dir(config_dir().join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                std::fs::copy(&p, dir.join(sub).join(p.file_name().unwrap())).unwrap();
            }
        }
    }
    let mut cell = std::fs::read_to_string(config_dir().join("cell.toml")).unwrap();
    for (from, to) in cell_edits {
        assert!(cell.contains(from), "cell.toml has no {from:?}");
        cell = cell.replace(from, to);
    }
    std::fs::write(dir.join("cell.toml"), cell).unwrap();
    dir
}

/// Sends `sig` (`-STOP`, `-CONT`, ...) to the process of `child`.
pub fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap().success();
    assert!(ok, "kill {sig} {}", child.id());
}

/// Polls `f` every 50 ms until it holds; fails the test after `timeout`.
pub fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !f() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}
