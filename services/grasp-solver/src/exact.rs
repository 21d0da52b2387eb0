//! The exact solver for inside-out grasps under the perimeter criterion.
//!
//! On the curve of finger centres of a polygonal hole the perimeter of a
//! triangle of finger centres is a sum of distances, each convex along a
//! straight edge, so its strict local maxima sit at the curve's corners
//! (never inside an edge). A corner triple is a strict local maximum when,
//! for each of its corners p with partners q, r and each edge direction e
//! leaving p, `e · (u_qp + u_rp) < 0` (the perimeter strictly decreases
//! along both edges; `u_qp` is the unit vector from q to p). The solver
//! therefore tests corner triples only: O(m³) in the number of corners m
//! instead of O(N³) in the number of samples, and exact (no spacing).
//!
//! Corners where the finger rolls round a reflex vertex (arcs) carry no
//! inside-out maximum (the distance to a point inside the hole is largest
//! on the far side of the vertex, in the material) and are skipped.
//!
//! Entry point: [`solve_exact`], same request and reply as
//! [`crate::algorithm1::solve`], certification included.

use crate::algorithm1::{finish, SolveError, SolveStats, MAX_SAMPLES};
use crate::offset::centre_curve;
use nalgebra::{Point2, Vector2};
use rfa_shared::msg::{Grasp, GraspMode, SolutionCriterion, SolveRequest};
use rfa_shared::part::{LoopKind, PartModel};
use std::time::Instant;

struct Corner {
    p: Point2<f64>,
    loop_index: usize,
    /// Unit directions of the two centre-curve edges leaving the corner.
    e_prev: Vector2<f64>,
    e_next: Vector2<f64>,
}

/// Solves `req` exactly (inside-out, perimeter criterion, three fingers).
///
/// Errors: the same as Algorithm 1's, and a refusal for requests this
/// solver does not cover (outside-in, the maximal-lengths criterion).
pub fn solve_exact(part: &PartModel, req: &SolveRequest) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    let started = Instant::now();
    if req.fingers != 3 {
        return Err(SolveError::FingerCount(req.fingers));
    }
    if req.mode != GraspMode::InsideOut || req.criterion != SolutionCriterion::Perimeter {
        return Err(SolveError::Unsupported(
            "the exact solver covers inside-out grasps with criterion = \"perimeter\"; use algorithm = \"brute\" for the rest".into(),
        ));
    }
    let mut corners = Vec::new();
    for (li, lp) in part.loops.iter().enumerate() {
        if lp.kind != LoopKind::Hole || !lp.graspable {
            continue;
        }
        let curve = centre_curve(lp, li, req.finger_radius_mm, req.spacing_mm.max(0.05))?;
        let m = curve.len();
        for k in 0..m {
            if !curve[k].wedge {
                continue;
            }
            let p = curve[k].point;
            let prev = curve[(k + m - 1) % m].point;
            let next = curve[(k + 1) % m].point;
            corners.push(Corner { p, loop_index: li, e_prev: (prev - p).normalize(), e_next: (next - p).normalize() });
        }
        if corners.len() > MAX_SAMPLES {
            return Err(SolveError::TooManySamples {
                samples: corners.len(),
                spacing_mm: req.spacing_mm,
                limit: MAX_SAMPLES,
            });
        }
    }
    if corners.is_empty() {
        return Err(SolveError::NothingToGrasp { part: part.id.to_string(), what: "hole" });
    }
    let unit = |a: Point2<f64>, b: Point2<f64>| (a - b).normalize();
    let strict_max = |p: &Corner, q: &Corner, r: &Corner| {
        let g = unit(p.p, q.p) + unit(p.p, r.p);
        p.e_prev.dot(&g) < -1e-12 && p.e_next.dot(&g) < -1e-12
    };
    let n = corners.len();
    let mut found = Vec::new();
    let mut rejected = Vec::new();
    let min_sep = 2.0 * req.finger_radius_mm;
    let min_height = part.thickness_mm.max(1.0);
    for i in 0..n {
        for j in (i + 1)..n {
            for k in (j + 1)..n {
                let (a, b, c) = (&corners[i], &corners[j], &corners[k]);
                if !(strict_max(a, b, c) && strict_max(b, a, c) && strict_max(c, a, b)) {
                    continue;
                }
                let (dab, dbc, dac) = ((a.p - b.p).norm(), (b.p - c.p).norm(), (a.p - c.p).norm());
                let perimeter = dab + dbc + dac;
                let idx = [i, j, k];
                if dab <= min_sep || dbc <= min_sep || dac <= min_sep {
                    rejected.push((perimeter, idx, "fingers-collide"));
                    continue;
                }
                let area2 = ((b.p - a.p).x * (c.p - a.p).y - (b.p - a.p).y * (c.p - a.p).x).abs();
                if area2 / dab.max(dbc).max(dac) < min_height {
                    rejected.push((perimeter, idx, "collinear"));
                    continue;
                }
                found.push((perimeter, idx));
            }
        }
    }
    let points: Vec<(Point2<f64>, usize)> = corners.iter().map(|c| (c.p, c.loop_index)).collect();
    finish(part, req, started, n, found, rejected, &points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rfa_shared::part::PartLoop;

    fn plate(hole: Vec<Point2<f64>>) -> PartModel {
        PartModel::from_loops(
            "t",
            1.5,
            vec![
                PartLoop::new(
                    LoopKind::Outer,
                    false,
                    vec![
                        Point2::new(0.0, 0.0),
                        Point2::new(200.0, 0.0),
                        Point2::new(200.0, 150.0),
                        Point2::new(0.0, 150.0),
                    ],
                ),
                PartLoop::new(LoopKind::Hole, true, hole),
            ],
        )
        .unwrap()
    }

    /// A random convex hole: points on an ellipse at random angles.
    fn random_convex_hole(rng: &mut rand_chacha::ChaCha8Rng) -> Vec<Point2<f64>> {
        let n = rng.gen_range(4..9);
        let mut angles: Vec<f64> = (0..n).map(|_| rng.gen_range(0.0..std::f64::consts::TAU)).collect();
        angles.sort_by(f64::total_cmp);
        let (a, b) = (rng.gen_range(30.0..60.0), rng.gen_range(25.0..45.0));
        angles.into_iter().map(|t| Point2::new(100.0 + a * t.cos(), 75.0 + b * t.sin())).collect()
    }

    #[test]
    fn exact_and_algorithm1_agree_on_random_convex_holes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        let mut compared = 0;
        for _ in 0..20 {
            let part = plate(random_convex_hole(&mut rng));
            let mut req = SolveRequest::new(part.id.clone());
            req.criterion = SolutionCriterion::Perimeter;
            req.finger_radius_mm = 3.0;
            req.spacing_mm = 0.5;
            req.max_results = 50;
            let brute = crate::algorithm1::solve(&part, &req);
            let exact = solve_exact(&part, &req);
            match (brute, exact) {
                (Ok((b, _)), Ok((e, _))) => {
                    assert!(
                        (b[0].perimeter_mm - e[0].perimeter_mm).abs() <= req.spacing_mm,
                        "{} vs {}",
                        b[0].perimeter_mm,
                        e[0].perimeter_mm
                    );
                    // Every brute-force solution has an exact one at the same place.
                    for g in &b {
                        let hit = e.iter().any(|x| {
                            g.fingers
                                .iter()
                                .all(|f| x.fingers.iter().any(|y| (y.centre_mm - f.centre_mm).norm() <= req.spacing_mm))
                        });
                        assert!(
                            hit,
                            "brute solution {:?} has no exact counterpart",
                            g.fingers.iter().map(|f| f.centre_mm).collect::<Vec<_>>()
                        );
                    }
                    compared += 1;
                }
                (Err(a), Err(b)) => assert_eq!(std::mem::discriminant(&a), std::mem::discriminant(&b), "{a} / {b}"),
                (a, b) => panic!("solvers disagree: {:?} / {:?}", a.map(|x| x.0.len()), b.map(|x| x.0.len())),
            }
        }
        assert!(compared >= 15, "only {compared} holes compared");
    }

    #[test]
    fn the_corners_of_a_rectangular_hole() {
        let part = plate(vec![
            Point2::new(60.0, 40.0),
            Point2::new(140.0, 40.0),
            Point2::new(140.0, 100.0),
            Point2::new(60.0, 100.0),
        ]);
        let mut req = SolveRequest::new(part.id.clone());
        req.criterion = SolutionCriterion::Perimeter;
        req.finger_radius_mm = 3.0;
        let (g, _) = solve_exact(&part, &req).unwrap();
        // Four congruent triples of three corners of the shrunk 74 x 54 rectangle.
        let best = 74.0 + 54.0 + (74.0f64.powi(2) + 54.0f64.powi(2)).sqrt();
        assert!((g[0].perimeter_mm - best).abs() < 1e-9);
        assert_eq!(g.iter().filter(|x| (x.perimeter_mm - best).abs() < 1e-9).count(), 4);
        let mut outside = req.clone();
        outside.mode = GraspMode::OutsideIn;
        assert!(matches!(solve_exact(&part, &outside), Err(SolveError::Unsupported(_))));
    }
}
