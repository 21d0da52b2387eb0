//! What the cell is, for a client that joins it knowing only its id:
//! [`describe`]`(config, services_alive) -> CellDescription`.

use rfa_shared::config::ConfigDir;
use rfa_shared::ids::ServiceName;
use rfa_shared::msg::{CellDescription, RobotSummary};

/// The cell's description from its configuration and the services seen
/// alive.
///
/// Behavior: robots as `cell.toml` lists them, jobs as the files of
/// `cell-config/jobs/` (read now, so a job file added while the sequencer
/// runs is listed, as `sequencer/run` would accept it).
pub fn describe(config: &ConfigDir, services_alive: impl IntoIterator<Item = ServiceName>) -> CellDescription {
    let cell = &config.cell.cell;
    CellDescription {
        cell: cell.id.clone(),
        name: cell.name.clone(),
        robots: config
            .cell
            .robots
            .iter()
            .map(|r| RobotSummary { id: r.id.clone(), base_xyz_mm: r.base_xyz_mm, base_rz_rad: r.base_rz_rad })
            .collect(),
        jobs: config.job_ids(),
        default_job: cell.default_job.clone(),
        services_alive: services_alive.into_iter().collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_cell_lists_its_two_robots_and_every_job_file() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
        let config = ConfigDir::load(&root).unwrap();
        let d = describe(&config, [ServiceName::Sequencer]);
        let robots: Vec<&str> = d.robots.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(robots, ["robot-a", "robot-b"]);
        let files = std::fs::read_dir(root.join("jobs")).unwrap().count();
        assert_eq!(d.jobs.len(), files, "{:?}", d.jobs);
        assert!(d.jobs.contains(&d.default_job));
        assert_eq!(d.services_alive, [ServiceName::Sequencer]);
    }
}
