//! Reference values for tests and benchmarks, computed independently of
//! the solvers (no Newton, no curves): golden-section ascent.
//!
//! Entry point: [`max_perimeter_on_three_of_four_circles`].

use nalgebra::{Point2, Vector2};

/// The largest perimeter of a triangle with one vertex on each of three of
/// the four circles (centres `centres`, common radius `rho_mm`), as on the
/// centre curve of a filleted rectangular cut-out.
///
/// Behavior: for each choice of three circles, coordinate ascent on the
/// three angles (each a golden-section search to 10⁻¹² rad, 60 sweeps),
/// started at the directions away from the three centres' centroid.
/// Returns the largest perimeter (mm).
pub fn max_perimeter_on_three_of_four_circles(centres: [Point2<f64>; 4], rho_mm: f64) -> f64 {
    let mut best: f64 = 0.0;
    for skip in 0..4 {
        let cs: Vec<Point2<f64>> = (0..4).filter(|&k| k != skip).map(|k| centres[k]).collect();
        let per = |t: &[f64; 3]| {
            let p: Vec<Point2<f64>> = (0..3).map(|k| cs[k] + Vector2::new(t[k].cos(), t[k].sin()) * rho_mm).collect();
            (p[0] - p[1]).norm() + (p[1] - p[2]).norm() + (p[0] - p[2]).norm()
        };
        let g = Point2::from((cs[0].coords + cs[1].coords + cs[2].coords) / 3.0);
        let mut t: [f64; 3] = std::array::from_fn(|k| (cs[k] - g).y.atan2((cs[k] - g).x));
        for _ in 0..60 {
            for k in 0..3 {
                let (mut lo, mut hi) = (t[k] - 1.0, t[k] + 1.0);
                let phi = (5f64.sqrt() - 1.0) / 2.0;
                while hi - lo > 1e-12 {
                    let (m1, m2) = (hi - phi * (hi - lo), lo + phi * (hi - lo));
                    let (mut a, mut b) = (t, t);
                    a[k] = m1;
                    b[k] = m2;
                    if per(&a) < per(&b) {
                        lo = m1;
                    } else {
                        hi = m2;
                    }
                }
                t[k] = 0.5 * (lo + hi);
            }
        }
        best = best.max(per(&t));
    }
    best
}
