//! Algorithm 1 of the seed paper, by brute force, for three fingers.
//!
//! 1. Each graspable loop's centre curve ([`crate::curve`]) is sampled so
//!    that, on every edge, samples are equally spaced at most `h` apart;
//!    the curve's vertices are samples (Algorithm 1: "discretize each edge").
//! 2. The distances between all samples are tabulated (N² entries).
//! 3. A triple is a solution when every move of one of its points to an
//!    adjacent sample strictly shortens (inside-out; outside-in: lengthens)
//!    at least one of the two sides touching it (the "maximal lengths"
//!    reading), or, with [`SolutionCriterion::Perimeter`], strictly shortens
//!    (lengthens) the perimeter.
//! 4. Moves that leave the lengths constant are not strict, so such triples
//!    are rejected; so are collinear triples (the part could rotate about the
//!    line, Section 2.2.2) and triples whose fingers would collide.
//! 5. Solutions are ranked by perimeter; those at or above
//!    `min_perimeter_fraction` of the best are reported.
//!
//! Performance: O(N²) memory and O(N³) time in the number of samples N.

use crate::curve::CentreCurve;
use crate::pipeline::{check_sheet, finish, grasped_curves, CandidateFilter, Search};
pub use crate::pipeline::{SolveError, SolveStats};
use nalgebra::{Point2, Vector2};
use rfa_shared::msg::{Grasp, SolutionCriterion, SolveRequest};
use rfa_shared::part::PartModel;
use std::time::Instant;

/// Most fingers Algorithm 1 is asked for (its cost grows as N^n).
pub const MAX_FINGERS: usize = 6;

/// Every `k`-subset of `0..n` in increasing order, from `from`, passed to `visit`.
fn subsets(n: usize, k: usize, from: usize, tuple: &mut Vec<usize>, visit: &mut impl FnMut(&[usize])) {
    if tuple.len() == k {
        visit(tuple);
        return;
    }
    for i in from..n {
        if n - i < k - tuple.len() {
            break;
        }
        tuple.push(i);
        subsets(n, k, i + 1, tuple, visit);
        tuple.pop();
    }
}

/// Largest N of the distance table (32 MB).
pub const MAX_SAMPLES: usize = 2000;

#[derive(Debug, Clone, Copy)]
struct Sample {
    p: Point2<f64>,
    loop_index: usize,
    prev: usize,
    next: usize,
}

/// How many samples Algorithm 1's step 1 takes for `req` (its N).
pub fn sample_count(part: &PartModel, req: &SolveRequest) -> Result<usize, SolveError> {
    discretize(&grasped_curves(part, req)?, req).map(|s| s.len())
}

/// Samples the centre curves (step 1).
fn discretize(curves: &[CentreCurve], req: &SolveRequest) -> Result<Vec<Sample>, SolveError> {
    if !(req.spacing_mm >= 0.01) {
        return Err(SolveError::Spacing(req.spacing_mm));
    }
    // Counted before any is taken: a request's spacing must not make the
    // solver allocate without bound before it can refuse.
    let planned: f64 =
        curves.iter().flat_map(|c| &c.elements).map(|e| crate::curve::element_pieces(e.len(), req.spacing_mm)).sum();
    if planned > MAX_SAMPLES as f64 {
        return Err(SolveError::TooManySamples {
            samples: planned.min(usize::MAX as f64) as usize,
            spacing_mm: req.spacing_mm,
            limit: MAX_SAMPLES,
        });
    }
    let mut samples = Vec::new();
    for curve in curves {
        let first = samples.len();
        for p in crate::curve::sample(curve, req.spacing_mm) {
            samples.push(Sample { p, loop_index: curve.loop_index, prev: 0, next: 0 });
        }
        let count = samples.len() - first;
        for k in 0..count {
            samples[first + k].prev = first + (k + count - 1) % count;
            samples[first + k].next = first + (k + 1) % count;
        }
        if samples.len() > MAX_SAMPLES {
            return Err(SolveError::TooManySamples {
                samples: samples.len(),
                spacing_mm: req.spacing_mm,
                limit: MAX_SAMPLES,
            });
        }
    }
    Ok(samples)
}

/// Solves for ranked grasps of `part`.
///
/// Returns the grasps, best first (rank 1), with statistics.
/// Errors: bad options, loops too tight for the finger, nothing graspable,
/// no solution.
pub fn solve(part: &PartModel, req: &SolveRequest) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    let started = Instant::now();
    if !(3..=MAX_FINGERS).contains(&req.fingers) {
        return Err(SolveError::FingerCount(req.fingers));
    }
    if !(req.spacing_mm >= 0.01) {
        return Err(SolveError::Spacing(req.spacing_mm));
    }
    check_sheet(part, req)?;
    if !(req.finger_radius_mm >= 0.0) {
        return Err(SolveError::Radius(req.finger_radius_mm));
    }
    let curves = grasped_curves(part, req)?;
    let s = discretize(&curves, req)?;
    let n = s.len();
    let mut dist = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..n {
            dist[i * n + j] = (s[i].p - s[j].p).norm();
        }
    }
    let d = |i: usize, j: usize| dist[i * n + j];
    // Lengths compare with a tolerance far below any spacing, so that float
    // noise on symmetric features does not count as a strict change.
    let eps = 1e-9 * (1.0 + req.spacing_mm);
    let sign = req.mode.sign();
    // A move from p to p2 "improves" (strictly, in the mode's sense) length to q.
    let shortens = |p: usize, p2: usize, q: usize| sign * (d(p, q) - d(p2, q)) > eps;
    let point_ok = |p: usize, q: usize, r: usize| -> bool {
        [s[p].prev, s[p].next].into_iter().all(|p2| match req.criterion {
            SolutionCriterion::MaximalLengths => shortens(p, p2, q) || shortens(p, p2, r),
            SolutionCriterion::Perimeter => sign * ((d(p, q) + d(p, r)) - (d(p2, q) + d(p2, r))) > eps,
        })
    };
    let points: Vec<(Point2<f64>, usize)> = s.iter().map(|x| (x.p, x.loop_index)).collect();
    let mut filter = CandidateFilter::new(part, req);
    if req.fingers == 3 {
        for i in 0..n {
            for j in (i + 1)..n {
                for k in (j + 1)..n {
                    if point_ok(i, j, k) && point_ok(j, i, k) && point_ok(k, i, j) {
                        filter.consider(d(i, j) + d(j, k) + d(i, k), &[i, j, k], &points);
                    }
                }
            }
        }
    } else {
        // n fingers: every n-subset, its polygon in angular order about its
        // centroid; each point's sides are its two neighbours on it.
        let mut tuple = Vec::with_capacity(req.fingers);
        let mut visit = |t: &[usize]| {
            let c = t.iter().map(|&i| s[i].p.coords).sum::<Vector2<f64>>() / t.len() as f64;
            let mut poly = t.to_vec();
            poly.sort_by(|&a, &b| {
                let (u, v) = (s[a].p.coords - c, s[b].p.coords - c);
                u.y.atan2(u.x).total_cmp(&v.y.atan2(v.x))
            });
            let m = poly.len();
            let ok = (0..m).all(|k| point_ok(poly[k], poly[(k + m - 1) % m], poly[(k + 1) % m]));
            if ok {
                let perimeter = (0..m).map(|k| d(poly[k], poly[(k + 1) % m])).sum();
                filter.consider(perimeter, &poly, &points);
            }
        };
        subsets(n, req.fingers, 0, &mut tuple, &mut visit);
    }
    let (found, rejected) = filter.into_parts();
    finish(
        part,
        req,
        &curves,
        Search {
            started,
            searched: rfa_shared::msg::Searched::Samples(n),
            points: &points,
            found,
            rejected,
            certified: Default::default(),
            resolve: None,
            elements: None,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::{LoopKind, PartLoop};

    fn plate_with_hole(hole: Vec<[f64; 2]>) -> PartModel {
        PartModel::from_loops(
            "t",
            1.5,
            vec![
                PartLoop::new(
                    LoopKind::Outer,
                    false,
                    [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]]
                        .iter()
                        .map(|v| Point2::new(v[0], v[1]))
                        .collect(),
                ),
                PartLoop::new(LoopKind::Hole, true, hole.iter().map(|v| Point2::new(v[0], v[1])).collect()),
            ],
        )
        .unwrap()
    }

    #[test]
    fn triangle_hole_grasp_sits_in_the_offset_corners() {
        let part = plate_with_hole(vec![[20.0, 20.0], [80.0, 20.0], [40.0, 80.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 2.0;
        req.spacing_mm = 1.0;
        let (grasps, stats) = solve(&part, &req).unwrap();
        assert!(matches!(stats.searched, rfa_shared::msg::Searched::Samples(n) if n > 100), "{:?}", stats.searched);
        let best = &grasps[0];
        // Every finger of the best grasp wedges in a corner: two contacts each.
        for f in &best.fingers {
            assert_eq!(f.contacts_mm.len(), 2, "{f:?}");
        }
        // The centre triangle is the hole's triangle shrunk by the incircle offset.
        assert!(best.perimeter_mm > 150.0 && best.perimeter_mm < 60.0 + 72.1 + 63.3, "{}", best.perimeter_mm);
    }

    #[test]
    fn grasps_are_closed_in_3d_and_ranked_by_the_configured_weights() {
        let part = plate_with_hole(vec![[20.0, 20.0], [80.0, 20.0], [40.0, 80.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 2.0;
        req.min_perimeter_fraction = 0.5;
        let (grasps, _) = solve(&part, &req).unwrap();
        for g in &grasps {
            assert!(g.closure.first_order_3d && g.closure.rank_3d == 6, "{:?}", g.closure);
            assert!(g.quality.epsilon > 0.0, "{:?}", g.quality);
        }
        // Ranked by the sensitivity alone: the least sensitive first.
        req.ranking = rfa_shared::msg::RankingWeights { sensitivity: 1.0, perimeter: 0.0, ..Default::default() };
        let (by_sensitivity, _) = solve(&part, &req).unwrap();
        for w in by_sensitivity.windows(2) {
            assert!(w[0].quality.sensitivity_mm_per_mm <= w[1].quality.sensitivity_mm_per_mm + 1e-12);
            assert!(w[0].rank + 1 == w[1].rank);
        }
        // A groove so shallow that the flanks are nearly vertical still holds
        // the sheet across its plane; the 3-D rank stays 6.
        req.groove_included_angle_rad = 3.0;
        let (steep, _) = solve(&part, &req).unwrap();
        assert!(steep[0].closure.rank_3d == 6);
    }

    #[test]
    fn ferrari_canny_of_the_octahedron() {
        use nalgebra::Vector3;
        let w: Vec<Vector3<f64>> = [Vector3::x(), Vector3::y(), Vector3::z()].iter().flat_map(|e| [*e, -e]).collect();
        let eps = crate::certify::ferrari_canny(&w);
        assert!((eps - 1.0 / 3f64.sqrt()).abs() < 1e-12, "{eps}");
        // The origin on the hull's boundary: no disturbance margin.
        assert_eq!(crate::certify::ferrari_canny(&w[..5]), 0.0);
    }

    #[test]
    fn point_contacts_on_a_square_pick_three_corners() {
        let part = plate_with_hole(vec![[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 0.0;
        req.spacing_mm = 2.0;
        req.criterion = SolutionCriterion::Perimeter;
        let (grasps, _) = solve(&part, &req).unwrap();
        let best = grasps[0].perimeter_mm;
        assert!((best - (80.0 + 40.0 * 2f64.sqrt())).abs() < 1e-9, "{best}");
        // Four congruent corner triples tie for first.
        assert!(grasps.iter().filter(|g| (g.perimeter_mm - best).abs() < 1e-9).count() == 4);
    }

    #[test]
    fn returned_grasps_are_certified_and_a_circular_hole_is_discarded() {
        let part = plate_with_hole(vec![[20.0, 20.0], [80.0, 20.0], [40.0, 80.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 2.0;
        let (grasps, _) = solve(&part, &req).unwrap();
        for g in &grasps {
            assert!(g.closure.first_order && g.quality.lp_margin > 0.0, "{:?}", g.closure);
            assert!(g.quality.sensitivity_mm_per_mm.is_finite() && g.quality.sensitivity_mm_per_mm > 0.0);
        }
        // A circle: every inscribed triangle can turn about the centre.
        let circle: Vec<[f64; 2]> = (0..720)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 720.0;
                [50.0 + 30.0 * a.cos(), 50.0 + 30.0 * a.sin()]
            })
            .collect();
        let part = plate_with_hole(circle);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 0.0;
        req.spacing_mm = 2.0;
        match solve(&part, &req) {
            Err(SolveError::NoneClosed { .. }) => {}
            Ok((g, _)) => {
                panic!("a circular hole gave {} certified grasps, first {:?} {:?}", g.len(), g[0].closure, g[0].quality)
            }
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn small_rigid_motions_of_a_certified_grasp_make_a_finger_penetrate() {
        use rand::{Rng, SeedableRng};
        let part = plate_with_hole(vec![[20.0, 20.0], [80.0, 25.0], [70.0, 75.0], [30.0, 70.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 3.0;
        let (grasps, _) = solve(&part, &req).unwrap();
        let hole = &part.loops[1];
        let gap = |c: Point2<f64>| -> f64 {
            hole.edges()
                .map(|(a, b)| {
                    let ab = b - a;
                    let t = ((c - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                    (a + ab * t - c).norm()
                })
                .fold(f64::INFINITY, f64::min)
                - req.finger_radius_mm
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for g in grasps.iter().take(5) {
            let o = g.fingers.iter().map(|f| f.centre_mm.coords).sum::<nalgebra::Vector2<f64>>() / 3.0;
            for _ in 0..300 {
                // Move the part by a small rigid motion = move the fingers by its inverse.
                let (dx, dy, th) =
                    (rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05), rng.gen_range(-0.001..0.001));
                let m = nalgebra::Isometry2::new(nalgebra::Vector2::new(dx, dy), th);
                let worst = g
                    .fingers
                    .iter()
                    .map(|f| gap(Point2::from(o) + (m.inverse() * Point2::from(f.centre_mm.coords - o)).coords))
                    .fold(f64::INFINITY, f64::min);
                assert!(worst < 0.0, "motion ({dx}, {dy}, {th}) keeps every finger free: min gap {worst}");
            }
        }
    }

    #[test]
    fn four_fingers_take_the_four_corners_of_a_rectangular_hole() {
        let part = plate_with_hole(vec![[20.0, 20.0], [60.0, 20.0], [60.0, 50.0], [20.0, 50.0]]);
        for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
            let mut req = SolveRequest::new(part.id.clone());
            req.fingers = 4;
            req.finger_radius_mm = 2.0;
            req.spacing_mm = 2.0;
            req.criterion = criterion;
            let (g, _) = solve(&part, &req).unwrap();
            // The centre curve is the 36 x 26 mm rectangle inset by 2 mm.
            assert!((g[0].perimeter_mm - 2.0 * (36.0 + 26.0)).abs() < 1e-9, "{criterion:?}: {}", g[0].perimeter_mm);
            assert_eq!(g[0].fingers.len(), 4);
            for f in &g[0].fingers {
                assert_eq!(f.contacts_mm.len(), 2, "every finger wedges in a corner: {f:?}");
            }
            assert!(g[0].closure.first_order && g[0].closure.first_order_3d, "{:?}", g[0].closure);
        }
        // The exact solver is for three fingers, and says so.
        let mut req = SolveRequest::new(part.id.clone());
        req.fingers = 4;
        assert_eq!(crate::exact::solve_exact(&part, &req).unwrap_err(), SolveError::FingerCount(4));
    }

    #[test]
    fn bad_requests_are_refused() {
        let part = plate_with_hole(vec![[10.0, 10.0], [50.0, 10.0], [50.0, 50.0]]);
        let mut req = SolveRequest::new(part.id.clone());
        req.fingers = 7;
        assert_eq!(solve(&part, &req).unwrap_err(), SolveError::FingerCount(7));
        req.fingers = 2;
        assert_eq!(solve(&part, &req).unwrap_err(), SolveError::FingerCount(2));
        req.fingers = 3;
        req.spacing_mm = 0.0;
        assert!(matches!(solve(&part, &req).unwrap_err(), SolveError::Spacing(_)));
    }
}
