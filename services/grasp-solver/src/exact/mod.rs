//! The exact solver: Algorithm 1's solutions found on the exact curves of
//! finger centres (lines and arcs, [`crate::curve`]) instead of samples.
//!
//! Facts it rests on (three fingers, positions p₀, p₁, p₂, each on a
//! corner or inside a smooth element of a centre curve):
//! - On a straight element the distance to a fixed point is convex, so the
//!   perimeter has no interior maximum there; on arcs it can, where the
//!   perimeter is stationary: `t · (u_ij + u_ik) = 0` (t the tangent, u_ij
//!   the unit vector from p_j to p_i).
//! - Under the maximal-lengths criterion a point inside an element is a
//!   solution when its two sides change in opposite senses along the
//!   tangent; the solution set is then a region whose best perimeter lies
//!   where a side is momentarily constant: `t_i · (p_i − p_j) = 0` (p_i
//!   at the foot of p_j).
//!
//! So a solution cluster's best triple has each point on a corner, or
//! on an element where one of these equations holds. For each triple of
//! features (corners and elements) and each choice of equation per element
//! point, the solver solves the system (Newton's method, at most three
//! unknowns, several starts), keeps the roots inside their elements, nudges
//! the foot points 10⁻⁴ mm into the region they bound, and keeps the
//! triples that satisfy the criterion strictly (first-order derivatives,
//! second order where the first vanishes). Feature triples whose bounding
//! boxes cannot reach the perimeter fraction of the best found are skipped.
//! Candidates are then filtered and certified as Algorithm 1's are
//! ([`crate::pipeline::finish`]).
//!
//! Three smooth contacts (no corner) hold only at second order, where
//! their normals meet in one point and curvature stops the turn about it;
//! the curvature changes where an element meets the next smoothly, so the
//! held part of a region can end next to such a junction while the lengths
//! grow on past it. For those triples the solver also seeds walks at
//! element ends (two points at ends or one at the other's foot) along
//! which the third point is kept where its normal passes through the
//! others' ([`Bracket`]).
//!
//! A corner finger's own test bounds regions too: where, leaving along one
//! of its edges, its side to another point is momentarily constant (that
//! point on the line through the corner across the edge, `Rule::Axis`).
//!
//! Known gap: regions cut by the closure test of a triple with a corner
//! (four or more contacts, held at first order) are entered only from
//! their foot points, so a best triple elsewhere on the held part's edge
//! is not an equation of its own (not met in the tests).
//!
//! Against Algorithm 1 (0.5 mm) on 20 random holes: 66 clusters, the
//! exact solver at all but three, never the best, and those three are the
//! samples' doing: two stop a few spacings short of a wedge corner where
//! the exact solver's better triple sits (they meet at 0.1 mm), and one is
//! an island of samples on a thin region (one finger within a fraction of
//! a millimetre of another's foot) that rises, unbroken in the continuum,
//! to the exact solver's better triple 4 mm away.
//!
//! Entry point: [`solve_exact`], same request and reply as
//! [`crate::algorithm1::solve`]. Performance: O(F³) feature triples in the
//! number F of corners and elements (tens on a real part, against the
//! thousands of samples of Algorithm 1), most pruned by the bound.
//!
//! ## Layout
//! - this module: [`solve_exact`], the pipeline from features to certified
//!   grasps, and the lazy closure test of the candidates;
//! - `features`: corners and elements of the centre curves, the triples
//!   worth solving;
//! - `bounds`: boxes and angle ranges that prune triples before solving;
//! - `rules`: the equations that place a solution's points and their
//!   solution per triple, and the criterion's strict test;
//! - `walk`: walks along the held triples of three smooth contacts;
//! - `tests`: against Algorithm 1 and known answers.

use crate::curve::{CentreCurve, Element};
use crate::pipeline::{check_sheet, finish, grasped_curves, CandidateFilter, Resolved, Search, SolveError, SolveStats};
use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use rfa_shared::msg::{Closure, Grasp, GraspQuality, SolutionCriterion, SolveRequest};
use rfa_shared::part::PartModel;
use std::time::Instant;

mod bounds;
mod features;
mod rules;
#[cfg(test)]
mod tests;
mod walk;

use bounds::*;
use features::*;
use rules::*;
use walk::*;

/// Most corners and curve elements the exact solver takes (its cost grows
/// as their cube): a finely tessellated outline should be simplified, or
/// given exact arcs, first.
pub const MAX_FEATURES: usize = 600;

/// How far a point on a solution region's boundary is moved into it (mm).
pub const NUDGE_MM: f64 = 1e-4;

/// Solves `req` exactly: inside-out or outside-in, either criterion, three fingers.
///
/// Errors: the same as Algorithm 1's.
pub fn solve_exact(part: &PartModel, req: &SolveRequest) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    solve_exact_deferring(part, req, true, &mut Deferrals::default())
}

/// How many walks a solve left unbisected ([`Candidate::deferred`]) and
/// how many of those `finish` reached and bisected.
#[derive(Debug, Default, Clone, Copy)]
struct Deferrals {
    deferred: usize,
    bisected: usize,
}

/// [`solve_exact`], its walks' bisections deferred or not (the same
/// grasps either way), counting the deferrals into `count`.
fn solve_exact_deferring(
    part: &PartModel,
    req: &SolveRequest,
    defer_walks: bool,
    count: &mut Deferrals,
) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    let started = Instant::now();
    if req.fingers != 3 {
        return Err(SolveError::FingerCount(req.fingers));
    }
    if !(req.finger_radius_mm >= 0.0) {
        return Err(SolveError::Radius(req.finger_radius_mm));
    }
    check_sheet(part, req)?;
    let curves = grasped_curves(part, req)?;
    let set = FeatureSet::new(part, req, &curves)?;
    let triples = set.triples();
    // Candidates from the triples, best bound first; `next` is where the
    // scan stopped, so a search down to a lower floor resumes there.
    // (Room for the candidates of most parts at once: a candidate is a few
    // hundred bytes, and growing the vector copies them all.)
    let mut cands: Vec<Candidate> = Vec::with_capacity(128);
    let mut best: f64 = 0.0;
    let mut next = 0;
    let (with_unheld, skipped_unheld) = (std::cell::Cell::new(false), std::cell::Cell::new(false));
    let mut scratch = TripleScratch::default();
    let mut scan = |floor: f64, cands: &mut Vec<Candidate>, next: &mut usize| {
        while *next < triples.len() {
            let (bound, idx) = triples[*next];
            let threshold = (req.min_perimeter_fraction * best).min(floor);
            if bound < threshold - 1e-9 {
                return;
            }
            *next += 1;
            let Some(()) = set.triple_candidates(idx, with_unheld.get(), &mut scratch) else {
                skipped_unheld.set(true);
                continue;
            };
            for (pts, walk) in scratch.found.drain(..) {
                let perimeter = perimeter_of(&pts);
                // The same triple (points within 10⁻⁶ mm, so perimeters within 6·10⁻⁶).
                if cands.iter().any(|c| {
                    (c.perimeter - perimeter).abs() < 1e-5
                        && (0..3).all(|m| (0..3).any(|n| (c.pts[m] - pts[n]).norm() < 1e-6))
                }) {
                    continue;
                }
                best = best.max(perimeter);
                cands.push(Candidate {
                    perimeter,
                    pts,
                    loops: idx.map(|i| set.feats[i].loop_index()),
                    walk,
                    certified: None,
                    deferred: None,
                });
            }
        }
    };
    // The parallel jaw's rigid pair cannot follow the independent fingers'
    // maximal lengths; a grasp with every finger in a corner is located by
    // the corners whatever the fingers' kinematics, and its own test (the
    // jaw's balance at the plan) is made by the jaw's layout in `finish`.
    // Every triple of corners is a candidate for it.
    if req.gripper == rfa_shared::config::GripperKinematics::ParallelJaw {
        cands.extend(corner_triples(&set));
    }
    let mut floor = f64::INFINITY;
    loop {
        scan(floor, &mut cands, &mut next);
        let result = certify_candidates(part, req, &curves, &set, &cands, started, defer_walks, count);
        // The bound pruned below the fraction of the best *candidate*; when
        // the best certified grasp is worse, search on down to its fraction.
        let more = next < triples.len();
        match &result {
            Ok((grasps, _)) if more => {
                let best_closed = grasps.iter().map(|g| g.perimeter_mm).fold(0.0, f64::max);
                let need = req.min_perimeter_fraction * best_closed;
                if need < floor - 1e-9 && triples[next].0 >= need - 1e-9 {
                    floor = need;
                    continue;
                }
            }
            Err(SolveError::NoneClosed { .. } | SolveError::NoSolution { .. }) if more && floor > 0.0 => {
                floor = 0.0;
                continue;
            }
            Err(SolveError::NoneClosed { .. } | SolveError::NoSolution { .. })
                if skipped_unheld.get() && !with_unheld.get() =>
            {
                // Nothing holds: scan again with every triple, so that the
                // error names the best candidate as Algorithm 1's would.
                with_unheld.set(true);
                (next, floor) = (0, 0.0);
                continue;
            }
            _ => {}
        }
        return result;
    }
}

/// Steps 4-6 for the candidates found so far: step 4's filter, the lazy
/// closure tests ([`lazily_held`]), [`finish`], which bisects a deferred
/// walk where it reaches one.
fn certify_candidates(
    part: &PartModel,
    req: &SolveRequest,
    curves: &[CentreCurve],
    set: &FeatureSet,
    cands: &[Candidate],
    started: Instant,
    defer_walks: bool,
    count: &mut Deferrals,
) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    // Step 4 first (collisions, collinear, steep), then the lazy closure tests.
    // Room for every candidate twice: once for step 4, once as certified
    // (or walked).
    let mut points: Vec<(Point2<f64>, usize)> = Vec::with_capacity(6 * cands.len() + 6);
    let mut filter = CandidateFilter::new(part, req);
    for c in cands {
        let base = points.len();
        for m in 0..3 {
            points.push((c.pts[m], c.loops[m]));
        }
        filter.consider(c.perimeter, &[base, base + 1, base + 2], &points);
    }
    let (kept, rejected) = filter.into_parts();
    let kept: Vec<Candidate> = kept.iter().map(|(_, idx)| cands[idx[0] / 3].clone()).collect();
    let tests = ClosureTests::new(part, req);
    let mut found = Vec::with_capacity(cands.len());
    let mut certified = std::collections::HashMap::new();
    let mut deferred = std::collections::HashMap::new();
    for c in lazily_held(&tests, kept, set.sign, defer_walks) {
        let base = points.len();
        for m in 0..3 {
            points.push((c.pts[m], c.loops[m]));
        }
        let idx = vec![base, base + 1, base + 2];
        if let Some(known) = c.certified {
            certified.insert(idx.clone(), known);
        }
        if let Some(walk) = c.deferred {
            deferred.insert(base, (walk, c.loops));
            count.deferred += 1;
        }
        found.push((c.perimeter, idx));
    }
    let mut bisected = 0;
    let mut resolve = |idx: &[usize]| -> Option<Resolved> {
        let (walk_bracket, loops) = deferred.remove(idx.first()?)?;
        let (walk, bracket) = *walk_bracket;
        bisected += 1;
        let test = HeldTest::new(&tests, loops);
        let p = bisect_held(&walk, &bracket, req.criterion, set.sign, &|p| test.held(p));
        Some((perimeter_of(&p), std::array::from_fn(|m| (p[m], loops[m])), test.known(&p)))
    };
    let search = Search {
        started,
        searched: rfa_shared::msg::Searched::Features(set.feats.len()),
        points: &points,
        found,
        rejected,
        certified,
        resolve: Some(&mut resolve),
        elements: Some(&tests.elements),
    };
    let result = finish(part, req, curves, search);
    count.bisected += bisected;
    result
}

/// Every triple of the centre curves' corners (a finger wedged in each),
/// for the parallel jaw (see [`solve_exact`]).
fn corner_triples(set: &FeatureSet) -> Vec<Candidate> {
    let corners: Vec<(Point2<f64>, usize)> = set
        .feats
        .iter()
        .filter_map(|f| match *f {
            Feature::Corner { p, loop_index, .. } => Some((p, loop_index)),
            Feature::Element { .. } => None,
        })
        .collect();
    let mut out = Vec::new();
    for a in 0..corners.len() {
        for b in a + 1..corners.len() {
            for c in b + 1..corners.len() {
                let pts = [corners[a].0, corners[b].0, corners[c].0];
                out.push(Candidate {
                    perimeter: perimeter_of(&pts),
                    pts,
                    loops: [corners[a].1, corners[b].1, corners[c].1],
                    walk: None,
                    certified: None,
                    deferred: None,
                });
            }
        }
    }
    out
}

/// A triple that passed step 3, before certification.
#[derive(Debug, Clone)]
struct Candidate {
    perimeter: f64,
    pts: [Point2<f64>; 3],
    loops: [usize; 3],
    walk: Option<Walk>,
    /// The closure test's certification, where [`lazily_held`] found it held.
    certified: Option<(Closure, GraspQuality)>,
    /// A walk whose first held triple is known to lie in this bracket, not
    /// yet bisected: `perimeter` is then the most it can have
    /// ([`walk_perimeter_bound`]) and `pts` the bracket's held end.
    deferred: Option<Box<(Walk, Bracket)>>,
}

/// The candidates worth certifying, best perimeter first. A triple on a
/// region's boundary is tested for being held when it could still be
/// reported (at most `max_results` held ones, down to the perimeter
/// fraction of the best held); if it is not, it walks into its region
/// ([`Bracket`]) and the walked triple takes its place by its own
/// perimeter, or, where its bisection is still to be made and its result
/// bounded ([`walk_perimeter_bound`]), at that bound, unbisected
/// ([`Candidate::deferred`]): most lie below every grasp reported, where
/// `finish`, which bisects the ones it reaches, never looks.
///
/// Returns the candidates in the order of their making (those handed in,
/// from the last, then each walk's), which is the order in which
/// equal perimeters leave the queue: `finish` takes equal perimeters in
/// the order they come, and so takes a deferred walk's triple where it
/// would have come had it been bisected at once.
fn lazily_held(tests: &ClosureTests, cands: Vec<Candidate>, sign: f64, defer_walks: bool) -> Vec<Candidate> {
    let req = tests.req;
    // The queue holds (perimeter, index into `all`) (a candidate is a few
    // hundred bytes, and sorting and inserting them by value cost a few per
    // cent of a maximal-lengths solve), ascending: the best pops first, of
    // equal perimeters the last handed in, then the walks' in the order
    // they are made. That is the order of making below.
    let n = cands.len();
    let order_of_making = |index: usize| if index < n { n - 1 - index } else { index };
    let mut queue: Vec<(f64, usize)> = cands.iter().enumerate().map(|(i, c)| (c.perimeter, i)).collect();
    queue.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut all: Vec<Option<Candidate>> = Vec::with_capacity(2 * n);
    all.extend(cands.into_iter().map(Some));
    // (index into `all`, candidate)
    let mut out: Vec<(usize, Candidate)> = Vec::with_capacity(n);
    let (mut held_count, mut best_held) = (0usize, None::<f64>);
    // Each index is queued once, so each `take` finds its candidate.
    while let Some((_, next)) = queue.pop() {
        let Some(c) = all[next].take() else { continue };
        if held_count >= req.max_results || best_held.is_some_and(|b| c.perimeter < req.min_perimeter_fraction * b) {
            out.push((next, c));
            out.extend(queue.drain(..).rev().filter_map(|(_, i)| all[i].take().map(|c| (i, c))));
            break;
        }
        // Only a boundary triple needs the test now (to decide on walking);
        // the others are certified once, by `finish`.
        let Some(walk) = c.walk else {
            out.push((next, c));
            continue;
        };
        let test = HeldTest::new(tests, c.loops);
        if test.held(&c.pts) {
            held_count += 1;
            best_held.get_or_insert(c.perimeter);
            let certified = test.known(&c.pts);
            out.push((next, Candidate { certified, ..c }));
            continue;
        }
        let Some(bracket) = bracket_held(&walk, req.criterion, sign, &|p| test.held(p)) else {
            // Kept so that its reason (not closed) is reported.
            out.push((next, c));
            continue;
        };
        let bound = if defer_walks && !bracket.is_closed() { walk_perimeter_bound(&walk, &bracket) } else { None };
        let moved = match bound {
            Some(bound) => Candidate {
                perimeter: bound,
                pts: bracket.at_hi,
                loops: c.loops,
                walk: None,
                certified: None,
                deferred: Some(Box::new((walk, bracket))),
            },
            None => {
                let p = bisect_held(&walk, &bracket, req.criterion, sign, &|p| test.held(p));
                let certified = test.known(&p);
                Candidate { perimeter: perimeter_of(&p), pts: p, loops: c.loops, walk: None, certified, deferred: None }
            }
        };
        let at = queue.partition_point(|&(perimeter, _)| perimeter < moved.perimeter);
        queue.insert(at, (moved.perimeter, all.len()));
        all.push(Some(moved));
    }
    out.sort_unstable_by_key(|&(index, _)| order_of_making(index));
    out.into_iter().map(|(_, c)| c).collect()
}

/// What every closure test of a certification pass shares: the part, its
/// loops as curve elements, the request, the part's
/// [`crate::certify::moment_length_mm`], and the contacts' buffers, reused
/// from test to test (a solve makes a few hundred).
pub(super) struct ClosureTests<'a> {
    part: &'a PartModel,
    req: &'a SolveRequest,
    elements: Vec<Vec<Element>>,
    length_mm: f64,
    scratch: std::cell::RefCell<ContactScratch>,
}

impl<'a> ClosureTests<'a> {
    pub(super) fn new(part: &'a PartModel, req: &'a SolveRequest) -> Self {
        let elements = crate::curve::loop_elements(part);
        let length_mm = crate::certify::moment_length_mm(part);
        ClosureTests { part, req, elements, length_mm, scratch: Default::default() }
    }

    /// The certification of [`crate::pipeline::finish`] (planar, then the
    /// V-groove contacts in 3-D), without the quality numbers, for finger
    /// centres `p`; a triple that does not hold gets no reason (only the held
    /// ones are kept).
    fn certified(&self, p: &[Point2<f64>; 3], loops: [usize; 3]) -> (Closure, GraspQuality) {
        let ClosureTests { part, req, ref elements, length_mm, ref scratch } = *self;
        let (contacts, gaps) = &mut *scratch.borrow_mut();
        let fingers: [rfa_shared::msg::FingerPlan; 3] = std::array::from_fn(|i| rfa_shared::msg::FingerPlan {
            centre_mm: p[i],
            contacts_mm: Vec::new(),
            approach: Vector2::zeros(),
            loop_index: loops[i],
            height_mm: 0.0,
        });
        crate::certify::contact_forces_on(
            fingers.iter().map(|f| (elements.get(f.loop_index).map_or(&[][..], |e| &e[..]), f.centre_mm)),
            req.finger_radius_mm,
            contacts,
            gaps,
        );
        crate::certify::certify_grasp_given(
            part,
            &fingers,
            contacts,
            req.finger_radius_mm,
            req.groove_included_angle_rad,
            length_mm,
            false,
            false,
        )
    }
}

/// Closure tests of one candidate's triples (its loops): whether a triple
/// is held ([`ClosureTests::certified`], first order in 3-D), and the
/// last held one's certification, for `finish` to take.
pub(super) struct HeldTest<'a> {
    tests: &'a ClosureTests<'a>,
    loops: [usize; 3],
    last_held: std::cell::RefCell<Option<([Point2<f64>; 3], (Closure, GraspQuality))>>,
}

impl<'a> HeldTest<'a> {
    pub(super) fn new(tests: &'a ClosureTests<'a>, loops: [usize; 3]) -> Self {
        HeldTest { tests, loops, last_held: Default::default() }
    }

    pub(super) fn held(&self, p: &[Point2<f64>; 3]) -> bool {
        let found = self.tests.certified(p, self.loops);
        let holds = found.0.holds() && found.0.first_order_3d;
        if holds {
            *self.last_held.borrow_mut() = Some((*p, found));
        }
        holds
    }

    /// The certification of `p` if it was the last triple found held.
    fn known(&self, p: &[Point2<f64>; 3]) -> Option<(Closure, GraspQuality)> {
        self.last_held.borrow().as_ref().filter(|(q, _)| q == p).map(|(_, k)| k.clone())
    }
}

/// A closure test's contacts and their gaps, reused from test to test.
type ContactScratch = (Vec<(Point2<f64>, Vector2<f64>)>, Vec<f64>);
