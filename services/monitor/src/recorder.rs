//! Cell messages → Rerun.
//!
//! Entity tree (see `docs/monitoring.md`):
//! - `cell/<robot>/gripper`: Transform3D, the tool pose in the world;
//! - `cell/<robot>/gripper/fingers`: Points3D, finger centres (radius =
//!   finger radius), green when locked;
//! - `cell/<robot>/gripper/part`: Transform3D, the part pose in the gripper;
//! - `cell/<robot>/gripper/part/edges`: LineStrips3D, the part's loops;
//! - `cell/<robot>/gripper/part/sheet`: Mesh3D, the sheet;
//! - `cell/<robot>/gripper/contacts/points` and `.../normals`: Points3D and
//!   Arrows3D (length ∝ force);
//! - `plans/<part>/candidates`, `plans/<part>/chosen`, `plans/<part>/rejected`:
//!   LineStrips3D of the solver's grasp triangles in the part frame;
//! - `errors/...`: Scalars per trial; `log/...`: TextLog.
//!
//! Timelines: `trial` (sequence) and `sim_time` (seconds of simulated motion).

use crate::layout::{self, Framing, Layout};
use crate::palette;
use crate::scene::CellScene;
use rfa_shared::keys;
use rfa_shared::msg::{AssemblyTrialResult, ContactsMsg, RobotState, SolveReply, StatusMsg, TrialResult};
use rfa_shared::part::PartModel;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum RerunMode {
    Off,
    /// Write an `.rrd` file (closed with its footer when the recorder drops).
    Save(std::path::PathBuf),
    /// Start a local native viewer (`rerun` on the PATH).
    Spawn,
    /// Stream to a running viewer (default `rerun+http://127.0.0.1:9876/proxy`).
    Connect(Option<String>),
    /// Start `rerun --serve-web` (on the PATH) on 127.0.0.1 and stream to it;
    /// the browser URL is printed. Argument: the web viewer port (9090).
    Serve(Option<u16>),
}

/// A `--rerun` value [`RerunMode::parse`] refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RerunModeError {
    #[error("--rerun save needs a file: --rerun save out.rrd")]
    SaveWithoutFile,
    #[error("--rerun serve PORT: {0:?} is not a port")]
    NotAPort(String),
    #[error("unknown --rerun mode {0:?}: use off, save FILE, spawn, connect [URL] or serve [PORT]")]
    Unknown(String),
}

/// Why a recording could not be opened where its [`RerunMode`] says.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The `.rrd` file cannot be created.
    #[error("cannot save to {}: {message}", .path.display())]
    Save { path: std::path::PathBuf, message: String },
    /// The native viewer could not be started.
    #[error("cannot spawn the Rerun viewer (is `rerun` on the PATH? see README): {0}")]
    Spawn(String),
    /// `rerun --serve-web` could not be started.
    #[error("cannot start `rerun --serve-web` (install the viewer: pip install rerun-sdk==0.36.3): {0}")]
    Serve(std::io::Error),
    /// The viewer's address is not usable.
    #[error("cannot connect to the Rerun viewer: {0}")]
    Connect(String),
}

impl RerunMode {
    /// Parses `off`, `save FILE`, `spawn`, `connect [URL]`, `serve [PORT]`.
    pub fn parse(mode: &str, arg: Option<&str>) -> Result<RerunMode, RerunModeError> {
        match (mode, arg) {
            ("off", _) => Ok(RerunMode::Off),
            ("save", Some(p)) => Ok(RerunMode::Save(p.into())),
            ("save", None) => Err(RerunModeError::SaveWithoutFile),
            ("spawn", _) => Ok(RerunMode::Spawn),
            ("connect", url) => Ok(RerunMode::Connect(url.map(str::to_string))),
            ("serve", None) => Ok(RerunMode::Serve(None)),
            ("serve", Some(p)) => {
                p.parse().map(|p| RerunMode::Serve(Some(p))).map_err(|_| RerunModeError::NotAPort(p.to_string()))
            }
            (other, _) => Err(RerunModeError::Unknown(other.to_string())),
        }
    }
}

/// The viewer's memory limit for spawned viewers: oldest data is dropped
/// beyond it, so a long shift cannot exhaust the machine.
pub const VIEWER_MEMORY_LIMIT: &str = "25%";

/// How often a recording to a file cuts its chunks.
const FILE_FLUSH_TICK: std::time::Duration = std::time::Duration::from_secs(2);

/// How long closing a live recording waits for its viewer.
const LIVE_FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Height of the drawn arms' shoulders above their bases (mm).
const SHOULDER_MM: f32 = 450.0;

/// How far the close-ups magnify the part's error from the plan: 0.05 mm
/// shows as 5 mm.
pub const ERROR_MAGNIFICATION: f64 = 100.0;

/// Which layout a recording carries, so it can be sent again as parts arrive.
#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Cell,
    Solve { part: String },
    Fixed,
}

pub struct Recorder {
    pub(crate) rec: Option<rerun::RecordingStream>,
    /// Streamed to a viewer (spawn, connect, serve), not to a file.
    live: bool,
    kind: Kind,
    scene: CellScene,
    /// What the layout was last sent with: part boxes and who holds what.
    framing: Framing,
    /// (robot, part) pairs whose outline is drawn; cleared for a part when
    /// the geometry service announces a new version.
    parts_logged: HashSet<(String, String)>,
    /// Latest plans per part, to highlight the chosen rank.
    plans: HashMap<String, SolveReply>,
    /// Per robot: the (part, rank) of the planned fingers drawn in its close-up.
    plan_drawn: HashMap<String, (String, usize)>,
    /// Series entities whose style (colour, name, marker) is logged.
    styled: HashSet<String>,
    web_server: Option<std::process::Child>,
    /// Running spreads per (job, robot): O(1) memory however long the run.
    spreads: HashMap<(String, String), Spreads>,
    /// Messages that could not be decoded.
    pub rejected: u64,
    /// The file being written (`--rerun save`) and when the next one starts.
    files: Option<FileSet>,
    /// Everything logged static so far, per entity and component (the
    /// latest of each): a file that follows another gets it again, so that
    /// each file shows the cell on its own.
    statics: RefCell<BTreeMap<String, BTreeMap<String, rerun::SerializedComponentBatch>>>,
}

/// A recording to files `F.rrd`, `F-2.rrd`, ...: the next file starts when
/// a trial begins after `trials_per_file` trials in this one.
#[derive(Debug)]
struct FileSet {
    first: PathBuf,
    /// Files started so far (1: only `first`).
    started: u32,
    /// 0: never a next file.
    trials_per_file: usize,
    /// Trials this file holds, and the one the last message named.
    trials_in_file: usize,
    current_trial: Option<u64>,
}

/// The files a recording to `first` was written to, in order: `first`
/// (`F.rrd`), then `F-2.rrd`, `F-3.rrd`, ... as long as they exist
/// (`[monitor] trials_per_file` of cell.toml).
pub fn recording_files(first: &Path) -> Vec<PathBuf> {
    let mut files = vec![first.to_path_buf()];
    for n in 2.. {
        let next = nth_file(first, n);
        if !next.exists() {
            break;
        }
        files.push(next);
    }
    files
}

/// The `n`th file (from 1) of a recording to `first`: `F.rrd`, `F-2.rrd`, ...
fn nth_file(first: &Path, n: u32) -> PathBuf {
    if n <= 1 {
        return first.to_path_buf();
    }
    let stem = first.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match first.extension() {
        Some(ext) => format!("{stem}-{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{n}"),
    };
    first.with_file_name(name)
}

/// A pose error's six components by their entity names (mm, mrad).
pub(crate) fn axes(a: &rfa_shared::pose::PoseError6) -> [(&'static str, f64); 6] {
    [
        ("x_mm", a.x_mm),
        ("y_mm", a.y_mm),
        ("z_mm", a.z_mm),
        ("rx_mrad", a.rx_rad * 1e3),
        ("ry_mrad", a.ry_rad * 1e3),
        ("rz_mrad", a.rz_rad * 1e3),
    ]
}

fn f(v: f64) -> f32 {
    v as f32
}

/// Points of the part frame's plane as a closed strip at z = 0.
fn closed_strip(points: &[nalgebra::Point2<f64>]) -> Vec<[f32; 3]> {
    let mut s: Vec<[f32; 3]> = points.iter().map(|v| [f(v.x), f(v.y), 0.0]).collect();
    if let Some(first) = s.first().copied() {
        s.push(first);
    }
    s
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).unwrap_or(9876)
}

impl Recorder {
    /// A recording of one solve (`rfa solve --rerun`), laid out by
    /// [`layout::solve_layout`]; log it with [`Recorder::log_solve`].
    pub fn for_solve(mode: &RerunMode, part: &str) -> Result<Recorder, RecorderError> {
        let mut r = Self::open(mode, &format!("solve {part}"), None)?;
        r.kind = Kind::Solve { part: part.to_string() };
        r.send_layout();
        Ok(r)
    }

    /// A job's recording (the monitor's, `rfa replay`'s), laid out by
    /// [`layout::cell_layout`] around `scene`, which it draws first.
    pub fn new(mode: &RerunMode, cell: &str, scene: &CellScene) -> Result<Recorder, RecorderError> {
        let mut r = Self::open(mode, &format!("cell {cell}"), None)?;
        r.kind = Kind::Cell;
        r.scene = scene.clone();
        r.log_scene();
        r.send_layout();
        Ok(r)
    }

    /// A recording named `name`, sent where `mode` says, with a fixed
    /// `layout` (none: the caller sends one).
    pub(crate) fn open(mode: &RerunMode, name: &str, layout: Option<&Layout>) -> Result<Recorder, RecorderError> {
        let builder = rerun::RecordingStreamBuilder::new("rfa").recording_name(name);
        let mut web_server = None;
        let rec = match mode {
            RerunMode::Off => None,
            RerunMode::Save(path) => Some(
                // A file keeps an index entry per chunk in memory until its
                // footer is written: fewer, larger chunks keep a long run's
                // memory small (nobody watches a file live). The
                // RERUN_FLUSH_* variables still override.
                builder
                    .batcher_config(
                        rerun::log::ChunkBatcherConfig {
                            flush_tick: FILE_FLUSH_TICK,
                            flush_num_bytes: 8 * 1024 * 1024,
                            ..rerun::log::ChunkBatcherConfig::DEFAULT
                        }
                        .apply_env()
                        .unwrap_or_default(),
                    )
                    .save(path)
                    .map_err(|e| RecorderError::Save { path: path.clone(), message: e.to_string() })?,
            ),
            RerunMode::Spawn => {
                let opts = rerun::SpawnOptions { memory_limit: VIEWER_MEMORY_LIMIT.into(), ..Default::default() };
                Some(builder.spawn_opts(&opts).map_err(|e| RecorderError::Spawn(e.to_string()))?)
            }
            RerunMode::Connect(None) => {
                Some(builder.connect_grpc().map_err(|e| RecorderError::Connect(e.to_string()))?)
            }
            RerunMode::Connect(Some(url)) => {
                Some(builder.connect_grpc_opts(url.clone()).map_err(|e| RecorderError::Connect(e.to_string()))?)
            }
            RerunMode::Serve(web_port) => {
                let grpc = free_port();
                let web = web_port.unwrap_or(9090);
                use std::os::unix::process::CommandExt as _;
                // Its own process group: `rerun` may be a wrapper that starts
                // the real server as a child, and both must stop with us.
                let child = std::process::Command::new("rerun")
                    .process_group(0)
                    .args([
                        "--serve-web",
                        "--bind",
                        "127.0.0.1",
                        "--port",
                        &grpc.to_string(),
                        "--web-viewer-port",
                        &web.to_string(),
                    ])
                    .args(["--server-memory-limit", "1GiB"])
                    .stdin(std::process::Stdio::null())
                    .spawn()
                    .map_err(RecorderError::Serve)?;
                let url = format!("rerun+http://127.0.0.1:{grpc}/proxy");
                // The server needs a moment to bind; the SDK retries the
                // connection on its own, so no sleep here.
                eprintln!("Rerun web viewer: http://127.0.0.1:{web}/?url={}", url.replace('+', "%2B"));
                web_server = Some(child);
                Some(builder.connect_grpc_opts(url).map_err(|e| RecorderError::Connect(e.to_string()))?)
            }
        };
        let r = Recorder {
            rec,
            live: matches!(mode, RerunMode::Spawn | RerunMode::Connect(_) | RerunMode::Serve(_)),
            kind: Kind::Fixed,
            scene: CellScene::default(),
            framing: Framing::default(),
            parts_logged: HashSet::new(),
            plans: HashMap::new(),
            plan_drawn: HashMap::new(),
            styled: HashSet::new(),
            web_server,
            spreads: HashMap::new(),
            rejected: 0,
            files: match mode {
                RerunMode::Save(path) => Some(FileSet {
                    first: path.clone(),
                    started: 1,
                    trials_per_file: 0,
                    trials_in_file: 0,
                    current_trial: None,
                }),
                _ => None,
            },
            statics: RefCell::new(BTreeMap::new()),
        };
        if let Some(rec) = &r.rec {
            if let Some(layout) = layout {
                let _ = layout.send(rec);
            }
            let _ = r.log_static(rec, "cell", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
            let _ = r.log_static(rec, "plans", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        }
        Ok(r)
    }

    /// A recording to a file goes on in the next file (`F-2.rrd`, ...)
    /// after every `trials` trials (0: one file). Each file is closed with
    /// its footer and holds the cell, the layout and every part and plan
    /// drawn so far; the trials' data and series go to the file of their
    /// trial. Files share one recording id: a viewer given several merges
    /// them into one recording.
    pub fn rotate_files_every(&mut self, trials: usize) {
        if let Some(files) = &mut self.files {
            files.trials_per_file = trials;
        }
    }

    /// Logs `arch` static at `path`; a recording to files keeps it for the
    /// next file.
    fn log_static(
        &self,
        rec: &rerun::RecordingStream,
        path: impl Into<String>,
        arch: &impl rerun::AsComponents,
    ) -> rerun::RecordingStreamResult<()> {
        let path = path.into();
        if self.files.is_none() {
            return rec.log_static(path, arch);
        }
        let batches = arch.as_serialized_batches();
        let mut statics = self.statics.borrow_mut();
        let kept = statics.entry(path.clone()).or_default();
        for b in &batches {
            kept.insert(b.descriptor.component.to_string(), b.clone());
        }
        rec.log_static(path, &batches)
    }

    /// Sets the `trial` timeline; a message of a trial that would be one
    /// too many for the current file starts the next file first.
    fn at_trial(&mut self, rec: &rerun::RecordingStream, trial: u64) {
        if let Some(files) = &mut self.files {
            if files.current_trial != Some(trial) {
                files.current_trial = Some(trial);
                files.trials_in_file += 1;
                if files.trials_per_file > 0 && files.trials_in_file > files.trials_per_file {
                    files.trials_in_file = 1;
                    files.started += 1;
                    let next = nth_file(&files.first, files.started);
                    self.next_file(rec, &next);
                }
            }
        }
        rec.set_time_sequence("trial", trial as i64);
    }

    /// Closes the current file (its footer written) and goes on in `next`,
    /// with everything static logged so far and the layout. A file that
    /// cannot be created leaves the recording in the current one.
    fn next_file(&self, rec: &rerun::RecordingStream, next: &Path) {
        let sink = match rerun::sink::FileSink::new(next) {
            Ok(sink) => sink,
            Err(e) => {
                tracing::warn!(
                    "monitor: cannot start {}: {e}; the recording goes on in the current file",
                    next.display()
                );
                return;
            }
        };
        rec.set_sink(Box::new(sink));
        tracing::info!("monitor: the recording goes on in {}", next.display());
        // The closed file's index is freed now; its small blocks leave free
        // pages inside glibc's arenas, given back here (the large ones are
        // mappings of their own: `rfa`'s main fixes the mmap threshold).
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: malloc_trim only releases free memory of the allocator.
        unsafe {
            libc::malloc_trim(0);
        }
        for (path, batches) in self.statics.borrow().iter() {
            let _ = rec.log_static(path.clone(), &batches.values().cloned().collect::<Vec<_>>());
        }
        self.send_layout();
    }

    /// Sends this recording's layout as it stands: the cell's, framed on
    /// the parts known so far, or the solve's.
    fn send_layout(&self) {
        let Some(rec) = &self.rec else { return };
        let layout = match &self.kind {
            Kind::Cell => layout::cell_layout(&self.scene, &self.framing),
            Kind::Solve { part } => layout::solve_layout(part, self.framing.part_boxes.get(part)),
            Kind::Fixed => return,
        };
        if let Err(e) = layout.send(rec) {
            tracing::warn!("monitor: the viewer layout was not sent: {e}");
        }
    }

    /// The robot's colour index: its place in `cell.toml`.
    fn robot_index(&self, robot: &str) -> usize {
        self.scene.robots.iter().position(|(r, _)| r.as_str() == robot).unwrap_or_else(|| {
            // A robot the configuration does not name: a colour of its own, stable per name.
            self.scene.robots.len() + robot.bytes().map(|b| b as usize).sum::<usize>() % 2
        })
    }

    /// The bases, stations and joining poses, static under `cell/scene/`.
    fn log_scene(&self) {
        let Some(rec) = &self.rec else { return };
        for (i, (robot, base)) in self.scene.robots.iter().enumerate() {
            let path = format!("cell/scene/{robot}");
            let _ = self.log_static(rec, path.clone(), &transform(base));
            let _ = self.log_static(
                rec,
                format!("{path}/base"),
                &rerun::Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, 30.0]], [[110.0, 110.0, 30.0]])
                    .with_colors([palette::robot(i)])
                    .with_labels([robot.as_str()]),
            );
        }
        for (k, s) in self.scene.stations.iter().enumerate() {
            let colour =
                s.robot.as_ref().map(|r| palette::robot(self.robot_index(r.as_str()))).unwrap_or(palette::nominal());
            let path = format!("cell/scene/station_{k}");
            let _ = self.log_static(rec, path.clone(), &transform(&s.pose_world));
            let h = crate::scene::STATION_HALF_MM as f32;
            let _ = self.log_static(
                rec,
                format!("{path}/table"),
                &rerun::Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, -4.0]], [[h, h, 2.0]])
                    .with_colors([colour])
                    .with_fill_mode(rerun::components::FillMode::MajorWireframe)
                    .with_labels([s.label.as_str()]),
            );
        }
        for (k, j) in self.scene.joining.iter().enumerate() {
            let path = format!("cell/scene/joining_{k}");
            let _ = self.log_static(rec, path.clone(), &transform(&j.pose_world));
            let _ = self.log_static(
                rec,
                format!("{path}/zone"),
                &rerun::Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, 0.0]], [[130.0, 130.0, 40.0]])
                    .with_colors([palette::joining()])
                    .with_fill_mode(rerun::components::FillMode::MajorWireframe)
                    .with_labels([j.label.as_str()]),
            );
        }
    }

    pub fn is_on(&self) -> bool {
        self.rec.is_some()
    }

    /// Flushes and closes the recording (an `.rrd` gets its footer here).
    /// A served web viewer keeps running until this process ends.
    pub fn close(&mut self) {
        if let Some(rec) = self.rec.take() {
            if self.live {
                // A viewer that is gone (or never came) must not keep the
                // cell from exiting: the SDK would wait for it forever.
                if let Err(e) = rec.flush_with_timeout(LIVE_FLUSH_TIMEOUT) {
                    tracing::warn!(
                        "the Rerun viewer did not take the end of the recording within {} s ({e}); \
                         what it has not received is dropped",
                        LIVE_FLUSH_TIMEOUT.as_secs()
                    );
                    std::mem::forget(rec);
                }
            } else {
                let _ = rec.flush_blocking();
                drop(rec);
            }
        }
        if let Some(mut child) = self.web_server.take() {
            let _ = std::process::Command::new("kill").args(["-KILL", "--", &format!("-{}", child.id())]).status();
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Whether the part outline for (robot, part) still needs logging.
    pub fn needs_part(&self, robot: &str, part: &str) -> bool {
        self.rec.is_some() && !self.parts_logged.contains(&(robot.to_string(), part.to_string()))
    }

    /// Draws `part` in `robot`'s gripper: its outline as it really lies
    /// (`part/edges`, the robot's colour; `part/sheet`), where the plan puts
    /// it (`nominal/edges`, grey) and its error magnified
    /// (`magnified/edges`, magenta); and in the plans view (`plans/<part>/part`).
    /// The close-ups' cameras are framed on it (the layout is sent again
    /// when a part's box is new).
    pub fn log_part(&mut self, robot: &str, part: &PartModel) {
        let Some(rec) = self.rec.clone() else { return };
        self.parts_logged.insert((robot.to_string(), part.id.to_string()));
        let strips: Vec<Vec<[f32; 3]>> = part
            .loops
            .iter()
            .map(|l| {
                // Bent parts: each vertex at its sheet height.
                let z = |i: usize| l.sheet_height_mm.get(i).copied().unwrap_or(0.0);
                let mut s: Vec<[f32; 3]> =
                    l.vertices_mm.iter().enumerate().map(|(i, v)| [f(v.x), f(v.y), f(z(i))]).collect();
                s.push(s[0]);
                s
            })
            .collect();
        let colour = palette::robot(self.robot_index(robot));
        let gripper = format!("cell/{robot}/gripper");
        let _ = self.log_static(
            &rec,
            format!("{gripper}/part/edges"),
            &rerun::LineStrips3D::new(strips.clone()).with_radii([0.3f32]).with_colors([colour]),
        );
        if let Some(mesh) = sheet_mesh(part) {
            let _ = self.log_static(&rec, format!("{gripper}/part/sheet"), &mesh);
        }
        let _ = self.log_static(
            &rec,
            format!("{gripper}/nominal/edges"),
            &rerun::LineStrips3D::new(strips.clone()).with_radii([0.2f32]).with_colors([palette::nominal()]),
        );
        let _ = self.log_static(
            &rec,
            format!("{gripper}/magnified/edges"),
            &rerun::LineStrips3D::new(strips.clone()).with_radii([0.25f32]).with_colors([palette::magnified_error()]),
        );
        let _ = self.log_static(
            &rec,
            format!("plans/{}/part", part.id),
            &rerun::LineStrips3D::new(strips).with_colors([palette::nominal()]).with_radii([0.3f32]),
        );
        let Some(b) = outline_box(part) else { return };
        if self.framing.frame(robot, part.id.as_str(), Some(b)) {
            self.send_layout();
        }
    }

    /// Dispatches one bus message by its key. Returns the (robot, part) a
    /// state message names, so the adapter can fetch the part's outline.
    pub fn handle(&mut self, key: &str, payload: &[u8]) -> Option<(String, String)> {
        let rec = self.rec.clone()?;
        let topic = keys::parse(key).map(|(_, t)| t).unwrap_or(keys::Topic::Other);
        let bad = |this: &mut Self, what: &str, e: String| {
            this.rejected += 1;
            let _ = rec.log(
                "log/errors",
                &rerun::TextLog::new(format!("unreadable {what} on {key}: {e}")).with_level(rerun::TextLogLevel::WARN),
            );
        };
        match topic {
            keys::Topic::RobotState { .. } => match serde_json::from_slice::<RobotState>(payload) {
                Ok(s) => {
                    self.log_state(&rec, &s);
                    return s.part.map(|p| (s.robot.to_string(), p.to_string()));
                }
                Err(e) => bad(self, "robot state", e.to_string()),
            },
            keys::Topic::GripperContacts { .. } => match serde_json::from_slice::<ContactsMsg>(payload) {
                Ok(c) => self.log_contacts(&rec, &c),
                Err(e) => bad(self, "contacts", e.to_string()),
            },
            keys::Topic::Result { .. } => {
                let grasps = match serde_json::from_slice::<TrialResult>(payload) {
                    Ok(r) => vec![r],
                    Err(e) => match serde_json::from_slice::<AssemblyTrialResult>(payload) {
                        Ok(a) => {
                            self.at_trial(&rec, a.trial as u64);
                            if a.accepted {
                                self.point(
                                    &rec,
                                    "errors/assembly_mm",
                                    "",
                                    "B on A, compensated",
                                    0,
                                    a.assembly_error_mm,
                                );
                                self.point(
                                    &rec,
                                    "errors/assembly_uncompensated_mm",
                                    "",
                                    "B on A, uncompensated",
                                    3,
                                    a.uncompensated_error_mm,
                                );
                            } else {
                                let _ = rec.log(
                                    "log/errors",
                                    &rerun::TextLog::new(format!(
                                        "assembly {} rejected: {}",
                                        a.trial,
                                        a.reason.clone().unwrap_or_default()
                                    ))
                                    .with_level(rerun::TextLogLevel::ERROR),
                                );
                            }
                            let _ = rec
                                .log("cycle/assembly_simulated_motion_s", &rerun::Scalars::new([a.simulated_motion_s]));
                            a.grasps
                        }
                        Err(_) => {
                            bad(self, "trial result", e.to_string());
                            Vec::new()
                        }
                    },
                };
                for r in grasps {
                    self.log_result(&rec, &r);
                    let s = self.spreads.entry((r.job.to_string(), r.robot.to_string())).or_default();
                    s.add(&r);
                    let robot = r.robot.as_str();
                    for (i, (name, v)) in s.current().into_iter().flatten().enumerate() {
                        self.point(
                            &rec,
                            &format!("errors/{robot}/spread/{name}"),
                            robot,
                            &format!("{robot} {name}"),
                            i,
                            v,
                        );
                    }
                }
            }
            keys::Topic::GraspPlans { .. } => match serde_json::from_slice::<SolveReply>(payload) {
                Ok(p) => {
                    self.log_plans(&rec, &p, None);
                    self.plans.insert(p.part.to_string(), p);
                }
                Err(e) => bad(self, "grasp plans", e.to_string()),
            },
            keys::Topic::SequencerStatus => match serde_json::from_slice::<StatusMsg>(payload) {
                Ok(s) => {
                    let level = if s.state == rfa_shared::msg::JobState::Failed {
                        rerun::TextLogLevel::ERROR
                    } else {
                        rerun::TextLogLevel::INFO
                    };
                    if let Some(t) = s.trial {
                        self.at_trial(&rec, t as u64);
                    }
                    let _ = rec.log(
                        "log/sequencer",
                        &rerun::TextLog::new(format!("[{}] {} {}", s.job, s.state, s.detail)).with_level(level),
                    );
                    let _ = rec.log("status/job", &rerun::TextDocument::from_markdown(status_markdown(&s)));
                    if s.state == rfa_shared::msg::JobState::Failed {
                        let _ = rec.log(
                            "log/errors",
                            &rerun::TextLog::new(format!("job {}: {}", s.job, s.detail))
                                .with_level(rerun::TextLogLevel::ERROR),
                        );
                    }
                    if let Some(rank) = s.grasp_rank {
                        let plans: Vec<SolveReply> = self.plans.values().cloned().collect();
                        for p in plans {
                            self.log_plans(&rec, &p, Some(rank));
                        }
                    }
                }
                Err(e) => bad(self, "status", e.to_string()),
            },
            keys::Topic::GeometryEvents => {
                let text = String::from_utf8_lossy(payload).into_owned();
                // A re-imported part is drawn again at its next state message.
                if let Ok(v) = serde_json::from_slice::<serde_json::Value>(payload) {
                    if let Some(p) = v.get("part").and_then(|p| p.as_str()) {
                        self.parts_logged.retain(|(_, part)| part != p);
                    }
                }
                let _ = rec.log("log/geometry", &rerun::TextLog::new(text));
            }
            _ => {}
        }
        None
    }

    /// An offline solve (`rfa solve --rerun`): the part's loops, the
    /// curves the finger centres may follow (`centre_curves_mm`, closed
    /// polylines), and the grasps found, rank 1 as the chosen one, under
    /// `plans/<part>` (`docs/monitoring.md`).
    pub fn log_solve(&mut self, part: &PartModel, reply: &SolveReply, centre_curves_mm: &[Vec<nalgebra::Point2<f64>>]) {
        let Some(rec) = self.rec.clone() else { return };
        let base = format!("plans/{}", part.id);
        let loops: Vec<Vec<[f32; 3]>> = part.loops.iter().map(|l| closed_strip(&l.vertices_mm)).collect();
        let _ = self.log_static(
            &rec,
            format!("{base}/part"),
            &rerun::LineStrips3D::new(loops).with_colors([rerun::Color::from_rgb(150, 150, 150)]).with_radii([0.3f32]),
        );
        let curves: Vec<Vec<[f32; 3]>> = centre_curves_mm.iter().map(|c| closed_strip(c)).collect();
        let _ = self.log_static(
            &rec,
            format!("{base}/centre_curves"),
            &rerun::LineStrips3D::new(curves).with_colors([rerun::Color::from_rgb(90, 170, 90)]).with_radii([0.12f32]),
        );
        self.log_plans(&rec, reply, reply.grasps.first().map(|g| g.rank));
        if let Some(b) = outline_box(part) {
            self.framing.part_boxes.insert(part.id.to_string(), b);
            self.send_layout();
        }
    }

    /// Plans are static: they belong to a part version, not to a trial, so
    /// they show on every timeline; a new solve replaces them. The chosen
    /// grasp is bold and labelled, the other candidates faint and
    /// unlabelled (labels would overlap), the rejected ones labelled with
    /// why, in an entity the layouts hide until a person switches it on.
    fn log_plans(&self, rec: &rerun::RecordingStream, p: &SolveReply, chosen: Option<usize>) {
        let strips: Vec<Vec<[f32; 3]>> = p
            .grasps
            .iter()
            .filter(|g| Some(g.rank) != chosen)
            .map(|g| closed_strip(&g.fingers.iter().map(|fp| fp.centre_mm).collect::<Vec<_>>()))
            .collect();
        let base = format!("plans/{}", p.part);
        let _ = self.log_static(
            rec,
            format!("{base}/candidates"),
            &rerun::LineStrips3D::new(strips).with_colors([palette::candidate()]).with_radii([0.15f32]),
        );
        let contacts: Vec<[f32; 3]> = p
            .grasps
            .iter()
            .filter(|g| Some(g.rank) == chosen)
            .flat_map(|g| g.fingers.iter().flat_map(|fp| fp.contacts_mm.iter().map(|c| [f(c.x), f(c.y), 0.0])))
            .collect();
        let _ = self.log_static(
            rec,
            format!("{base}/contacts"),
            &rerun::Points3D::new(contacts).with_radii([0.6f32]).with_colors([palette::chosen()]),
        );
        if let Some(g) = chosen.and_then(|r| p.grasps.iter().find(|g| g.rank == r)) {
            let s = closed_strip(&g.fingers.iter().map(|fp| fp.centre_mm).collect::<Vec<_>>());
            let predicted = g
                .prediction
                .as_ref()
                .map(|pr| format!(", predicted 99 % error {:.3} mm", pr.error_p99_mm))
                .unwrap_or_default();
            let _ = self.log_static(
                rec,
                format!("{base}/chosen"),
                &rerun::LineStrips3D::new([s])
                    .with_colors([palette::chosen()])
                    .with_radii([0.6f32])
                    .with_labels([format!("chosen #{}: {:.1} mm{predicted}", g.rank, g.perimeter_mm)]),
            );
        }
        if !p.rejected.is_empty() {
            let strips: Vec<Vec<[f32; 3]>> = p.rejected.iter().map(|r| closed_strip(&r.centres_mm)).collect();
            let labels: Vec<String> =
                p.rejected.iter().map(|r| format!("rejected: {} ({:.1} mm)", r.reason, r.perimeter_mm)).collect();
            let _ = self.log_static(
                rec,
                format!("{base}/rejected"),
                &rerun::LineStrips3D::new(strips)
                    .with_colors([palette::rejected()])
                    .with_labels(labels)
                    .with_radii([0.15f32]),
            );
        }
    }

    fn log_state(&mut self, rec: &rerun::RecordingStream, s: &RobotState) {
        self.at_trial(rec, s.trial as u64);
        rec.set_duration_secs("sim_time", s.simulated_time_s);
        let robot = s.robot.as_str();
        let colour = palette::robot(self.robot_index(robot));
        // Transform tree: base in the world, tool in the base, fingers and
        // part in the tool frame.
        let tool_in_base = s.base_pose_world.inverse() * s.tool_pose_world;
        let _ = rec.log(format!("cell/{robot}"), &transform(&s.base_pose_world));
        let _ = rec.log(format!("cell/{robot}/gripper"), &transform(&tool_in_base));
        // The arm, as a line from the base's shoulder to the tool: enough to
        // see which robot holds what and where.
        let t = tool_in_base.translation.vector;
        let _ = rec.log(
            format!("cell/{robot}/arm"),
            &rerun::LineStrips3D::new([[[0.0, 0.0, 60.0], [0.0, 0.0, SHOULDER_MM], [f(t.x), f(t.y), f(t.z) + 40.0]]])
                .with_radii([6.0f32])
                .with_colors([colour]),
        );
        for (i, (c, locked)) in s.finger_centres_mm.iter().zip(&s.fingers_locked).enumerate() {
            let state = palette::finger(*locked);
            let path = format!("cell/{robot}/gripper/finger_{i}");
            let _ = rec.log(path.clone(), &rerun::Transform3D::from_translation([f(c.x), f(c.y), f(c.z)]));
            // The groove (at the sheet) and the finger body above it.
            let g = f(s.groove_height_mm);
            let r = f(s.finger_radius_mm);
            let _ = rec.log(
                format!("{path}/body"),
                &rerun::Cylinders3D::from_lengths_and_radii([g, 15.0], [r, r + 1.5])
                    .with_centers([[0.0, 0.0, 0.0], [0.0, 0.0, g / 2.0 + 7.5]])
                    .with_colors([state, palette::finger_body()]),
            );
        }
        let colors: Vec<rerun::Color> = s.fingers_locked.iter().map(|l| palette::finger(*l)).collect();
        let _ = rec.log(
            format!("cell/{robot}/gripper/fingers"),
            &rerun::Points3D::new(s.finger_centres_mm.iter().map(|p| [f(p.x), f(p.y), f(p.z)]))
                .with_radii([f(s.finger_radius_mm)])
                .with_colors(colors),
        );
        log_part_in_gripper(rec, robot, &s.part_in_gripper, s.planned_part_in_gripper.as_ref());
        if let (Some(part), Some(rank)) = (&s.part, s.grasp_rank) {
            let drawn = (part.to_string(), rank);
            if self.plan_drawn.get(robot) != Some(&drawn) {
                if let Some(plan) = self.plans.get(part.as_str()).cloned() {
                    self.log_plans(rec, &plan, Some(rank));
                    if let Some(g) = plan.grasps.iter().find(|g| g.rank == rank) {
                        // The planned finger centres, in the planned part frame.
                        let _ = self.log_static(
                            rec,
                            format!("cell/{robot}/gripper/nominal/planned_fingers"),
                            &rerun::Points3D::new(
                                g.fingers.iter().map(|fp| [f(fp.centre_mm.x), f(fp.centre_mm.y), 0.0]),
                            )
                            .with_radii([f(g.finger_radius_mm)])
                            .with_colors([palette::nominal()]),
                        );
                    }
                    self.plan_drawn.insert(robot.to_string(), drawn);
                }
            }
        }
        if let Some(part) = &s.part {
            if self.framing.frame(robot, part.as_str(), None) {
                self.send_layout();
            }
        }
    }

    fn log_contacts(&mut self, rec: &rerun::RecordingStream, c: &ContactsMsg) {
        self.at_trial(rec, c.trial as u64);
        rec.set_duration_secs("sim_time", c.simulated_time_s);
        log_contact_set(rec, c.robot.as_str(), &c.contacts);
    }

    /// Logs one per-trial value at `path`, styled once: points in the
    /// robot's colour (a value per trial, not a curve), `marker` telling
    /// apart the axes of one robot, `name` in the legend.
    pub(crate) fn point(
        &mut self,
        rec: &rerun::RecordingStream,
        path: &str,
        robot: &str,
        name: &str,
        marker: usize,
        v: f64,
    ) {
        if self.styled.insert(path.to_string()) {
            const MARKERS: [rerun::components::MarkerShape; 4] = [
                rerun::components::MarkerShape::Circle,
                rerun::components::MarkerShape::Diamond,
                rerun::components::MarkerShape::Square,
                rerun::components::MarkerShape::Cross,
            ];
            let colour = match robot {
                "" => palette::nominal(),
                r => palette::robot(self.robot_index(r)),
            };
            let _ = self.log_static(
                rec,
                path,
                &rerun::SeriesPoints::new()
                    .with_colors([colour])
                    .with_names([name])
                    .with_markers([MARKERS[marker % MARKERS.len()]])
                    .with_marker_sizes([3.0]),
            );
        }
        let _ = rec.log(path, &rerun::Scalars::new([v]));
    }

    fn log_result(&mut self, rec: &rerun::RecordingStream, r: &TrialResult) {
        self.at_trial(rec, r.trial as u64);
        let robot = r.robot.as_str();
        for (i, (name, v)) in axes(&r.after).into_iter().enumerate() {
            self.point(rec, &format!("errors/{robot}/after/{name}"), robot, &format!("{robot} {name}"), i % 3, v);
        }
        let b = r.before;
        let before = (b.x_mm.powi(2) + b.y_mm.powi(2)).sqrt();
        self.point(rec, &format!("errors/{robot}/before_mm"), robot, &format!("{robot} in-plane"), 0, before);
        self.point(
            rec,
            &format!("errors/{robot}/final_mm"),
            robot,
            &format!("{robot} largest outline error"),
            0,
            r.final_error_mm,
        );
        let _ = rec.log(format!("cycle/{robot}/simulated_motion_s"), &rerun::Scalars::new([r.simulated_time_s]));
        let _ = rec.log(format!("cycle/{robot}/compute_s"), &rerun::Scalars::new([r.compute_time_s]));
        let _ = rec.log(
            format!("trials/{}/final_contacts", r.robot),
            &rerun::Points3D::new(contact_points(&r.contacts)).with_radii([0.4f32]),
        );
        let _ = rec.log(format!("trials/{}/final_part_pose", r.robot), &transform(&r.part_in_gripper_final));
        // The end state in the close-ups too (a replayed journal has no live
        // states): the nominal is the final pose less the After error
        // (`PoseError6::as_pose`: actual = nominal * error).
        let nominal = r.part_in_gripper_final * r.after.as_pose().inverse();
        log_part_in_gripper(rec, robot, &r.part_in_gripper_final, Some(&nominal));
        log_contact_set(rec, robot, &r.contacts);
        if !r.held {
            let _ = rec.log(
                "log/errors",
                &rerun::TextLog::new(format!("trial {} ({robot}): {}", r.trial, r.reason.clone().unwrap_or_default()))
                    .with_level(rerun::TextLogLevel::ERROR),
            );
        }
    }
}

/// The job's state machine as a person reads it: where the job is now
/// (bold) among the steps of a trial, and why.
fn status_markdown(s: &StatusMsg) -> String {
    use rfa_shared::msg::JobState as S;
    const STEPS: [S; 12] = [
        S::CheckingServices,
        S::FetchingPart,
        S::Solving,
        S::GraspChosen,
        S::Grasping,
        S::Measuring,
        S::Estimating,
        S::Presenting,
        S::Verifying,
        S::Joining,
        S::Releasing,
        S::Done,
    ];
    let steps: Vec<String> =
        STEPS.iter().map(|step| if *step == s.state { format!("**▶ {step}**") } else { step.to_string() }).collect();
    let trial = s.trial.map(|t| format!(", trial {t}")).unwrap_or_default();
    let aside = if STEPS.contains(&s.state) { String::new() } else { format!("\n\n**{}**", s.state) };
    format!("### job {}{trial}\n\n{}{aside}\n\n{}", s.job, steps.join(" → "), s.detail)
}

/// Running standard deviations of the per-trial errors (Welford).
#[derive(Default)]
pub(crate) struct Spreads {
    n: u64,
    stats: [(f64, f64); 5],
}

impl Spreads {
    const NAMES: [&'static str; 5] = ["before_x_mm", "before_y_mm", "after_x_mm", "after_y_mm", "after_rz_mrad"];
    /// The names of the spreads in mm, and in mrad (one plot per unit).
    pub(crate) const MM: [&'static str; 4] = ["before_x_mm", "before_y_mm", "after_x_mm", "after_y_mm"];
    pub(crate) const MRAD: [&'static str; 1] = ["after_rz_mrad"];

    fn add(&mut self, r: &TrialResult) {
        self.n += 1;
        let values = [r.before.x_mm, r.before.y_mm, r.after.x_mm, r.after.y_mm, r.after.rz_rad * 1e3];
        for (s, v) in self.stats.iter_mut().zip(values) {
            let delta = v - s.0;
            s.0 += delta / self.n as f64;
            s.1 += delta * (v - s.0);
        }
    }

    /// The sample standard deviations so far, by name; none before two trials.
    fn current(&self) -> Option<[(&'static str, f64); 5]> {
        (self.n >= 2).then(|| {
            let mut out = [("", 0.0); 5];
            for (o, (name, s)) in out.iter_mut().zip(Self::NAMES.iter().zip(self.stats)) {
                *o = (*name, (s.1 / (self.n - 1) as f64).sqrt());
            }
            out
        })
    }
}

/// The sheet as a triangle mesh (outline with holes): at z = 0 for flat
/// parts, at the vertices' sheet heights for bent ones.
pub fn sheet_mesh(part: &PartModel) -> Option<rerun::Mesh3D> {
    let mut coords: Vec<f64> = Vec::new();
    let mut heights: Vec<f64> = Vec::new();
    let mut holes: Vec<usize> = Vec::new();
    for (i, l) in part.loops.iter().enumerate() {
        if i > 0 {
            holes.push(coords.len() / 2);
        }
        for (k, v) in l.vertices_mm.iter().enumerate() {
            coords.push(v.x);
            coords.push(v.y);
            heights.push(l.sheet_height_mm.get(k).copied().unwrap_or(0.0));
        }
    }
    let tris = earcutr::earcut(&coords, &holes, 2).ok()?;
    // Bent parts: the mesh follows the loops' sheet heights (a triangle
    // across a bend is flat between its corners).
    let positions: Vec<[f32; 3]> = coords.chunks(2).zip(&heights).map(|(c, h)| [f(c[0]), f(c[1]), f(*h)]).collect();
    let triangles: Vec<[u32; 3]> = tris.chunks(3).map(|t| [t[0] as u32, t[1] as u32, t[2] as u32]).collect();
    Some(
        rerun::Mesh3D::new(positions)
            .with_triangle_indices(triangles)
            .with_albedo_factor(rerun::Rgba32::from_unmultiplied_rgba(170, 180, 195, 200)),
    )
}

fn contact_points(contacts: &[rfa_shared::msg::ContactReport]) -> Vec<[f32; 3]> {
    contacts.iter().map(|k| [f(k.point_mm.x), f(k.point_mm.y), f(k.point_mm.z)]).collect()
}

/// A robot's contacts in its gripper frame: points, and the normal forces
/// as arrows, 1 mm per newton so they read off the grid.
fn log_contact_set(rec: &rerun::RecordingStream, robot: &str, contacts: &[rfa_shared::msg::ContactReport]) {
    let pts = contact_points(contacts);
    let vecs: Vec<[f32; 3]> = contacts
        .iter()
        .map(|k| [f(k.normal.x * k.force_n), f(k.normal.y * k.force_n), f(k.normal.z * k.force_n)])
        .collect();
    let _ = rec
        .log(format!("cell/{robot}/gripper/contacts/points"), &rerun::Points3D::new(pts.clone()).with_radii([0.4f32]));
    let _ = rec.log(
        format!("cell/{robot}/gripper/contacts/normals"),
        &rerun::Arrows3D::from_vectors(vecs).with_origins(pts).with_colors([palette::force()]).with_radii([0.25f32]),
    );
}

/// Where the part lies in `robot`'s gripper (`part`), where the plan puts
/// it (`nominal`) and its error from the plan magnified (`magnified`).
fn log_part_in_gripper(
    rec: &rerun::RecordingStream,
    robot: &str,
    part_in_gripper: &nalgebra::Isometry3<f64>,
    nominal: Option<&nalgebra::Isometry3<f64>>,
) {
    let _ = rec.log(format!("cell/{robot}/gripper/part"), &transform(part_in_gripper));
    if let Some(nominal) = nominal {
        let _ = rec.log(format!("cell/{robot}/gripper/nominal"), &transform(nominal));
        // The error from the plan, in the plan's frame, scaled up.
        let e = nominal.inverse() * part_in_gripper;
        let k = ERROR_MAGNIFICATION;
        let magnified = nalgebra::Isometry3::new(e.translation.vector * k, e.rotation.scaled_axis() * k);
        let _ = rec.log(format!("cell/{robot}/gripper/magnified"), &transform(&(nominal * magnified)));
    }
}

/// The box of a part's outer loop in its frame (mm).
fn outline_box(part: &PartModel) -> Option<layout::PartBox> {
    let outer = part.loops.first()?;
    Some(outer.vertices_mm.iter().fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, v| {
        [b[0].min(v.x), b[1].min(v.y), b[2].max(v.x), b[3].max(v.y)]
    }))
}

fn transform(p: &nalgebra::Isometry3<f64>) -> rerun::Transform3D {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    rerun::Transform3D::from_translation_rotation(
        [f(t.x), f(t.y), f(t.z)],
        rerun::Quaternion::from_xyzw([f(q.i), f(q.j), f(q.k), f(q.w)]),
    )
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_with_clear_errors() {
        assert_eq!(RerunMode::parse("save", Some("a.rrd")), Ok(RerunMode::Save("a.rrd".into())));
        assert!(RerunMode::parse("save", None).unwrap_err().to_string().contains("needs a file"));
        assert_eq!(RerunMode::parse("serve", Some("9091")), Ok(RerunMode::Serve(Some(9091))));
        assert!(RerunMode::parse("bogus", None).unwrap_err().to_string().contains("unknown"));
    }

    #[test]
    fn malformed_messages_are_counted_not_fatal() {
        let dir = std::env::temp_dir().join(format!("rfa-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut r = Recorder::new(&RerunMode::Save(dir.join("t.rrd")), "t", &CellScene::default()).unwrap();
        r.handle("rfa/v1/t/robot/robot-a/state", b"{garbage");
        r.handle("rfa/v1/t/results/j/0", b"[]");
        r.handle("rfa/v1/t/unknown/x", b"whatever");
        assert_eq!(r.rejected, 2);
        r.close();
        assert!(std::fs::metadata(dir.join("t.rrd")).unwrap().len() > 0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_recording_to_files_goes_on_in_the_next_file_every_n_trials_and_each_file_shows_the_cell() {
        use crate::property_tests::{robot_state, trial_result};
        let dir = std::env::temp_dir().join(format!("rfa-rec-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = dir.join("run.rrd");
        let robot = rfa_shared::ids::RobotId::new("robot-a").unwrap();
        let scene = CellScene { robots: vec![(robot, nalgebra::Isometry3::identity())], ..CellScene::default() };
        let mut r = Recorder::new(&RerunMode::Save(first.clone()), "t", &scene).unwrap();
        r.rotate_files_every(2);
        for trial in 0..5u64 {
            r.handle("rfa/v1/t/robot/robot-a/state", robot_state(trial, 1.0, 3).to_string().as_bytes());
            r.handle(&format!("rfa/v1/t/results/j/{trial}"), trial_result(trial, 1.0, 3).to_string().as_bytes());
        }
        r.close();
        let files = recording_files(&first);
        let names: Vec<String> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["run.rrd", "run-2.rrd", "run-3.rrd"]);
        for (file, want) in files.iter().zip([vec![0, 1], vec![2, 3], vec![4]]) {
            let trials: std::collections::BTreeSet<i64> = crate::readback::trials_with(file, "Transform3D:translation")
                .unwrap()
                .into_values()
                .flatten()
                .collect();
            assert_eq!(trials.into_iter().collect::<Vec<_>>(), want, "{}", file.display());
            let entities = crate::readback::entities_with_data(file).unwrap();
            assert!(
                entities.contains("/cell/scene/robot-a"),
                "{}: the cell's scene missing: {entities:?}",
                file.display()
            );
            let views = crate::readback::views(file).unwrap();
            assert!(
                views.iter().any(|v| v.name.starts_with("Cell (world")),
                "{}: no layout: {views:?}",
                file.display()
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
