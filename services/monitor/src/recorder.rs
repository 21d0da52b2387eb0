//! Cell messages → Rerun.
//!
//! Entity tree (see `docs/monitoring.md`):
//! - `cell/<robot>/gripper`: Transform3D, the tool pose in the world;
//! - `cell/<robot>/gripper/fingers`: Points3D, finger centres (radius =
//!   finger radius), green when locked;
//! - `cell/<robot>/gripper/part`: Transform3D, the part pose in the gripper;
//! - `cell/<robot>/gripper/part/edges`: LineStrips3D, the part's loops;
//! - `cell/<robot>/gripper/contacts/points` and `.../normals`: Points3D and
//!   Arrows3D (length ∝ force);
//! - `errors/<axis>`: Scalars per trial (after-grasp error, mm or mrad);
//! - `errors/final_mm`, `errors/before_mm`: Scalars per trial;
//! - `log/sequencer`, `log/errors`: TextLog.
//!
//! Timelines: `trial` (sequence) and `sim_time` (seconds of simulated motion).

use rfa_shared::msg::{ContactsMsg, RobotState, StatusMsg, TrialResult};
use rfa_shared::part::PartModel;
use std::collections::HashSet;

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum RerunMode {
    Off,
    /// Write an `.rrd` file (closed with its footer when the recorder drops).
    Save(std::path::PathBuf),
    /// Start a local viewer (`rerun` on the PATH).
    Spawn,
    /// Stream to a running viewer (default `rerun+http://127.0.0.1:9876/proxy`).
    Connect(Option<String>),
}

impl RerunMode {
    /// Parses `off`, `save FILE`, `spawn`, `connect [URL]` as given on the
    /// command line (mode, then optional argument).
    pub fn parse(mode: &str, arg: Option<&str>) -> Result<RerunMode, String> {
        match (mode, arg) {
            ("off", _) => Ok(RerunMode::Off),
            ("save", Some(p)) => Ok(RerunMode::Save(p.into())),
            ("save", None) => Err("--rerun save needs a file: --rerun save out.rrd".into()),
            ("spawn", _) => Ok(RerunMode::Spawn),
            ("connect", url) => Ok(RerunMode::Connect(url.map(str::to_string))),
            ("serve", _) => Err("--rerun serve is not built into this binary yet; use --rerun connect with `rerun --serve-web`".into()),
            (other, _) => Err(format!("unknown --rerun mode {other:?}: use off, save FILE, spawn or connect [URL]")),
        }
    }
}

pub struct Recorder {
    rec: Option<rerun::RecordingStream>,
    /// (robot, part) pairs whose outline is drawn; cleared for a part when
    /// the geometry service announces a new version.
    parts_logged: HashSet<(String, String)>,
    /// Messages that could not be decoded (kept for tests and the log).
    pub rejected: u64,
}

fn f(v: f64) -> f32 {
    v as f32
}

impl Recorder {
    pub fn new(mode: &RerunMode, cell: &str) -> Result<Recorder, String> {
        let builder = rerun::RecordingStreamBuilder::new("rfa").recording_name(format!("cell {cell}"));
        let rec = match mode {
            RerunMode::Off => None,
            RerunMode::Save(path) => Some(builder.save(path).map_err(|e| format!("cannot save to {}: {e}", path.display()))?),
            RerunMode::Spawn => Some(builder.spawn().map_err(|e| format!("cannot spawn the Rerun viewer (is `rerun` on the PATH? see README): {e}"))?),
            RerunMode::Connect(None) => Some(builder.connect_grpc().map_err(|e| e.to_string())?),
            RerunMode::Connect(Some(url)) => Some(builder.connect_grpc_opts(url.clone()).map_err(|e| e.to_string())?),
        };
        let r = Recorder { rec, parts_logged: HashSet::new(), rejected: 0 };
        if let Some(rec) = &r.rec {
            let _ = rec.log_static("cell", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        }
        Ok(r)
    }

    pub fn is_on(&self) -> bool {
        self.rec.is_some()
    }

    /// Flushes and closes the recording (an `.rrd` gets its footer here).
    pub fn close(&mut self) {
        if let Some(rec) = self.rec.take() {
            let _ = rec.flush_blocking();
            drop(rec);
        }
    }

    /// Whether the part outline for (robot, part, version) still needs logging.
    pub fn needs_part(&self, robot: &str, part: &str) -> bool {
        self.rec.is_some() && !self.parts_logged.contains(&(robot.to_string(), part.to_string()))
    }

    pub fn log_part(&mut self, robot: &str, part: &PartModel) {
        let Some(rec) = &self.rec else { return };
        self.parts_logged.insert((robot.to_string(), part.id.to_string()));
        let strips: Vec<Vec<[f32; 3]>> = part
            .loops
            .iter()
            .map(|l| {
                let mut s: Vec<[f32; 3]> = l.vertices_mm.iter().map(|v| [f(v.x), f(v.y), 0.0]).collect();
                s.push(s[0]);
                s
            })
            .collect();
        let _ = rec.log_static(
            format!("cell/{robot}/gripper/part/edges"),
            &rerun::LineStrips3D::new(strips).with_radii([0.3f32]),
        );
    }

    /// Dispatches one bus message by its key. Returns the part id a state
    /// message names (so the adapter can fetch its outline).
    pub fn handle(&mut self, key: &str, payload: &[u8]) -> Option<(String, String)> {
        let Some(rec) = self.rec.clone() else { return None };
        let chunks: Vec<&str> = key.split('/').collect();
        // rfa / v1 / <cell> / <area> / ...
        let area = chunks.get(3).copied().unwrap_or("");
        let bad = |this: &mut Self, what: &str, e: String| {
            this.rejected += 1;
            let _ = rec.log("log/errors", &rerun::TextLog::new(format!("unreadable {what} on {key}: {e}")).with_level(rerun::TextLogLevel::WARN));
        };
        match (area, chunks.get(5).copied()) {
            ("robot", Some("state")) => match serde_json::from_slice::<RobotState>(payload) {
                Ok(s) => {
                    self.log_state(&rec, &s);
                    return s.part.map(|p| (s.robot.to_string(), p.to_string()));
                }
                Err(e) => bad(self, "robot state", e.to_string()),
            },
            ("gripper", Some("contacts")) => match serde_json::from_slice::<ContactsMsg>(payload) {
                Ok(c) => self.log_contacts(&rec, &c),
                Err(e) => bad(self, "contacts", e.to_string()),
            },
            ("results", _) => match serde_json::from_slice::<TrialResult>(payload) {
                Ok(r) => self.log_result(&rec, &r),
                Err(e) => bad(self, "trial result", e.to_string()),
            },
            ("sequencer", _) if chunks.get(4) == Some(&"status") => match serde_json::from_slice::<StatusMsg>(payload) {
                Ok(s) => {
                    let level = if s.state == "failed" { rerun::TextLogLevel::ERROR } else { rerun::TextLogLevel::INFO };
                    if let Some(t) = s.trial {
                        rec.set_time_sequence("trial", t as i64);
                    }
                    let _ = rec.log("log/sequencer", &rerun::TextLog::new(format!("[{}] {} {}", s.job, s.state, s.detail)).with_level(level));
                    if s.state == "failed" {
                        let _ = rec.log("log/errors", &rerun::TextLog::new(format!("job {}: {}", s.job, s.detail)).with_level(rerun::TextLogLevel::ERROR));
                    }
                }
                Err(e) => bad(self, "status", e.to_string()),
            },
            ("geometry", _) if chunks.get(4) == Some(&"events") => {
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

    fn log_state(&self, rec: &rerun::RecordingStream, s: &RobotState) {
        rec.set_time_sequence("trial", s.trial as i64);
        rec.set_duration_secs("sim_time", s.simulated_time_s);
        let robot = s.robot.as_str();
        let _ = rec.log(format!("cell/{robot}/gripper"), &transform(&s.tool_pose_world));
        let colors: Vec<rerun::Color> = s
            .fingers_locked
            .iter()
            .map(|l| if *l { rerun::Color::from_rgb(40, 200, 80) } else { rerun::Color::from_rgb(230, 160, 30) })
            .collect();
        let _ = rec.log(
            format!("cell/{robot}/gripper/fingers"),
            &rerun::Points3D::new(s.finger_centres_mm.iter().map(|p| [f(p.x), f(p.y), f(p.z)]))
                .with_radii([f(s.finger_radius_mm)])
                .with_colors(colors),
        );
        let _ = rec.log(format!("cell/{robot}/gripper/part"), &transform(&s.part_in_gripper));
    }

    fn log_contacts(&self, rec: &rerun::RecordingStream, c: &ContactsMsg) {
        rec.set_time_sequence("trial", c.trial as i64);
        rec.set_duration_secs("sim_time", c.simulated_time_s);
        let robot = c.robot.as_str();
        let pts: Vec<[f32; 3]> = c.contacts.iter().map(|k| [f(k.point_mm.x), f(k.point_mm.y), f(k.point_mm.z)]).collect();
        // 1 mm of arrow per newton, so forces read off the grid.
        let vecs: Vec<[f32; 3]> = c.contacts.iter().map(|k| [f(k.normal.x * k.force_n), f(k.normal.y * k.force_n), f(k.normal.z * k.force_n)]).collect();
        let _ = rec.log(format!("cell/{robot}/gripper/contacts/points"), &rerun::Points3D::new(pts.clone()).with_radii([0.4f32]));
        let _ = rec.log(format!("cell/{robot}/gripper/contacts/normals"), &rerun::Arrows3D::from_vectors(vecs).with_origins(pts));
    }

    fn log_result(&self, rec: &rerun::RecordingStream, r: &TrialResult) {
        rec.set_time_sequence("trial", r.trial as i64);
        let a = r.after;
        for (name, v) in [
            ("x_mm", a.x_mm),
            ("y_mm", a.y_mm),
            ("z_mm", a.z_mm),
            ("rx_mrad", a.rx_rad * 1e3),
            ("ry_mrad", a.ry_rad * 1e3),
            ("rz_mrad", a.rz_rad * 1e3),
        ] {
            let _ = rec.log(format!("errors/after/{name}"), &rerun::Scalars::new([v]));
        }
        let b = r.before;
        let _ = rec.log("errors/before_mm", &rerun::Scalars::new([(b.x_mm.powi(2) + b.y_mm.powi(2)).sqrt()]));
        let _ = rec.log("errors/final_mm", &rerun::Scalars::new([r.final_error_mm]));
        let pts: Vec<[f32; 3]> = r.contacts.iter().map(|k| [f(k.point_mm.x), f(k.point_mm.y), f(k.point_mm.z)]).collect();
        let _ = rec.log(format!("trials/{}/final_contacts", r.robot), &rerun::Points3D::new(pts).with_radii([0.4f32]));
        let _ = rec.log(format!("trials/{}/final_part_pose", r.robot), &transform(&r.part_in_gripper_final));
        if !r.held {
            let _ = rec.log("log/errors", &rerun::TextLog::new(format!("trial {}: {}", r.trial, r.reason.clone().unwrap_or_default())).with_level(rerun::TextLogLevel::ERROR));
        }
    }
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
