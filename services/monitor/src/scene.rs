//! What stands in the cell around the grippers: robot bases, the stations
//! parts are picked from, the joining poses. Read from `cell-config/` by
//! whoever starts the monitor ([`CellScene::from_config`]); drawn once,
//! static, under `cell/scene/`, and used to frame the cell view on the
//! working area.

use nalgebra::{Isometry3, Point3};
use rfa_shared::config::ConfigDir;
use rfa_shared::ids::RobotId;

/// A place in the cell (world frame, mm) with what a person calls it.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    pub label: String,
    pub pose_world: Isometry3<f64>,
    /// The robot that works there, for its colour.
    pub robot: Option<RobotId>,
}

/// The cell's fixed layout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CellScene {
    /// Each robot and its base pose in the world.
    pub robots: Vec<(RobotId, Isometry3<f64>)>,
    /// Where parts lie before they are grasped (one per part and place).
    pub stations: Vec<Place>,
    /// Where assemblies are presented for joining.
    pub joining: Vec<Place>,
}

/// Half the side of the square drawn for a station (mm): about a sheet-metal
/// part's size, so a station reads as a table, not a point.
pub const STATION_HALF_MM: f64 = 150.0;

impl CellScene {
    /// The robots of `cell.toml` and the stations and joining poses of every
    /// job file that loads (a job that does not is the sequencer's to report;
    /// it simply draws nothing here). Two jobs with the same part at the same
    /// place give one station.
    pub fn from_config(config: &ConfigDir) -> CellScene {
        let mut scene = CellScene {
            robots: config.cell.robots.iter().map(|r| (r.id.clone(), r.base_pose_world())).collect(),
            ..CellScene::default()
        };
        let add = |list: &mut Vec<Place>, label: String, pose_world: Isometry3<f64>, robot: Option<RobotId>| {
            let same = |p: &Place| {
                p.label == label && (p.pose_world.translation.vector - pose_world.translation.vector).norm() < 1.0
            };
            if !list.iter().any(same) {
                list.push(Place { label, pose_world, robot });
            }
        };
        for id in config.job_ids() {
            let Ok(job) = config.job(&id) else { continue };
            add(&mut scene.stations, format!("{} station", job.part), job.station.pose(), Some(job.robot.clone()));
            if let Some(asm) = &job.assembly {
                add(&mut scene.stations, format!("{} station", asm.part), asm.station.pose(), Some(asm.robot.clone()));
                add(&mut scene.joining, format!("joining ({})", job.id), asm.joining_pose.pose(), None);
            }
        }
        scene
    }

    /// The box (world, mm) that holds the bases, the stations' squares and
    /// the joining poses; `None` for an empty scene.
    pub fn working_area(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let h = STATION_HALF_MM;
        let mut points: Vec<Point3<f64>> =
            self.robots.iter().map(|(_, p)| Point3::from(p.translation.vector)).collect();
        for s in &self.stations {
            for (dx, dy) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
                points.push(s.pose_world * Point3::new(dx, dy, 0.0));
            }
        }
        points.extend(self.joining.iter().map(|j| Point3::from(j.pose_world.translation.vector)));
        let first = *points.first()?;
        Some(points.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }
}
