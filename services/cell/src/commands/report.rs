//! A job's summary: as a table or one JSON object, and the exit code it
//! gives the process.

use rfa_shared::ids::JobId;
use rfa_shared::msg::{GraspMode, RunSummary};
use std::process::ExitCode;

/// The job's summary, or its failure: with `--json` as one JSON object
/// `{"job", "status": "failed", "error"}` on stdout (exit 1), else as an
/// error (exit 2).
pub fn finish_job(
    outcome: Result<RunSummary, rfa_shared::bus::BusError>,
    job: Option<&JobId>,
    json: bool,
) -> anyhow::Result<ExitCode> {
    match outcome {
        Ok(summary) => Ok(report(&summary, json)),
        Err(e) if json => {
            println!("{}", serde_json::json!({ "job": job, "status": "failed", "error": e.to_string() }));
            Ok(ExitCode::FAILURE)
        }
        Err(e) => Err(e.into()),
    }
}

pub fn report(summary: &RunSummary, json: bool) -> ExitCode {
    if json {
        println!("{}", serde_json::to_string(summary).expect("summary serializes"));
    } else {
        print_human(summary);
    }
    let all_good = summary.successes == summary.trials;
    if summary.mode == GraspMode::InsideOut && !all_good {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

pub fn print_human(s: &RunSummary) {
    println!(
        "job {} — part {} — {:?} grasp, perimeter {:.1} mm ({} mechanics)",
        s.job, s.part, s.mode, s.grasp_perimeter_mm, s.mechanics
    );
    if s.assembly.is_some() {
        println!("{} of {} assemblies within {} mm", s.successes, s.trials, s.tolerance_mm);
    } else {
        println!("{} of {} trials held within {} mm", s.successes, s.trials, s.tolerance_mm);
    }
    println!();
    println!("std dev      X (mm)   Y (mm)  Rot Z (mrad)   Z (mm)  Rot X (mrad)  Rot Y (mrad)");
    for (name, m, r) in [("before", s.before_std_mm, s.before_std_mrad), ("after", s.after_std_mm, s.after_std_mrad)] {
        println!("{name:<9} {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}", m.x, m.y, r.rz, m.z, r.rx, r.ry);
    }
    println!();
    println!(
        "final error: max {:.4} mm, mean {:.4} mm (largest outline-vertex displacement)",
        s.max_final_error_mm, s.mean_final_error_mm
    );
    println!("time: {:.2} s compute, {:.2} s simulated motion", s.compute_time_s, s.simulated_motion_s);
    for p in &s.predicted {
        println!();
        println!(
            "{} by {}: predicted {:.1} of {} grasps within tolerance, simulated {}; 99 % error predicted {}, largest simulated {:.4} mm",
            p.part,
            p.robot,
            p.expected_successes,
            p.simulated_trials,
            p.simulated_successes,
            crate::campaign::predicted_error_words(p.predicted_error_p99_mm),
            p.simulated_max_error_mm
        );
        let (pm, pr, sm, sr) = (
            p.predicted_after_std_mm,
            p.predicted_after_std_mrad,
            p.simulated_after_std_mm,
            p.simulated_after_std_mrad,
        );
        println!(
            "  after, predicted {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}",
            pm.x, pm.y, pr.rz, pm.z, pr.rx, pr.ry
        );
        println!(
            "  after, simulated {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}",
            sm.x, sm.y, sr.rz, sm.z, sr.rx, sr.ry
        );
    }
    if let Some(a) = &s.assembly {
        println!();
        println!(
            "assembly error: mean {:.4} mm, max {:.4} mm ({}); without compensation: mean {:.4} mm, max {:.4} mm",
            a.assembly_error_mm.mean,
            a.assembly_error_mm.max,
            if a.compensate { "compensated with the grasp estimates" } else { "compensation off" },
            a.uncompensated_error_mm.mean,
            a.uncompensated_error_mm.max
        );
        println!(
            "{} re-grasps, {} trials rejected, {} joins per assembly",
            a.retries, a.rejected, a.joins_per_assembly
        );
    }
}
