//! The exact solver against Algorithm 1 and known answers.

use super::*;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rfa_shared::msg::GraspMode;
use rfa_shared::part::{LoopKind, PartLoop};

fn plate(hole: Vec<Point2<f64>>) -> PartModel {
    with_hole(PartLoop::new(LoopKind::Hole, true, hole))
}

/// The 80 x 60 mm rectangular hole of several tests.
fn rectangular_hole() -> PartModel {
    plate(vec![Point2::new(60.0, 40.0), Point2::new(140.0, 40.0), Point2::new(140.0, 100.0), Point2::new(60.0, 100.0)])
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
fn fast_atan2_is_within_its_error() {
    let mut worst: f64 = 0.0;
    for k in 0..200_000 {
        let t = k as f64 / 200_000.0 * TAU - std::f64::consts::PI;
        for r in [1e-6, 1.0, 1e6] {
            let (y, x) = (r * t.sin(), r * t.cos());
            let d = (fast_atan2(y, x) - y.atan2(x) + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
            worst = worst.max(d.abs());
        }
    }
    assert!(worst < FAST_ATAN2_ERR, "{worst}");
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
    let part = rectangular_hole();
    let mut req = SolveRequest::new(part.id.clone());
    req.criterion = SolutionCriterion::Perimeter;
    req.finger_radius_mm = 3.0;
    let (g, _) = solve_exact(&part, &req).unwrap();
    // Four congruent triples of three corners of the shrunk 74 x 54 rectangle.
    let best = 74.0 + 54.0 + (74.0f64.powi(2) + 54.0f64.powi(2)).sqrt();
    assert!((g[0].perimeter_mm - best).abs() < 1e-9);
    assert_eq!(g.iter().filter(|x| (x.perimeter_mm - best).abs() < 1e-9).count(), 4);
}

fn filleted_rect_hole(x0: f64, y0: f64, w: f64, h: f64, f: f64) -> PartLoop {
    crate::reference::filleted_rectangle_hole(x0, y0, w, h, f, 8)
}

fn with_hole(hole: PartLoop) -> PartModel {
    let outer = PartLoop::new(
        LoopKind::Outer,
        false,
        vec![Point2::new(0.0, 0.0), Point2::new(200.0, 0.0), Point2::new(200.0, 150.0), Point2::new(0.0, 150.0)],
    );
    PartModel::from_loops("t", 1.5, vec![outer, hole]).unwrap()
}

/// Groups grasps whose fingers all lie within `link` of each other's (a
/// chain of neighbouring samples); returns each group's best grasp.
fn cluster_bests(grasps: &[Grasp], link: f64) -> Vec<&Grasp> {
    let same = |a: &Grasp, b: &Grasp, tol: f64| {
        a.fingers.iter().all(|f| b.fingers.iter().any(|g| (g.centre_mm - f.centre_mm).norm() <= tol))
    };
    let mut label: Vec<usize> = (0..grasps.len()).collect();
    fn root(l: &mut [usize], mut i: usize) -> usize {
        while l[i] != i {
            l[i] = l[l[i]];
            i = l[i];
        }
        i
    }
    for i in 0..grasps.len() {
        for j in 0..i {
            if same(&grasps[i], &grasps[j], link) {
                let (a, b) = (root(&mut label, i), root(&mut label, j));
                label[a] = b;
            }
        }
    }
    let mut best: std::collections::BTreeMap<usize, usize> = Default::default();
    for i in 0..grasps.len() {
        let r = root(&mut label, i);
        let e = best.entry(r).or_insert(i);
        if grasps[i].perimeter_mm > grasps[*e].perimeter_mm {
            *e = i;
        }
    }
    best.values().map(|&i| &grasps[i]).collect()
}

#[test]
fn maximal_lengths_clusters_agree_with_algorithm1() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let (mut clusters, mut matched) = (0, 0);
    for _ in 0..8 {
        let part = plate(random_convex_hole(&mut rng));
        let mut req = SolveRequest::new(part.id.clone());
        req.criterion = SolutionCriterion::MaximalLengths;
        req.finger_radius_mm = 3.0;
        req.spacing_mm = 0.5;
        req.max_results = 100_000;
        let (b, _) = crate::algorithm1::solve(&part, &req).unwrap();
        let (e, _) = solve_exact(&part, &req).unwrap();
        assert!((b[0].perimeter_mm - e[0].perimeter_mm).abs() <= req.spacing_mm);
        for g in cluster_bests(&b, 1.5 * req.spacing_mm) {
            clusters += 1;
            let hit = e.iter().any(|x| {
                x.perimeter_mm >= g.perimeter_mm - req.spacing_mm
                    && g.fingers
                        .iter()
                        .all(|f| x.fingers.iter().any(|y| (y.centre_mm - f.centre_mm).norm() <= 2.0 * req.spacing_mm))
            });
            matched += hit as usize;
            // The brute force's best cluster is always found.
            assert!(hit || g.perimeter_mm < b[0].perimeter_mm - 1e-9, "best cluster missed");
        }
    }
    // Algorithm 1's samples break thin regions into islands and stop
    // short of wedge corners, where the exact solver's (better) triple
    // lies beyond the matching tolerance (see the module doc).
    assert!(matched * 100 >= clusters * 90, "{matched} of {clusters} clusters found");
}

#[test]
fn a_filleted_cut_out_is_held_at_its_analytic_maximum_by_curvature() {
    let part = with_hole(filleted_rect_hole(55.0, 40.0, 90.0, 65.0, 5.0));
    let mut req = SolveRequest::new(part.id.clone());
    req.criterion = SolutionCriterion::Perimeter;
    req.finger_radius_mm = 3.0;
    let (g, _) = solve_exact(&part, &req).unwrap();
    let centres =
        [Point2::new(60.0, 45.0), Point2::new(60.0, 100.0), Point2::new(140.0, 100.0), Point2::new(140.0, 45.0)];
    let analytic = crate::reference::max_perimeter_on_three_of_four_circles(centres, 2.0);
    assert!((g[0].perimeter_mm - analytic).abs() < 0.01, "{} vs {analytic}", g[0].perimeter_mm);
    // Three fingers on smooth fillets: first order leaves the rotation
    // about the incentre, curvature holds it.
    let c = &g[0].closure;
    assert!(!c.first_order && c.second_order && c.curvature_form_per_mm < 0.0, "{c:?}");
    assert!(c.first_order_3d && c.rank_3d == 5, "{c:?}");
    // Algorithm 1 on the same exact curve agrees within its spacing;
    // its samples never sit exactly where the normals meet, so none of
    // them certifies (it reports its best candidate).
    let mut brute = req.clone();
    brute.spacing_mm = 0.5;
    let best = match crate::algorithm1::solve(&part, &brute) {
        Ok((b, _)) => b[0].perimeter_mm,
        Err(SolveError::NoneClosed { best_perimeter_mm, .. }) => best_perimeter_mm,
        Err(e) => panic!("{e}"),
    };
    assert!((best - g[0].perimeter_mm).abs() <= brute.spacing_mm, "{best} vs {}", g[0].perimeter_mm);
}

#[test]
fn second_order_grasps_resist_every_small_rigid_motion() {
    use rand::Rng;
    let part = with_hole(filleted_rect_hole(55.0, 40.0, 90.0, 65.0, 5.0));
    let mut req = SolveRequest::new(part.id.clone());
    req.finger_radius_mm = 3.0;
    let (grasps, _) = solve_exact(&part, &req).unwrap();
    let hole = &part.loops[1];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut tested = 0;
    for g in grasps.iter().filter(|g| g.closure.second_order) {
        tested += 1;
        let o = g.fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / 3.0;
        for _ in 0..300 {
            let (dx, dy, th) = (rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05), rng.gen_range(-0.002..0.002));
            let m = nalgebra::Isometry2::new(Vector2::new(dx, dy), th);
            let worst = g
                .fingers
                .iter()
                .map(|f| {
                    let c = Point2::from(o) + (m.inverse() * Point2::from(f.centre_mm.coords - o)).coords;
                    hole.distance_to_boundary_mm(&c) - req.finger_radius_mm
                })
                .fold(f64::INFINITY, f64::min);
            assert!(worst < 0.0, "motion ({dx}, {dy}, {th}) keeps every finger free: min gap {worst}");
        }
        // The one motion first order leaves free: turning about the
        // point where the contact normals meet. Curvature must make a
        // finger penetrate whichever way and however little it turns.
        let line = |f: &rfa_shared::msg::FingerPlan| {
            let n = f.contacts_mm[0] - f.centre_mm;
            (Vector2::new(-n.y, n.x), Vector2::new(-n.y, n.x).dot(&f.centre_mm.coords))
        };
        let ((n1, c1), (n2, c2)) = (line(&g.fingers[0]), line(&g.fingers[1]));
        let det = n1.x * n2.y - n1.y * n2.x;
        let q = Point2::new((c1 * n2.y - c2 * n1.y) / det, (n1.x * c2 - n2.x * c1) / det);
        for th in [-1e-2, -3e-3, -1e-3, 1e-3, 3e-3, 1e-2] {
            let turn = nalgebra::Rotation2::new(-th);
            let worst = g
                .fingers
                .iter()
                .map(|f| hole.distance_to_boundary_mm(&(q + turn * (f.centre_mm - q))) - req.finger_radius_mm)
                .fold(f64::INFINITY, f64::min);
            assert!(
                worst < 0.0,
                "{:.3} mm grasp: turning {th} rad about {q} keeps every finger free: min gap {worst}",
                g.perimeter_mm
            );
        }
    }
    assert!(tested >= 4, "only {tested} second-order grasps to test");
}

#[test]
fn a_circular_hole_is_discarded() {
    let hole = crate::reference::round_hole(Point2::new(100.0, 75.0), 30.0, 36, true);
    let part = with_hole(hole);
    for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
        let mut req = SolveRequest::new(part.id.clone());
        req.criterion = criterion;
        req.finger_radius_mm = 3.0;
        match solve_exact(&part, &req) {
            Err(SolveError::NoneClosed { .. } | SolveError::NoSolution { .. }) => {}
            other => panic!("{criterion:?}: a circular hole gave {:?}", other.map(|g| g.0.len())),
        }
    }
}

#[test]
fn a_slot_grasped_outside_in() {
    // A 120 x 30 mm slot (stadium), counter-clockwise, arcs exact.
    let (l, r) = (90.0, 15.0);
    let mut v = Vec::new();
    let mut arcs = Vec::new();
    for (cx, start) in [(l + r, -90.0f64), (r, 90.0)] {
        arcs.push(rfa_shared::part::LoopArc {
            first_vertex: v.len(),
            edge_count: 12,
            centre_mm: Point2::new(cx, r),
            radius_mm: r,
        });
        for k in 0..=12 {
            let a = (start + 180.0 * k as f64 / 12.0).to_radians();
            v.push(Point2::new(cx + r * a.cos(), r + r * a.sin()));
        }
    }
    let mut outline = PartLoop::new(LoopKind::Outer, true, v);
    outline.arcs = arcs;
    let part = PartModel::from_loops("slot", 1.5, vec![outline]).unwrap();
    // (best candidate's perimeter, held); no candidate at all: (0, false).
    let best_candidate = |r: Result<(Vec<Grasp>, SolveStats), SolveError>| match r {
        Ok((g, _)) => (g[0].perimeter_mm, true),
        Err(SolveError::NoneClosed { best_perimeter_mm, .. }) => (best_perimeter_mm, false),
        Err(SolveError::NoSolution { .. }) => (0.0, false),
        Err(e) => panic!("{e}"),
    };
    for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
        let mut req = SolveRequest::new(part.id.clone());
        req.mode = GraspMode::OutsideIn;
        req.criterion = criterion;
        req.finger_radius_mm = 3.0;
        req.spacing_mm = 0.5;
        let (e, held) = best_candidate(solve_exact(&part, &req));
        let (b, _) = best_candidate(crate::algorithm1::solve(&part, &req));
        assert!((b - e).abs() <= req.spacing_mm, "{criterion:?}: brute {b} exact {e}");
        // Where the best candidates (maximal lengths: two fingers round one
        // end, one at the other's tip) are not held, the error says so:
        // every normal passes through the first end's centre and the part
        // pivots about it. (Perimeter: no strict local minimum at all.)
        if !held && e > 0.0 {
            let err = solve_exact(&part, &req).unwrap_err().to_string();
            assert!(err.contains("not-closed: not closed"), "{err}");
        }
    }
    // With V notches in its outline (the shipped plate's), outside-in grasps hold,
    // and the two solvers agree.
    let outline: Vec<Point2<f64>> = [
        [0.0, 0.0],
        [95.0, 0.0],
        [100.0, 6.0],
        [105.0, 0.0],
        [200.0, 0.0],
        [200.0, 150.0],
        [145.0, 150.0],
        [140.0, 144.0],
        [135.0, 150.0],
        [65.0, 150.0],
        [60.0, 144.0],
        [55.0, 150.0],
        [0.0, 150.0],
    ]
    .iter()
    .map(|v| Point2::new(v[0], v[1]))
    .collect();
    let part = PartModel::from_loops("notched", 1.5, vec![PartLoop::new(LoopKind::Outer, true, outline)]).unwrap();
    for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
        let mut req = SolveRequest::new(part.id.clone());
        req.mode = GraspMode::OutsideIn;
        req.criterion = criterion;
        req.finger_radius_mm = 3.0;
        req.spacing_mm = 0.5;
        let (e, _) = solve_exact(&part, &req).unwrap();
        let (b, _) = crate::algorithm1::solve(&part, &req).unwrap();
        // Maximal lengths: the best held triples have two fingers on the
        // straight edges next to two corners and one rolling round a
        // third, held at second order; the region goes on past the
        // corners, where it is not held, and the exact solver walks in
        // from there (see `walk_seeds`). That best lies on the held
        // set's edge, not at a stationary point, so the samples lose to
        // first order: up to a spacing along each of the two fingers
        // that move, each side changing at most as fast as a finger.
        // Never worse than the samples, but for the walk's last bisection
        // (10⁻³ mm along two fingers).
        const WALK_TOL: f64 = 4e-3;
        let tolerance = match criterion {
            SolutionCriterion::Perimeter => req.spacing_mm,
            SolutionCriterion::MaximalLengths => 2.0 * req.spacing_mm,
        };
        assert!(
            e[0].perimeter_mm >= b[0].perimeter_mm - WALK_TOL && e[0].perimeter_mm - b[0].perimeter_mm <= tolerance,
            "{criterion:?}: brute {} exact {}",
            b[0].perimeter_mm,
            e[0].perimeter_mm
        );
        for g in &e {
            assert!(g.closure.holds() && g.closure.first_order_3d, "{:?}", g.closure);
        }
    }
}

#[test]
fn grasps_below_the_required_convergent_region_are_rejected() {
    let part = rectangular_hole();
    let mut req = SolveRequest::new(part.id.clone());
    req.finger_radius_mm = 3.0;
    let (all, _) = solve_exact(&part, &req).unwrap();
    // A corner finger can start anywhere along its two edges up to where
    // its sides stop falling: tens of mm here.
    assert!(all[0].quality.convergent_region_mm > 10.0, "{:?}", all[0].quality);
    req.min_convergent_region_mm = 5.0;
    let (kept, stats) = solve_exact(&part, &req).unwrap();
    assert!(kept.iter().all(|g| g.quality.convergent_region_mm >= 5.0));
    if kept.len() < all.len() {
        assert!(stats.rejected.iter().any(|r| r.reason.starts_with("convergent-region")), "{:?}", stats.rejected);
    }
    req.min_convergent_region_mm = 1e4;
    assert!(matches!(solve_exact(&part, &req), Err(SolveError::NoneConvergent { .. })));
    // Across the plane: the grooves' height less the 1.5 mm sheet.
    req.min_convergent_region_mm = 0.0;
    req.groove_height_mm = 4.0;
    let (g, _) = solve_exact(&part, &req).unwrap();
    assert!((g[0].quality.convergent_region_z_mm - 2.5).abs() < 1e-12);
    req.min_convergent_region_mm = 3.0;
    assert!(matches!(solve_exact(&part, &req), Err(SolveError::NoneConvergent { .. })));
    req.groove_height_mm = 1.5;
    assert!(matches!(solve_exact(&part, &req), Err(SolveError::SheetTooThick { .. })));
    assert!(matches!(crate::algorithm1::solve(&part, &req), Err(SolveError::SheetTooThick { .. })));
}

/// A regular `n`-gon of circumradius `r` about (100, 75), turned `turn` rad.
fn regular_hole(n: usize, r: f64, turn: f64) -> Vec<Point2<f64>> {
    (0..n)
        .map(|k| {
            let a = turn + k as f64 * TAU / n as f64;
            Point2::new(100.0 + r * a.cos(), 75.0 + r * a.sin())
        })
        .collect()
}

#[test]
fn deferred_walks_give_the_same_grasps() {
    // Sharp-cornered cut-outs (where walks run along lines and are
    // deferred), symmetric and not, filleted ones (arcs: none deferred),
    // both criteria and both grippers; every output with deferral is the
    // one without, to the bit.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut parts: Vec<PartModel> = (0..24).map(|_| plate(random_convex_hole(&mut rng))).collect();
    for (n, turn) in [(6, 0.2), (5, 0.0), (8, 0.1), (3, 0.7), (4, 0.3)] {
        parts.push(plate(regular_hole(n, 40.0, turn)));
    }
    parts.push(with_hole(filleted_rect_hole(55.0, 40.0, 90.0, 65.0, 5.0)));
    parts.push(with_hole(filleted_rect_hole(60.0, 45.0, 70.0, 50.0, 2.0)));
    let mut total = Deferrals::default();
    let mut compared = 0;
    for part in &parts {
        for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
            for gripper in
                [rfa_shared::config::GripperKinematics::Independent, rfa_shared::config::GripperKinematics::ParallelJaw]
            {
                let mut req = SolveRequest::new(part.id.clone());
                req.criterion = criterion;
                req.gripper = gripper;
                req.finger_radius_mm = 3.0;
                let mut count = Deferrals::default();
                let deferring = solve_exact_deferring(part, &req, true, &mut count);
                let at_once = solve_exact_deferring(part, &req, false, &mut Deferrals::default());
                let show = |r: &Result<(Vec<Grasp>, SolveStats), SolveError>| match r {
                    Ok((g, st)) => {
                        format!(
                            "{} {:?} {:?} {}",
                            serde_json::to_string(g).unwrap(),
                            st.rejected,
                            st.searched,
                            st.solutions_found
                        )
                    }
                    Err(e) => format!("error: {e}"),
                };
                assert_eq!(
                    show(&deferring),
                    show(&at_once),
                    "{criterion:?} {gripper:?} on {:?}",
                    part.loops[1].vertices_mm
                );
                total.deferred += count.deferred;
                total.bisected += count.bisected;
                compared += 1;
            }
        }
    }
    // Both paths taken: walks left unbisected, and some of them reached.
    assert!(total.deferred > total.bisected && total.bisected > 0, "{total:?} over {compared} solves");
}

#[test]
fn a_straight_walks_bound_holds_and_curved_walks_have_none() {
    // The walks of the solves above, bisected: the triple found never has
    // more perimeter than the bound from the bracket's ends.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut bounded, mut unbounded) = (0, 0);
    for part in (0..12)
        .map(|_| plate(random_convex_hole(&mut rng)))
        .chain([plate(regular_hole(6, 40.0, 0.2)), with_hole(filleted_rect_hole(55.0, 40.0, 90.0, 65.0, 5.0))])
    {
        let mut req = SolveRequest::new(part.id.clone());
        req.finger_radius_mm = 3.0;
        // (Random holes too tight for the finger have no curves.)
        let Ok(curves) = crate::pipeline::grasped_curves(&part, &req) else { continue };
        let set = FeatureSet::new(&part, &req, &curves).unwrap();
        let tests = ClosureTests::new(&part, &req);
        let mut scratch = TripleScratch::default();
        for &(_, idx) in &set.triples() {
            let Some(()) = set.triple_candidates(idx, false, &mut scratch) else { continue };
            for (pts, walk) in std::mem::take(&mut scratch.found) {
                let Some(walk) = walk else { continue };
                let loops = idx.map(|i| set.feats[i].loop_index());
                let test = HeldTest::new(&tests, loops);
                if test.held(&pts) {
                    continue;
                }
                let Some(bracket) = bracket_held(&walk, req.criterion, set.sign, &|p| test.held(p)) else { continue };
                let p = bisect_held(&walk, &bracket, req.criterion, set.sign, &|p| test.held(p));
                match walk_perimeter_bound(&walk, &bracket) {
                    Some(bound) => {
                        assert!(perimeter_of(&p) <= bound, "{} > {bound}", perimeter_of(&p));
                        bounded += 1;
                    }
                    None => {
                        // Only walks with a point on an arc, or three smooth contacts.
                        assert!(
                            walk.fs.iter().any(|f| matches!(f, Feature::Element { e: Element::Arc { .. }, .. }))
                                || walk.fs.iter().all(|f| matches!(f, Feature::Element { .. }))
                        );
                        unbounded += 1;
                    }
                }
            }
        }
    }
    assert!(bounded > 10 && unbounded > 0, "{bounded} bounded, {unbounded} not");
}

#[test]
fn the_single_unknowns_newton_step_is_the_padded_inverses_to_the_bit() {
    // Newton's step for one unknown skips the padded 3×3 inverse; it must be
    // the step that inverse gives, bit for bit, wherever it is taken, and
    // left to the inverse's path wherever that path would not take it.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
    let (mut taken, mut left) = (0, 0);
    for n in 0..200_000 {
        let j = match n % 5 {
            0 => rng.gen_range(-1.0..1.0),
            1 => rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-16..16)),
            2 => rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-320..300)),
            3 => [0.0, -0.0, f64::INFINITY, f64::NAN, 1e-12, -1e-12, 1.0000000001e-12][rng.gen_range(0..7)],
            _ => rng.gen_range(-1e-11..1e-11),
        };
        let r0 = rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-12..3));
        let mut jac = Matrix3::zeros();
        jac[(0, 0)] = j;
        let r = [r0, 0.0, 0.0];
        let mut square = jac;
        square[(1, 1)] = 1.0;
        square[(2, 2)] = 1.0;
        let padded = square
            .try_inverse()
            .filter(|inv| inv.iter().all(|v| v.is_finite() && v.abs() < 1e12))
            .map(|inv| -(inv * Vector3::new(r[0], r[1], r[2])));
        match single_step(&jac, &r, 1) {
            Some(step) => {
                taken += 1;
                let want = padded.expect("the padded inverse's path takes this step too");
                assert_eq!(step[0].to_bits(), want[0].to_bits(), "j = {j:e}, r = {r0:e}");
            }
            None => {
                left += 1;
                assert!(padded.is_none(), "j = {j:e}: the padded inverse's path takes a step the shortcut leaves");
            }
        }
        assert!(single_step(&jac, &r, 2).is_none());
    }
    assert!(taken > 100_000 && left > 10_000, "both paths met: {taken} taken, {left} left");
}

#[test]
fn roots_with_the_same_points_and_motions_are_accepted_alike() {
    // The scan checks a root that an earlier rule system found to the bit
    // only once (`FeatureSet::triple_candidates`): right only while
    // `accept` sees a root's rules through its points' motions alone. Every
    // root of every rule system, on random and regular sharp holes and a
    // filleted one, both criteria and modes, against the same root under
    // every other choice of rules with the same motions.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    let (mut compared, mut accepted) = (0usize, 0usize);
    let parts = (0..6)
        .map(|_| plate(random_convex_hole(&mut rng)))
        .chain([plate(regular_hole(6, 40.0, 0.2)), with_hole(filleted_rect_hole(55.0, 40.0, 90.0, 65.0, 5.0))]);
    for part in parts {
        for criterion in [SolutionCriterion::MaximalLengths, SolutionCriterion::Perimeter] {
            for mode in [GraspMode::InsideOut, GraspMode::OutsideIn] {
                let mut req = SolveRequest::new(part.id.clone());
                (req.finger_radius_mm, req.criterion, req.mode) = (3.0, criterion, mode);
                let Ok(curves) = crate::pipeline::grasped_curves(&part, &req) else { continue };
                let set = FeatureSet::new(&part, &req, &curves).unwrap();
                for &(_, idx) in &set.triples() {
                    let fs: [Feature; 3] = idx.map(|i| set.feats[i]);
                    let tbox: [Aabb; 3] = idx.map(|i| set.boxes[i]);
                    let choices: [Vec<Option<Rule>>; 3] = std::array::from_fn(|i| {
                        let mut rules = Vec::new();
                        set.rule_choices(idx, &fs, &tbox, i, &mut rules);
                        rules
                    });
                    let mut roots = Vec::new();
                    solve_rule_choices(&fs, &choices, &mut roots);
                    for (rules, s) in roots {
                        let want = accept(&fs, &rules, s, criterion, set.sign);
                        accepted += usize::from(want.is_some());
                        // Other rules with each point's motion: a foot or
                        // axis point under the other foot or axis rules, a
                        // stationary or "apart" point under the other.
                        let others = |i: usize| -> Vec<Option<Rule>> {
                            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                            match rules[i] {
                                Some(Rule::Foot(_) | Rule::Axis { .. }) => vec![
                                    Some(Rule::Foot(j)),
                                    Some(Rule::Foot(k)),
                                    Some(Rule::Axis { corner: j, leave: 1, far: true }),
                                ],
                                Some(Rule::Stationary | Rule::Apart(..)) => {
                                    vec![Some(Rule::Stationary), Some(Rule::Apart(k, apart_mm(3.0)))]
                                }
                                r => vec![r],
                            }
                        };
                        for a in others(0) {
                            for b in others(1) {
                                for c in others(2) {
                                    let other = [a, b, c];
                                    assert_eq!(motions(&other), motions(&rules));
                                    let got = accept(&fs, &other, s, criterion, set.sign);
                                    let seen = |r: &Option<([Point2<f64>; 3], Option<Walk>)>| {
                                        r.as_ref()
                                            .map(|(p, w)| (p.map(|q| q.coords.map(f64::to_bits)), w.map(|w| w.combo)))
                                    };
                                    assert_eq!(
                                        seen(&got),
                                        seen(&want),
                                        "{idx:?}: {rules:?} against {other:?} at {s:?}"
                                    );
                                    compared += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(compared > 10_000 && accepted > 500, "{compared} compared, {accepted} accepted");
}
