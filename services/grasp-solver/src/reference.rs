//! Reference parts and values for tests and benchmarks. The values are
//! computed independently of the solvers (no Newton, no curves):
//! golden-section ascent.
//!
//! Entry points: [`filleted_rectangle_hole`], [`round_hole`],
//! [`max_perimeter_on_three_of_four_circles`].

use nalgebra::{Point2, Vector2};
use rfa_shared::part::{LoopArc, LoopKind, PartLoop};

/// A graspable rectangular hole, `w_mm` × `h_mm` from (`x0_mm`, `y0_mm`),
/// its corners filleted with radius `fillet_mm`: each fillet `segments`
/// chords plus its exact arc, the loop clockwise as holes are.
pub fn filleted_rectangle_hole(
    x0_mm: f64,
    y0_mm: f64,
    w_mm: f64,
    h_mm: f64,
    fillet_mm: f64,
    segments: usize,
) -> PartLoop {
    let f = fillet_mm;
    let mut v = Vec::new();
    let mut arcs = Vec::new();
    for (cx, cy, start) in [
        (x0_mm + f, y0_mm + f, 270.0f64),
        (x0_mm + f, y0_mm + h_mm - f, 180.0),
        (x0_mm + w_mm - f, y0_mm + h_mm - f, 90.0),
        (x0_mm + w_mm - f, y0_mm + f, 0.0),
    ] {
        arcs.push(LoopArc {
            first_vertex: v.len(),
            edge_count: segments,
            centre_mm: Point2::new(cx, cy),
            radius_mm: f,
        });
        for k in 0..=segments {
            let a = (start - 90.0 * k as f64 / segments as f64).to_radians();
            v.push(Point2::new(cx + f * a.cos(), cy + f * a.sin()));
        }
    }
    let mut lp = PartLoop::new(LoopKind::Hole, true, v);
    lp.arcs = arcs;
    lp
}

/// A round hole: `segments` chords plus its exact circle, clockwise.
pub fn round_hole(centre_mm: Point2<f64>, radius_mm: f64, segments: usize, graspable: bool) -> PartLoop {
    let v = (0..segments)
        .map(|k| {
            let a = -(k as f64) * std::f64::consts::TAU / segments as f64;
            centre_mm + Vector2::new(a.cos(), a.sin()) * radius_mm
        })
        .collect();
    let mut lp = PartLoop::new(LoopKind::Hole, graspable, v);
    lp.arcs = vec![LoopArc { first_vertex: 0, edge_count: segments, centre_mm, radius_mm }];
    lp
}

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
