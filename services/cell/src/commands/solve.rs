//! `rfa solve`: grasps for a part, offline (no cell needed), ranked and
//! predicted as a job would have them, with the diagnosis when the best one
//! does not locate the part.

use super::{load_config, rerun_mode};
use crate::cli::SolveArgs;
use anyhow::Context;
use rfa_shared::msg::SolveRequest;
use std::path::PathBuf;
use std::process::ExitCode;

/// `rfa solve`: see [`crate::cli::Command::Solve`].
pub fn solve_offline(args: SolveArgs) -> anyhow::Result<ExitCode> {
    let SolveArgs {
        part,
        common,
        mode,
        algorithm,
        spacing,
        finger_radius,
        gripper,
        fingers,
        criterion,
        order,
        tolerance,
        json,
    } = args;
    let file = PathBuf::from(&part);
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    let model = if matches!(ext.as_str(), "dxf" | "stl" | "obj") {
        // A bare CAD file: the descriptor's defaults, said out loud.
        let (model, warnings) = rfa_geometry::inspect::load_any(&file, "mm")
            .map_err(|e| anyhow::anyhow!("loading {}: {e}", file.display()))?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        let assumed = if ext == "dxf" {
            format!("thickness_mm = {} and units = \"mm\" where the DXF has no $INSUNITS", model.thickness_mm)
        } else {
            format!("thickness_mm = {:.3} as measured, the projection chosen automatically", model.thickness_mm)
        };
        eprintln!(
            "{}: no descriptor, so part {:?} assumes {assumed}, and the graspable loops of the descriptor defaults; write cell-config/parts/{}.toml (docs/parts.md) to change them",
            file.display(),
            model.id.as_str(),
            model.id.as_str()
        );
        model
    } else {
        let path = if part.ends_with(".toml") {
            file.clone()
        } else {
            common.config.join("parts").join(format!("{part}.toml"))
        };
        rfa_geometry::load_descriptor(&path).with_context(|| format!("loading part {part:?} ({})", path.display()))?
    };
    // The cell's fingers (radius, groove angle and height) as jobs use them,
    // when its configuration loads; the kinematics come from --gripper alone.
    let mut req = match load_config(&common.config) {
        Ok(c) => {
            let mut req = c.cell.gripper.solve_request(model.id.clone());
            // The first robot's positioning error, no station error.
            if let Some(robot) = c.cell.robots.first() {
                req.errors = c.cell.error_sources(&robot.id, None);
            }
            req
        }
        Err(_) => SolveRequest { finger_radius_mm: 3.0, ..SolveRequest::new(model.id.clone()) },
    };
    if let Some(r) = finger_radius {
        req.finger_radius_mm = r;
    }
    let radius = req.finger_radius_mm;
    req.mode = mode.into();
    req.criterion = criterion.into();
    req.order = order.into();
    req.spacing_mm = spacing;
    req.fingers = fingers;
    req.algorithm = algorithm.into();
    req.gripper = gripper.into();
    // Opened first, so a bad --rerun fails before the solve.
    let mut recorder = rfa_monitor::Recorder::for_solve(&rerun_mode(&common.rerun)?, model.id.as_str())?;
    let started = std::time::Instant::now();
    let (grasps, stats) = rfa_grasp_solver::solve_with(&model, &req)?;
    let solve_ms = started.elapsed().as_secs_f64() * 1e3;
    if recorder.is_on() {
        let curves: Vec<Vec<nalgebra::Point2<f64>>> = rfa_grasp_solver::pipeline::grasped_curves(&model, &req)?
            .iter()
            .map(|c| rfa_grasp_solver::curve::sample(c, 0.25))
            .collect();
        let reply = stats.clone().into_reply(&model, grasps.clone());
        recorder.log_solve(&model, &reply, &curves);
        recorder.close();
    }
    let diagnosis = solve_diagnosis(&model, &req, grasps.first(), tolerance);
    if json {
        let out = serde_json::json!({
            "algorithm": req.algorithm,
            "part": model.id,
            "spacing_mm": spacing,
            "finger_radius_mm": radius,
            "searched": stats.searched,
            "solutions_found": stats.solutions_found,
            "max_perimeter_mm": grasps.iter().map(|g| g.perimeter_mm).reduce(f64::max),
            "solve_ms": solve_ms,
            "grasps": grasps.iter().map(|g| serde_json::json!({
                "rank": g.rank,
                "perimeter_mm": g.perimeter_mm,
                "centres_mm": g.fingers.iter().map(|f| [f.centre_mm.x, f.centre_mm.y]).collect::<Vec<_>>(),
                "contacts_mm": g.fingers.iter().flat_map(|f| f.contacts_mm.iter().map(|c| [c.x, c.y])).collect::<Vec<_>>(),
                "closure": g.closure,
                "quality": g.quality,
                "prediction": g.prediction,
            })).collect::<Vec<_>>(),
            "rejected": stats.rejected,
            "diagnosis": diagnosis,
        });
        println!("{out}");
    } else {
        match req.algorithm {
            rfa_shared::msg::Algorithm::Brute => println!(
                "part {} — Algorithm 1: {} at {spacing} mm, {} solutions, {:.1} ms",
                model.id, stats.searched, stats.solutions_found, solve_ms
            ),
            rfa_shared::msg::Algorithm::Exact => println!(
                "part {} — exact: {}, {} solutions, {:.1} ms",
                model.id, stats.searched, stats.solutions_found, solve_ms
            ),
        }
        println!(
            "rank  perimeter (mm)  held by  wedged  P(planned)  99 % error (mm)  convergent (mm)  finger centres (mm)"
        );
        for g in &grasps {
            let c: Vec<String> =
                g.fingers.iter().map(|f| format!("({:.2}, {:.2})", f.centre_mm.x, f.centre_mm.y)).collect();
            let (wedged, p, e99) = match &g.prediction {
                Some(p) => (
                    p.wedged_fingers.to_string(),
                    format!("{:.2}", p.planned_probability),
                    if p.is_unbalanced() { "no balance".into() } else { format!("{:.4}", p.error_p99_mm) },
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            println!(
                "{:>4}  {:>14.3}  {:>7}  {:>6}  {:>10}  {:>15}  {:>15.2}  {}",
                g.rank,
                g.perimeter_mm,
                if g.closure.first_order { "1st" } else { "2nd" },
                wedged,
                p,
                e99,
                g.quality.convergent_region_mm,
                c.join(" ")
            );
        }
        match &diagnosis {
            Some(d) => println!("\n{d}"),
            None => println!("\nthe best grasp locates the part within {tolerance} mm (predicted 99 % error)"),
        }
        for r in &stats.rejected {
            println!("rejected {:.3} mm: {}", r.perimeter_mm, r.reason);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `rfa solve`'s diagnosis: `None` when the best grasp locates within
/// `tolerance_mm`, else why not and which changes would (each solved).
pub fn solve_diagnosis(
    model: &rfa_shared::part::PartModel,
    req: &rfa_shared::msg::SolveRequest,
    best: Option<&rfa_shared::msg::Grasp>,
    tolerance_mm: f64,
) -> Option<String> {
    use rfa_shared::diagnosis::{alternatives, explain, summarize_checks, verdict, Solved, Verdict};
    let best = best?;
    if !matches!(verdict(best, tolerance_mm), Verdict::DoesNotLocate { .. }) {
        return None;
    }
    let checked: Vec<_> = alternatives(model, req, Some(best))
        .into_iter()
        .map(|alt| {
            let solved = match rfa_grasp_solver::solve_with(model, &alt.request) {
                Ok((grasps, _)) => Solved::best_of(&grasps),
                Err(e) => Solved::Failed(e),
            };
            (alt, solved)
        })
        .collect();
    Some(format!(
        "does not locate within {tolerance_mm} mm: {}. {}",
        explain(model, best, req, tolerance_mm),
        summarize_checks(&checked, tolerance_mm)
    ))
}
