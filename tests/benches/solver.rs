//! Solver benchmark: the exact corner solver against the seed's Algorithm 1
//! (brute force), side by side, on a realistic plate: 200 x 150 mm with a
//! filleted cut-out and round holes. Perimeter criterion, 0.5 mm spacing,
//! finger radius 3 mm. Run with `cargo bench --bench solver`.

use nalgebra::Point2;
use rfa_shared::msg::{Algorithm, SolutionCriterion, SolveRequest};
use rfa_shared::part::{LoopKind, PartLoop, PartModel};
#[path = "timing.rs"]
mod timing;
use timing::median_ms;

fn rounded_rect(x0: f64, y0: f64, w: f64, h: f64, r: f64) -> Vec<Point2<f64>> {
    let mut v = Vec::new();
    let corners = [
        (x0 + w - r, y0 + r, -90.0),
        (x0 + w - r, y0 + h - r, 0.0),
        (x0 + r, y0 + h - r, 90.0),
        (x0 + r, y0 + r, 180.0),
    ];
    for (cx, cy, start) in corners {
        for k in 0..=16 {
            let a = (start + 90.0 * k as f64 / 16.0f64).to_radians();
            v.push(Point2::new(cx + r * a.cos(), cy + r * a.sin()));
        }
    }
    v
}

fn circle(cx: f64, cy: f64, r: f64) -> Vec<Point2<f64>> {
    (0..48)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 48.0;
            Point2::new(cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

fn main() {
    let mut loops = vec![
        PartLoop::new(
            LoopKind::Outer,
            false,
            vec![Point2::new(0.0, 0.0), Point2::new(200.0, 0.0), Point2::new(200.0, 150.0), Point2::new(0.0, 150.0)],
        ),
        PartLoop::new(LoopKind::Hole, true, rounded_rect(55.0, 40.0, 90.0, 65.0, 5.0)),
    ];
    for (x, y) in [(20.0, 20.0), (180.0, 20.0), (180.0, 130.0), (20.0, 130.0)] {
        loops.push(PartLoop::new(LoopKind::Hole, false, circle(x, y, 4.0)));
    }
    let part = PartModel::from_loops("bench-plate", 1.5, loops).unwrap();
    let mut req = SolveRequest::new(part.id.clone());
    req.criterion = SolutionCriterion::Perimeter;
    req.spacing_mm = 0.5;
    req.finger_radius_mm = 3.0;
    let brute_req = SolveRequest { algorithm: Algorithm::Brute, ..req.clone() };
    let exact_req = SolveRequest { algorithm: Algorithm::Exact, ..req.clone() };
    let (b, bs) = rfa_grasp_solver::solve_with(&part, &brute_req).unwrap();
    let (e, es) = rfa_grasp_solver::solve_with(&part, &exact_req).unwrap();
    let tb = median_ms(
        || {
            rfa_grasp_solver::solve_with(&part, &brute_req).unwrap();
        },
        5,
    );
    let te = median_ms(
        || {
            rfa_grasp_solver::solve_with(&part, &exact_req).unwrap();
        },
        51,
    );
    println!("grasp solvers on a 200 x 150 mm plate, filleted cut-out (R 5 mm), 4 round holes; perimeter criterion, finger radius 3 mm");
    println!("{:<24} {:>10} {:>12} {:>18}", "", "points", "median (ms)", "best perimeter (mm)");
    println!("{:<24} {:>10} {:>12.3} {:>18.4}", "Algorithm 1 (0.5 mm)", bs.samples, tb, b[0].perimeter_mm);
    println!("{:<24} {:>10} {:>12.3} {:>18.4}", "exact (corners)", es.samples, te, e[0].perimeter_mm);
    println!(
        "speed-up exact / Algorithm 1: {:.0}x; perimeters differ by {:.4} mm",
        tb / te,
        (b[0].perimeter_mm - e[0].perimeter_mm).abs()
    );
}
