//! Solver benchmark: the exact solver against the seed's Algorithm 1
//! (brute force at 0.5 mm), side by side and interleaved, both criteria, on
//! three parts in one run:
//! - the shipped plate (`cell-config/parts/plate.toml`), with the cell's
//!   gripper and error sources as `rfa solve plate` has them;
//! - a benchmark plate: 200 x 150 mm with a filleted cut-out (R 5 mm, arcs
//!   exact) and four round holes kept free, finger radius 3 mm, whose best
//!   perimeter is known analytically;
//! - a sharp-cornered cut-out the solvers were not tuned on: a hexagon
//!   turned 0.2 rad and two rivet holes kept free.
//! Run with `cargo bench --bench solver`. Each speed-up is the ratio of
//! the two medians over 5 interleaved blocks (one Algorithm 1 run, then
//! 11 exact runs), and beside it the median of the blocks' own ratios,
//! which a machine whose speed changes between blocks moves less.
//!
//! Algorithm 1's samples never sit exactly where three smooth contacts'
//! normals meet, so on the filleted cut-out none of its candidates
//! certifies; its time and best candidate perimeter are compared
//! (certification included in both), first with each kept grasp's
//! measures and prediction (as the cell solves), then with only those the
//! ranking needs (`metrics = ranking`: the search and certification,
//! issue 19's measure). The prediction's own
//! cost (`rfa_grasp_solver::predict`) is measured per grasp, against the
//! exact solve it is part of.

use nalgebra::Point2;
use rfa_grasp_solver::reference::{filleted_rectangle_hole, round_hole};
use rfa_shared::msg::{Algorithm, Metrics, SolutionCriterion, SolveRequest};
use rfa_shared::part::{LoopKind, PartLoop, PartModel};
#[path = "timing.rs"]
mod timing;
use timing::median_ms;

fn best_perimeter(
    r: Result<(Vec<rfa_shared::msg::Grasp>, rfa_grasp_solver::SolveStats), rfa_grasp_solver::SolveError>,
) -> (f64, &'static str) {
    match r {
        Ok((g, _)) => (g[0].perimeter_mm, "certified"),
        Err(rfa_grasp_solver::SolveError::NoneClosed { best_perimeter_mm, .. }) => (best_perimeter_mm, "candidate"),
        Err(e) => panic!("{e}"),
    }
}

/// One part of the benchmark, with the request its solves start from.
struct Case {
    title: String,
    part: PartModel,
    request: SolveRequest,
    /// The best perimeter known independently (mm), where it is.
    analytic_mm: Option<f64>,
}

fn shipped_plate() -> Case {
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
    let cell = rfa_shared::config::ConfigDir::load(&config).expect("cell-config loads");
    let part = rfa_geometry::load_descriptor(&config.join("parts/plate.toml")).expect("the shipped plate loads");
    let mut request = cell.cell.gripper.solve_request(part.id.clone());
    if let Some(robot) = cell.cell.robots.first() {
        request.errors = cell.cell.error_sources(&robot.id, None);
    }
    Case {
        title: format!(
            "shipped plate (cell-config/parts/plate.toml), the cell's gripper (finger radius {} mm)",
            request.finger_radius_mm
        ),
        part,
        request,
        analytic_mm: None,
    }
}

fn filleted_plate() -> Case {
    let mut loops = vec![
        PartLoop::new(
            LoopKind::Outer,
            false,
            vec![Point2::new(0.0, 0.0), Point2::new(200.0, 0.0), Point2::new(200.0, 150.0), Point2::new(0.0, 150.0)],
        ),
        filleted_rectangle_hole(55.0, 40.0, 90.0, 65.0, 5.0, 16),
    ];
    for (x, y) in [(20.0, 20.0), (180.0, 20.0), (180.0, 130.0), (20.0, 130.0)] {
        loops.push(round_hole(Point2::new(x, y), 4.0, 48, false));
    }
    let part = PartModel::from_loops("bench-plate", 1.5, loops).unwrap();
    // Three points on three fillet circles of the centre curve (radius 5 − 3),
    // each where its normal bisects its angle: golden-section ascent.
    let analytic = rfa_grasp_solver::reference::max_perimeter_on_three_of_four_circles(
        [Point2::new(60.0, 45.0), Point2::new(60.0, 100.0), Point2::new(140.0, 100.0), Point2::new(140.0, 45.0)],
        2.0,
    );
    let mut request = SolveRequest::new(part.id.clone());
    request.finger_radius_mm = 3.0;
    Case {
        title: "200 x 150 mm plate, filleted cut-out (R 5 mm, exact arcs), 4 round holes; finger radius 3 mm".into(),
        part,
        request,
        analytic_mm: Some(analytic),
    }
}

fn sharp_cutout() -> Case {
    let outer =
        vec![Point2::new(0.0, 0.0), Point2::new(200.0, 0.0), Point2::new(200.0, 150.0), Point2::new(0.0, 150.0)];
    let hexagon: Vec<Point2<f64>> = (0..6)
        .map(|k| {
            let a = 0.2 + k as f64 * std::f64::consts::TAU / 6.0;
            Point2::new(100.0 + 45.0 * a.cos(), 75.0 + 45.0 * a.sin())
        })
        .collect();
    let loops = vec![
        PartLoop::new(LoopKind::Outer, false, outer),
        PartLoop::new(LoopKind::Hole, true, hexagon),
        round_hole(Point2::new(25.0, 25.0), 2.5, 24, false),
        round_hole(Point2::new(175.0, 125.0), 2.5, 24, false),
    ];
    let part = PartModel::from_loops("bench-hexagon", 1.5, loops).unwrap();
    let mut request = SolveRequest::new(part.id.clone());
    request.finger_radius_mm = 3.0;
    // Fingers wedged in three alternate corners, each r / sin 60° in from
    // its vertex: an equilateral triangle of circumradius 45 − r / sin 60°.
    let wedged = 45.0 - 3.0 / (std::f64::consts::PI / 3.0).sin();
    Case {
        title:
            "200 x 150 mm plate, sharp hexagonal cut-out (R 45 mm, turned 0.2 rad), 2 rivet holes; finger radius 3 mm"
                .into(),
        part,
        request,
        analytic_mm: Some(3.0 * 3f64.sqrt() * wedged),
    }
}

fn main() {
    for case in [shipped_plate(), filleted_plate(), sharp_cutout()] {
        run(&case);
    }
}

fn run(case: &Case) {
    let part = &case.part;
    println!();
    println!("grasp solvers on the {}", case.title);
    if let Some(analytic) = case.analytic_mm {
        println!("analytic maximum perimeter: {analytic:.4} mm");
    }
    println!(
        "{:<16} {:<22} {:>8} {:>12} {:>20} {:>10}",
        "criterion", "solver", "points", "median (ms)", "best perimeter (mm)", ""
    );
    // With every kept grasp's measures and prediction (as the cell
    // solves), then the search and certification alone (`metrics =
    // ranking`, issue 19's measure: the prediction is a consumer of the
    // solver, timed per grasp below).
    for (metrics, scope) in [(Metrics::All, "with predictions"), (Metrics::Ranking, "search and certification")] {
        for criterion in [SolutionCriterion::Perimeter, SolutionCriterion::MaximalLengths] {
            let mut req = case.request.clone();
            req.criterion = criterion;
            req.spacing_mm = 0.5;
            req.metrics = metrics;
            let brute_req = SolveRequest { algorithm: Algorithm::Brute, ..req.clone() };
            let exact_req = SolveRequest { algorithm: Algorithm::Exact, ..req.clone() };
            let samples = rfa_grasp_solver::algorithm1::sample_count(part, &brute_req).unwrap_or(0);
            let (pb, kb) = best_perimeter(rfa_grasp_solver::solve_with(part, &brute_req));
            let (pe, ke) = best_perimeter(rfa_grasp_solver::solve_with(part, &exact_req));
            // Interleaved: brute, exact, brute, exact, ... so drift hits both alike.
            let (mut tb, mut te) = (Vec::new(), Vec::new());
            for _ in 0..5 {
                tb.push(median_ms(
                    || {
                        let _ = rfa_grasp_solver::solve_with(part, &brute_req);
                    },
                    1,
                ));
                te.push(median_ms(
                    || {
                        let _ = rfa_grasp_solver::solve_with(part, &exact_req);
                    },
                    11,
                ));
            }
            // Each block's ratio too: Algorithm 1's run against the exact
            // runs right after it, so a machine whose speed changes
            // between blocks moves it less than the ratio of the medians.
            let mut per_block: Vec<f64> = tb.iter().zip(&te).map(|(b, e)| b / e).collect();
            per_block.sort_by(f64::total_cmp);
            tb.sort_by(f64::total_cmp);
            te.sort_by(f64::total_cmp);
            let (tb, te, block_ratio) = (tb[2], te[2], per_block[2]);
            let name = format!("{criterion:?}");
            println!("{:<16} {:<22} {:>8} {:>12.3} {:>20.4} {:>10}", name, "Algorithm 1 (0.5 mm)", samples, tb, pb, kb);
            println!("{:<16} {:<22} {:>8} {:>12.3} {:>20.4} {:>10}", name, "exact", "-", te, pe, ke);
            let against_analytic =
                case.analytic_mm.map(|a| format!("; exact - analytic {:+.5} mm", pe - a)).unwrap_or_default();
            println!(
                "{name}, {scope}: speed-up exact / Algorithm 1 {:.0}x (median of the blocks' ratios {block_ratio:.0}x){against_analytic}; brute - exact {:+.4} mm",
                tb / te,
                pb - pe
            );
        }
    }
    // The prediction's share: every grasp the exact solver keeps gets one;
    // then the same with the seed's parallel jaw (its own prediction, a
    // linear programme per sample; its solve with the corner triples).
    let req = SolveRequest { algorithm: Algorithm::Exact, ..case.request.clone() };
    let jaw = SolveRequest { gripper: rfa_shared::config::GripperKinematics::ParallelJaw, ..req.clone() };
    for (label, req) in [("prediction", &req), ("jaw prediction", &jaw)] {
        let Ok((grasps, _)) = rfa_grasp_solver::solve_with(part, req) else {
            println!("{label}: no grasp at the default settings");
            continue;
        };
        let solve = median_ms(
            || {
                let _ = rfa_grasp_solver::solve_with(part, req);
            },
            11,
        );
        let each = median_ms(
            || {
                for g in &grasps {
                    let _ = rfa_grasp_solver::predict::predict(part, g, req);
                }
            },
            11,
        ) / grasps.len().max(1) as f64;
        println!(
            "{label}: {each:.3} ms per grasp, {} grasps = {:.1} ms of the exact solve's {solve:.3} ms ({:.0} %)",
            grasps.len(),
            each * grasps.len() as f64,
            100.0 * each * grasps.len() as f64 / solve
        );
    }
}
