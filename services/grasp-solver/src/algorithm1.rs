//! Algorithm 1 of the seed paper, by brute force, for three fingers.
//!
//! 1. Each graspable loop's centre curve ([`crate::offset`]) is sampled so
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

use crate::curve::{CentreCurve, OffsetError};
use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector2, Vector3};
use rfa_shared::msg::{FingerPlan, Grasp, GraspMode, RejectedGrasp, SolutionCriterion, SolveRequest};
use rfa_shared::part::{LoopKind, PartModel};
use std::time::Instant;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    #[error("fingers = {0}: the exact solver handles 3 fingers, Algorithm 1 3 to 6 (algorithm = \"brute\", rfa solve --algorithm brute)")]
    FingerCount(usize),
    #[error("spacing_mm = {0} must be positive and at least 0.01 mm")]
    Spacing(f64),
    #[error("finger_radius_mm = {0} must be >= 0")]
    Radius(f64),
    #[error("part {part} has no graspable {what}; mark one graspable = true in its descriptor")]
    NothingToGrasp { part: String, what: &'static str },
    #[error("{samples} samples at spacing {spacing_mm} mm exceed the brute-force limit of {limit}; raise spacing_mm")]
    TooManySamples { samples: usize, spacing_mm: f64, limit: usize },
    #[error("the exact solver: {features} corners and curve elements exceed its limit of {limit}; simplify the graspable loops (exact arcs instead of many short edges), mark fewer loops graspable, or use algorithm = \"brute\" with a coarser spacing_mm")]
    TooManyFeatures { features: usize, limit: usize },
    #[error(transparent)]
    Offset(#[from] OffsetError),
    #[error("no {mode} grasp found for part {part}: no triple satisfies Algorithm 1 (try another criterion or loop)")]
    NoSolution { part: String, mode: String },
    #[error("{0}")]
    Unsupported(String),
    #[error("part {part}: none of the {candidates} best candidates (the best of perimeter {best_perimeter_mm:.3} mm) holds the part (form closure fails); mark other loops graspable, use another criterion, or, with algorithm = \"brute\" on smooth edges, use the exact solver (samples never sit exactly where the contact normals meet)")]
    NoneClosed { part: String, candidates: usize, best_perimeter_mm: f64 },
    #[error("part {part}: every held grasp has a convergent region below min_convergent_region_mm = {required_mm} mm (the largest is {largest_mm:.3} mm); lower it, reduce the positioning error, or mark other loops graspable")]
    NoneConvergent { part: String, largest_mm: f64, required_mm: f64 },
    #[error("part {part}: the sheet ({thickness_mm} mm) is not thinner than the fingers' grooves (groove_height_mm = {groove_height_mm}); use fingers with higher grooves (gripper.groove_height_mm)")]
    SheetTooThick { part: String, thickness_mm: f64, groove_height_mm: f64 },
}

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

#[derive(Debug, Clone, Default)]
pub struct SolveStats {
    pub samples: usize,
    pub solutions_found: usize,
    pub compute_time_s: f64,
    /// Largest-perimeter candidates discarded by step 4, with reasons.
    pub rejected: Vec<RejectedGrasp>,
}

/// Resolution (mm) of the convergent region's walk along the curves.
pub const CONVERGENCE_STEP_MM: f64 = 0.05;

/// How many rejected candidates are kept for display.
pub const REJECTED_KEPT: usize = 10;
/// How many candidates (best perimeter first) are certified at most.
pub const MAX_CERTIFIED: usize = 5000;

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

/// The curves of finger centres of the loops `req` grasps: the holes
/// inside-out, the outline outside-in, those marked graspable (shared by
/// both solvers and their certification's convergent region).
///
/// Errors: a loop too tight for the finger; nothing graspable.
pub(crate) fn grasped_curves(part: &PartModel, req: &SolveRequest) -> Result<Vec<CentreCurve>, SolveError> {
    let want = match req.mode {
        GraspMode::InsideOut => LoopKind::Hole,
        GraspMode::OutsideIn => LoopKind::Outer,
    };
    let mut curves = Vec::new();
    for (li, lp) in part.loops.iter().enumerate() {
        if lp.kind == want && lp.graspable {
            curves.push(CentreCurve::build(lp, li, req.finger_radius_mm)?);
        }
    }
    if curves.is_empty() {
        let what = match req.mode {
            GraspMode::InsideOut => "hole",
            GraspMode::OutsideIn => "outline",
        };
        return Err(SolveError::NothingToGrasp { part: part.id.to_string(), what });
    }
    Ok(curves)
}

/// Samples the centre curves (step 1).
fn discretize(curves: &[CentreCurve], req: &SolveRequest) -> Result<Vec<Sample>, SolveError> {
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

/// Why a candidate on a too steep sheet is rejected.
const UNREACHABLE_STEEP: &str =
    "unreachable: the sheet meets the fingers there at half the groove's included angle or more";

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
    finish(part, req, &curves, Search { started, searched: n, points: &points, found, rejected })
}

/// The sheet must fit the grooves (both solvers).
pub(crate) fn check_sheet(part: &PartModel, req: &SolveRequest) -> Result<(), SolveError> {
    if req.groove_height_mm > 0.0 && part.thickness_mm >= req.groove_height_mm {
        return Err(SolveError::SheetTooThick {
            part: part.id.to_string(),
            thickness_mm: part.thickness_mm,
            groove_height_mm: req.groove_height_mm,
        });
    }
    Ok(())
}

/// Step 4 shared by the solvers: a triple that passed step 3 is kept, or
/// rejected with its reason (unreachable on a steep sheet, fingers that
/// collide, collinear fingers).
pub(crate) struct CandidateFilter<'a> {
    part: &'a PartModel,
    min_sep: f64,
    min_height: f64,
    steep_limit_rad: f64,
    found: Vec<(f64, Vec<usize>)>,
    rejected: Vec<(f64, Vec<usize>, &'static str)>,
}

impl<'a> CandidateFilter<'a> {
    pub(crate) fn new(part: &'a PartModel, req: &SolveRequest) -> Self {
        CandidateFilter {
            part,
            min_sep: 2.0 * req.finger_radius_mm,
            min_height: part.thickness_mm.max(1.0),
            // The V grooves hold an edge whose sheet meets the fingers at
            // less than half the included angle (bent parts).
            steep_limit_rad: req.groove_included_angle_rad / 2.0,
            found: Vec::new(),
            rejected: Vec::new(),
        }
    }

    /// Considers the tuple `idx` of `points` (centre, loop index), in the
    /// order of its polygon.
    pub(crate) fn consider(&mut self, perimeter: f64, idx: &[usize], points: &[(Point2<f64>, usize)]) {
        let c: Vec<Point2<f64>> = idx.iter().map(|&i| points[i].0).collect();
        let steep = idx.iter().any(|&i| {
            self.part.loops.get(points[i].1).is_some_and(|l| l.sheet_angle_near(&points[i].0) >= self.steep_limit_rad)
        });
        let mut closest = f64::INFINITY;
        let mut farthest = (0.0, 0, 0);
        for a in 0..c.len() {
            for b in (a + 1)..c.len() {
                let d = (c[a] - c[b]).norm();
                closest = closest.min(d);
                if d > farthest.0 {
                    farthest = (d, a, b);
                }
            }
        }
        // Collinear: every finger within min_height of the line through the
        // two farthest apart (the part could turn about it).
        let (len, a, b) = farthest;
        let height = c
            .iter()
            .map(|p| {
                let (u, v) = (c[b] - c[a], p - c[a]);
                (u.x * v.y - u.y * v.x).abs() / len.max(1e-300)
            })
            .fold(0.0, f64::max);
        let reason = if steep {
            Some(UNREACHABLE_STEEP)
        } else if closest <= self.min_sep {
            Some("fingers-collide")
        } else if height < self.min_height {
            Some("collinear")
        } else {
            None
        };
        let idx = idx.to_vec();
        match reason {
            None => self.found.push((perimeter, idx)),
            Some(reason) => {
                self.rejected.push((perimeter, idx, reason));
                if self.rejected.len() > 4 * REJECTED_KEPT {
                    self.rejected.sort_by(|a, b| b.0.total_cmp(&a.0));
                    self.rejected.truncate(REJECTED_KEPT);
                }
            }
        }
    }

    pub(crate) fn into_parts(self) -> (Vec<(f64, Vec<usize>)>, Vec<(f64, Vec<usize>, &'static str)>) {
        (self.found, self.rejected)
    }
}

/// What a search hands to [`finish`].
pub(crate) struct Search<'a> {
    pub started: Instant,
    /// Samples (Algorithm 1) or corners and curve elements (exact) searched.
    pub searched: usize,
    /// Finger centres and their loops; the tuples below index into it.
    pub points: &'a [(Point2<f64>, usize)],
    /// Candidate tuples with their perimeters (mm).
    pub found: Vec<(f64, Vec<usize>)>,
    /// Tuples step 4 rejected, with the reason.
    pub rejected: Vec<(f64, Vec<usize>, &'static str)>,
}

/// Steps 5-6 shared by the solvers: rank the candidates of `search` by
/// perimeter, certify them best first, keep the closed ones within the
/// perimeter fraction, and measure their convergent regions on `curves`.
pub(crate) fn finish(
    part: &PartModel,
    req: &SolveRequest,
    curves: &[CentreCurve],
    search: Search,
) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    let Search { started, searched: n, points, mut found, mut rejected } = search;
    rejected.sort_by(|a, b| b.0.total_cmp(&a.0));
    rejected.truncate(REJECTED_KEPT);
    let rejected: Vec<RejectedGrasp> = rejected
        .into_iter()
        .map(|(perimeter_mm, idx, reason)| RejectedGrasp {
            centres_mm: idx.iter().map(|&i| points[i].0).collect(),
            perimeter_mm,
            reason: reason.into(),
        })
        .collect();
    let solutions_found = found.len();
    if found.is_empty() {
        return Err(SolveError::NoSolution { part: part.id.to_string(), mode: format!("{:?}", req.mode) });
    }
    found.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    // Step 6 (ours): certify each candidate, best perimeter first; keep the
    // closed ones whose perimeter is within the fraction of the best closed.
    let mut grasps: Vec<Grasp> = Vec::new();
    let mut not_closed: Vec<RejectedGrasp> = Vec::new();
    let mut best_closed: Option<f64> = None;
    for (tried, (perimeter, idx)) in found.iter().enumerate() {
        if grasps.len() >= req.max_results || tried >= MAX_CERTIFIED {
            break;
        }
        if let Some(best) = best_closed {
            if *perimeter < req.min_perimeter_fraction * best - 1e-9 {
                break;
            }
        }
        let pts: Vec<(Point2<f64>, usize)> = idx.iter().map(|&i| points[i]).collect();
        let mut g = make_grasp(part, req, grasps.len() + 1, *perimeter, &pts);
        // The seed's V grooves hold an edge whose sheet meets the fingers at
        // less than half the included angle (bent parts).
        let limit = req.groove_included_angle_rad / 2.0;
        let steep = g.fingers.iter().find_map(|f| {
            let l = part.loops.get(f.loop_index)?;
            f.contacts_mm.iter().map(|q| (q, l.sheet_angle_near(q))).find(|(_, a)| *a >= limit)
        });
        if let Some((q, angle)) = steep {
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!(
                        "unreachable: the sheet at ({:.2}, {:.2}) mm meets the fingers at {angle:.3} rad, not less than half the groove's angle ({limit:.3} rad)",
                        q.x, q.y
                    ),
                });
            }
            continue;
        }
        if req.gripper == rfa_shared::config::GripperKinematics::ParallelJaw {
            // The jaws fix the approach directions: each finger must still
            // press into its contacts.
            let centres: Vec<Point2<f64>> = g.fingers.iter().map(|f| f.centre_mm).collect();
            let reach = match rfa_shared::gripper::jaw_layout(&centres, req.mode) {
                None => Err(format!("unreachable: a parallel jaw carries 3 fingers, not {}", centres.len())),
                Some((dirs, _)) => g
                    .fingers
                    .iter()
                    .zip(&dirs)
                    .try_for_each(|(f, a)| rfa_shared::gripper::pushes_into_contacts(f, a))
                    .map(|()| dirs),
            };
            match reach {
                Ok(dirs) => {
                    for (f, a) in g.fingers.iter_mut().zip(dirs) {
                        f.approach = a;
                    }
                }
                Err(reason) => {
                    if not_closed.len() < REJECTED_KEPT {
                        not_closed.push(RejectedGrasp { centres_mm: centres, perimeter_mm: *perimeter, reason });
                    }
                    continue;
                }
            }
        }
        // Section 2.4: each finger's approach must lengthen (inside-out) or
        // shorten (outside-in) one of its sides.
        let centres: Vec<Point2<f64>> = g.fingers.iter().map(|f| f.centre_mm).collect();
        let approaches: Vec<Vector2<f64>> = g.fingers.iter().map(|f| f.approach).collect();
        if let Err(reason) = rfa_shared::gripper::approaches_converge(&centres, &approaches, req.mode) {
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp { centres_mm: centres, perimeter_mm: *perimeter, reason });
            }
            continue;
        }
        let (closure, quality) =
            crate::certify::certify_grasp(part, &g.fingers, req.finger_radius_mm, req.groove_included_angle_rad);
        if !closure.holds() {
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!("not-closed: {}", closure.reason.clone().unwrap_or_default()),
                });
            }
            continue;
        }
        if !closure.first_order_3d {
            let rank_3d = closure.rank_3d;
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!("not-closed-3d: the V-groove contact wrenches have rank {rank_3d} of 6 or no strictly positive balance"),
                });
            }
            continue;
        }
        best_closed.get_or_insert(*perimeter);
        g.closure = closure;
        g.quality = quality;
        grasps.push(g);
    }
    // How far each finger may start off and still be driven home.
    let sign = req.mode.sign();
    for g in &mut grasps {
        let own: Option<Vec<&CentreCurve>> =
            g.fingers.iter().map(|f| curves.iter().find(|c| c.loop_index == f.loop_index)).collect();
        if let Some(own) = own {
            let centres: Vec<Point2<f64>> = g.fingers.iter().map(|f| f.centre_mm).collect();
            g.quality.convergent_region_mm =
                crate::curve::convergent_region_mm(&own, &centres, sign, CONVERGENCE_STEP_MM);
        }
    }
    // Out of the plane the grooves' height less the sheet is the region.
    if req.groove_height_mm > 0.0 {
        for g in &mut grasps {
            g.quality.convergent_region_z_mm = req.groove_height_mm - part.thickness_mm;
        }
    }
    // Section 2.4: the convergent region must exceed the initial error, in
    // the plane and across it.
    let mut largest_region: Option<f64> = None;
    if req.min_convergent_region_mm > 0.0 {
        grasps.retain(|g| {
            let region = if req.groove_height_mm > 0.0 {
                g.quality.convergent_region_mm.min(g.quality.convergent_region_z_mm)
            } else {
                g.quality.convergent_region_mm
            };
            largest_region = Some(largest_region.unwrap_or(0.0).max(region));
            let keep = region >= req.min_convergent_region_mm;
            if !keep && not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: g.perimeter_mm,
                    reason: format!(
                        "convergent-region: {:.3} mm in the plane, {:.3} mm across it, less than min_convergent_region_mm = {:.3} (a finger started that far off is not driven back)",
                        g.quality.convergent_region_mm, g.quality.convergent_region_z_mm, req.min_convergent_region_mm
                    ),
                });
            }
            keep
        });
    }
    let best_closed = grasps.iter().map(|g| g.perimeter_mm).reduce(f64::max);
    // Rank by the configured score (the default: perimeter alone).
    if let Some(best) = best_closed {
        let w = req.ranking;
        for g in &mut grasps {
            let q = &g.quality;
            let sens = if q.sensitivity_mm_per_mm.is_finite() { q.sensitivity_mm_per_mm } else { 1e6 };
            g.quality.score = w.perimeter * g.perimeter_mm / best + w.lp_margin * q.lp_margin + w.epsilon * q.epsilon
                - w.sensitivity * sens
                + w.convergent_region * q.convergent_region_mm;
        }
        grasps.sort_by(|a, b| b.quality.score.total_cmp(&a.quality.score));
        for (i, g) in grasps.iter_mut().enumerate() {
            g.rank = i + 1;
        }
    }
    let mut rejected = rejected;
    rejected.extend(not_closed);
    rejected.sort_by(|a, b| b.perimeter_mm.total_cmp(&a.perimeter_mm));
    rejected.truncate(REJECTED_KEPT);
    if let (true, Some(largest_mm)) = (grasps.is_empty(), largest_region) {
        return Err(SolveError::NoneConvergent {
            part: part.id.to_string(),
            largest_mm,
            required_mm: req.min_convergent_region_mm,
        });
    }
    if grasps.is_empty() {
        return Err(SolveError::NoneClosed {
            part: part.id.to_string(),
            candidates: found.len().min(MAX_CERTIFIED),
            best_perimeter_mm: found[0].0,
        });
    }
    let stats = SolveStats { samples: n, solutions_found, compute_time_s: started.elapsed().as_secs_f64(), rejected };
    Ok((grasps, stats))
}

/// Contact points of a finger of radius r centred at `c`: the closest points
/// of the loop's edges that lie at distance r (two in a wedge corner).
fn contacts_of(part: &PartModel, loop_index: usize, c: Point2<f64>, r: f64) -> Vec<Point2<f64>> {
    let mut out: Vec<Point2<f64>> = Vec::new();
    for (q, _) in crate::certify::contacts_at(part, loop_index, c, r) {
        if out.iter().all(|o| (o - q).norm() > 1e-6) {
            out.push(q);
        }
    }
    out
}

fn make_grasp(
    part: &PartModel,
    req: &SolveRequest,
    rank: usize,
    perimeter: f64,
    pts: &[(Point2<f64>, usize)],
) -> Grasp {
    let n = pts.len();
    let centroid = Point2::from(pts.iter().map(|p| p.0.coords).sum::<Vector2<f64>>() / n as f64);
    let sign = req.mode.sign();
    let fingers = (0..n)
        .map(|i| {
            let (c, li) = pts[i];
            // Approach: the direction that lengthens both of this finger's
            // sides (its neighbours on the polygon) the most (inside-out),
            // or shortens them (outside-in).
            let mut a = Vector2::zeros();
            for j in [(i + n - 1) % n, (i + 1) % n] {
                a += (c - pts[j].0).normalize();
            }
            let approach = if a.norm() > 1e-12 { a.normalize() * sign } else { (c - centroid).normalize() * sign };
            let contacts_mm = contacts_of(part, li, c, req.finger_radius_mm);
            let height_mm = match (part.loops.get(li), contacts_mm.first()) {
                (Some(l), Some(q)) => l.sheet_height_near(q),
                _ => 0.0,
            };
            FingerPlan { centre_mm: c, contacts_mm, approach, loop_index: li, height_mm }
        })
        .collect();
    let x = pts[0].0 - centroid;
    let gripper_in_part = Isometry3::from_parts(
        Translation3::new(centroid.x, centroid.y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), x.y.atan2(x.x)),
    );
    Grasp {
        rank,
        mode: req.mode,
        fingers,
        perimeter_mm: perimeter,
        finger_radius_mm: req.finger_radius_mm,
        closure: Default::default(),
        quality: Default::default(),
        gripper_in_part,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::PartLoop;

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
        assert!(stats.samples > 100);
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
