//! `rfa calibrate`: the grasp prediction against the simulator
//! ([`crate::calibrate`]), case by case and seed by seed.

use super::load_config;
use crate::calibrate::{run_case, study_cases, NoGrasp};
use crate::cli::CalibrateArgs;
use std::process::ExitCode;

/// `rfa calibrate`: see [`crate::cli::Command::Calibrate`].
pub fn calibrate(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let CalibrateArgs { common, trials, seeds, only, json } = args;
    let config = load_config(&common.config)?;
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut results = Vec::new();
    let mut failures = Vec::new();
    let mut not_run = Vec::new();
    for case in study_cases(&config)? {
        if only.as_ref().is_some_and(|o| !case.name.contains(o.as_str())) {
            continue;
        }
        for &seed in &seeds {
            let r = match run_case(&config, &case, trials, seed, threads) {
                Ok(r) => r,
                // A part this gripper cannot grasp has nothing to compare:
                // a row of its own, and the study goes on.
                Err(e) if e.is::<NoGrasp>() => {
                    if !json {
                        println!("{:<34} no grasp to compare: {e:#}", case.name);
                    }
                    not_run.push(format!("{e:#}"));
                    break;
                }
                Err(e) => return Err(e),
            };
            if !json {
                println!(
                    "{:<34} seed {seed}: planned {:>3}/{} (predicted {:>5.1}), within 0.1 mm {:>3} (predicted {:>5.1}), held {:>3}; after x/y/rz predicted {:.4} {:.4} {:.3}, simulated {:.4} {:.4} {:.3}; p99 predicted {:.3}, simulated {:.3}",
                    r.name,
                    r.simulated_planned,
                    r.trials,
                    r.predicted_planned_probability * r.trials as f64,
                    r.simulated_within_0_1,
                    r.predicted_within_0_1 * r.trials as f64,
                    r.simulated_held,
                    r.predicted_after_std_mm.x,
                    r.predicted_after_std_mm.y,
                    r.predicted_after_std_mrad.rz,
                    r.simulated_after_std_mm.x,
                    r.simulated_after_std_mm.y,
                    r.simulated_after_std_mrad.rz,
                    r.predicted_error_p99_mm,
                    r.simulated_error_p99_mm.min(999.0)
                );
            }
            failures.extend(r.check());
            results.push(r);
        }
    }
    if json {
        println!("{}", serde_json::json!({ "cases": results, "failures": failures, "no_grasp": not_run }));
    } else {
        for f in &failures {
            println!("outside the criteria: {f}");
        }
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
