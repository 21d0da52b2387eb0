//! Trial errors and the summary of a run.

use nalgebra::{Isometry3, Point3};
use rfa_shared::msg::{RunSummary, TrialResult};
use rfa_shared::part::PartModel;
use rfa_shared::stats::{mean, pose_spread};

/// Largest displacement (mm) of any outline vertex between the nominal and
/// the actual part pose: the error a joint at the part's edge would see.
pub fn max_vertex_error_mm(part: &PartModel, nominal: &Isometry3<f64>, actual: &Isometry3<f64>) -> f64 {
    part.loops
        .iter()
        .flat_map(|l| l.vertices_mm.iter())
        .map(|v| {
            let p = Point3::new(v.x, v.y, 0.0);
            (nominal * p - actual * p).norm()
        })
        .fold(0.0, f64::max)
}

/// Context of a summary that is not in the trial results.
pub struct RunContext {
    pub tolerance_mm: f64,
    pub grasp_perimeter_mm: f64,
    pub compute_time_s: f64,
    pub simulated_motion_s: f64,
}

/// Summarises a run. "After" spreads are over the held trials only (as the
/// seed's Table 4); `successes` counts held trials within tolerance.
pub fn summarize(
    results: &[TrialResult],
    ctx: &RunContext,
    job: rfa_shared::JobId,
    part: rfa_shared::PartId,
    mode: rfa_shared::msg::GraspMode,
) -> RunSummary {
    let before: Vec<_> = results.iter().map(|r| r.before).collect();
    let after: Vec<_> = results.iter().filter(|r| r.held).map(|r| r.after).collect();
    let (before_std_mm, before_std_mrad) = pose_spread(&before);
    let (after_std_mm, after_std_mrad) = pose_spread(&after);
    let finals: Vec<f64> = results.iter().filter(|r| r.held).map(|r| r.final_error_mm).collect();
    RunSummary {
        job,
        part,
        mode,
        trials: results.len() as u64,
        successes: results.iter().filter(|r| r.within_tolerance).count() as u64,
        tolerance_mm: ctx.tolerance_mm,
        before_std_mm,
        after_std_mm,
        before_std_mrad,
        after_std_mrad,
        // Over held trials; failed grasps show as trials - successes.
        max_final_error_mm: finals.iter().copied().fold(0.0, f64::max),
        mean_final_error_mm: mean(&finals),
        mechanics: rfa_shared::msg::Mechanics::SixDof,
        grasp_perimeter_mm: ctx.grasp_perimeter_mm,
        compute_time_s: ctx.compute_time_s,
        simulated_motion_s: ctx.simulated_motion_s,
        cycle_time_s: rfa_shared::msg::CycleTime {
            compute: ctx.compute_time_s,
            simulated_motion: ctx.simulated_motion_s,
        },
        assembly: None,
        predicted: Vec::new(),
    }
}

/// `grasp`'s prediction beside the simulated grasps of its part in
/// `results` (re-grasps included), or `None` without a prediction.
pub fn predicted_beside(
    grasp: &rfa_shared::msg::Grasp,
    results: &[TrialResult],
    part: &rfa_shared::PartId,
    robot: &rfa_shared::RobotId,
    tolerance_mm: f64,
) -> Option<rfa_shared::msg::PredictedBeside> {
    let p = grasp.prediction.as_ref()?;
    let mine: Vec<&TrialResult> = results.iter().filter(|r| &r.part == part && &r.robot == robot).collect();
    let after: Vec<_> = mine.iter().filter(|r| r.held).map(|r| r.after).collect();
    let (simulated_after_std_mm, simulated_after_std_mrad) = pose_spread(&after);
    Some(rfa_shared::msg::PredictedBeside {
        part: part.clone(),
        robot: robot.clone(),
        expected_successes: p.fraction_within(tolerance_mm) * mine.len() as f64,
        simulated_successes: mine.iter().filter(|r| r.within_tolerance).count() as u64,
        simulated_trials: mine.len() as u64,
        predicted_after_std_mm: p.after_std_mm,
        predicted_after_std_mrad: p.after_std_mrad,
        simulated_after_std_mm,
        simulated_after_std_mrad,
        predicted_error_p99_mm: p.error_p99_mm,
        simulated_max_error_mm: mine.iter().filter(|r| r.held).map(|r| r.final_error_mm).fold(0.0, f64::max),
    })
}
