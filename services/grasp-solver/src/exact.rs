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
//! others' ([`walk_until_held`]).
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

use crate::curve::{CentreCurve, Element};
use crate::pipeline::{check_sheet, finish, grasped_curves, CandidateFilter, Search, SolveError, SolveStats};
use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use rfa_shared::msg::{Grasp, SolutionCriterion, SolveRequest};
use rfa_shared::part::PartModel;
use std::time::Instant;

/// Most corners and curve elements the exact solver takes (its cost grows
/// as their cube): a finely tessellated outline should be simplified, or
/// given exact arcs, first.
pub const MAX_FEATURES: usize = 600;

/// How far a point on a solution region's boundary is moved into it (mm).
pub const NUDGE_MM: f64 = 1e-4;

#[derive(Debug, Clone, Copy)]
enum Feature {
    Corner { p: Point2<f64>, e_prev: Vector2<f64>, e_next: Vector2<f64>, loop_index: usize },
    Element { e: Element, loop_index: usize },
}

impl Feature {
    /// The curve element, `None` for a corner.
    fn element(&self) -> Option<Element> {
        match *self {
            Feature::Element { e, .. } => Some(e),
            Feature::Corner { .. } => None,
        }
    }
    fn loop_index(&self) -> usize {
        match *self {
            Feature::Corner { loop_index, .. } | Feature::Element { loop_index, .. } => loop_index,
        }
    }
    /// Axis-aligned box (min, max), conservative for arcs.
    fn bbox(&self) -> (Point2<f64>, Point2<f64>) {
        match *self {
            Feature::Corner { p, .. } => (p, p),
            Feature::Element { e: Element::Line { a, b }, .. } => {
                (Point2::new(a.x.min(b.x), a.y.min(b.y)), Point2::new(a.x.max(b.x), a.y.max(b.y)))
            }
            Feature::Element { e: Element::Arc { centre, radius, .. }, .. } => {
                (centre - Vector2::new(radius, radius), centre + Vector2::new(radius, radius))
            }
        }
    }
}

fn max_box_distance(a: &(Point2<f64>, Point2<f64>), b: &(Point2<f64>, Point2<f64>)) -> f64 {
    let dx = (a.1.x - b.0.x).abs().max((b.1.x - a.0.x).abs());
    let dy = (a.1.y - b.0.y).abs().max((b.1.y - a.0.y).abs());
    dx.hypot(dy)
}

type Aabb = (Point2<f64>, Point2<f64>);

/// An interval of directions: (start angle, width), width ≥ 2π = all.
type Arc = (f64, f64);

const TAU: f64 = std::f64::consts::TAU;
const ALL: Arc = (0.0, TAU);

/// Largest error (rad) of [`fast_atan2`].
const FAST_ATAN2_ERR: f64 = 1e-7;

/// `y.atan2(x)` to within [`FAST_ATAN2_ERR`] (Abramowitz and Stegun
/// 4.4.49, error ≤ 2·10⁻⁸ on [−1, 1]), for the box tests, which run
/// thousands of times per solve and only need conservative angles.
fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    let z = if ay > ax { ax / ay } else { ay / ax };
    let z2 = z * z;
    let c = [
        0.9999993329,
        -0.3332985605,
        0.1994653599,
        -0.1390853351,
        0.0964200441,
        -0.0559098861,
        0.0218612288,
        -0.0040540580,
    ];
    let mut a = c.iter().rev().fold(0.0, |acc, k| acc * z2 + k) * z;
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// The directions of `a − b` for a in box `a`, b in box `b`, widened by
/// `slack` rad (and by the error of the angles taken).
fn directions(a: &Aabb, b: &Aabb, slack: f64) -> Arc {
    let (lo, hi) = (a.0 - b.1, a.1 - b.0);
    if lo.x <= 0.0 && hi.x >= 0.0 && lo.y <= 0.0 && hi.y >= 0.0 {
        return ALL;
    }
    let mid = fast_atan2(((lo + hi) / 2.0).y, ((lo + hi) / 2.0).x);
    let (mut from, mut to) = (0.0f64, 0.0f64);
    for (x, y) in [(lo.x, lo.y), (lo.x, hi.y), (hi.x, lo.y), (hi.x, hi.y)] {
        // Both angles in [−π, π]: one turn at most wraps the difference.
        let mut d = fast_atan2(y, x) - mid;
        if d > std::f64::consts::PI {
            d -= TAU;
        } else if d < -std::f64::consts::PI {
            d += TAU;
        }
        from = from.min(d);
        to = to.max(d);
    }
    let slack = slack + 4.0 * FAST_ATAN2_ERR;
    (mid + from - slack, to - from + 2.0 * slack)
}

fn overlaps(a: Arc, b: Arc) -> bool {
    if a.1 >= TAU || b.1 >= TAU {
        return true;
    }
    let d = (b.0 - a.0).rem_euclid(TAU);
    d <= a.1 || d + b.1 >= TAU
}

/// The smallest interval holding both (all directions when that is over π).
fn hull(a: Arc, b: Arc) -> Arc {
    if a.1 >= TAU || b.1 >= TAU {
        return ALL;
    }
    let d = (b.0 - a.0).rem_euclid(TAU);
    // b starts d after a's start: either a then b, or b then a.
    let w1 = (d + b.1).max(a.1);
    let w2 = (TAU - d + a.1).max(b.1);
    let h = if w1 <= w2 { (a.0, w1) } else { (b.0, w2) };
    if h.1 > std::f64::consts::PI {
        ALL
    } else {
        h
    }
}

fn negate(a: Arc) -> Arc {
    (a.0 + std::f64::consts::PI, a.1)
}

/// The angles an arc element covers, as a direction interval from its centre.
fn arc_angles(e: &Element) -> Option<(Point2<f64>, Arc)> {
    match *e {
        Element::Arc { centre, start_rad, sweep_rad, .. } => {
            let from = if sweep_rad >= 0.0 { start_rad } else { start_rad + sweep_rad };
            Some((centre, (from, sweep_rad.abs())))
        }
        Element::Line { .. } => None,
    }
}

/// Whether `rule` can hold for point `i` of the feature triple, by boxes
/// alone: a cheap necessary condition checked before Newton's method.
///
/// - Stationary on an arc: at an extremum of the two sides on a circle,
///   `p − centre` lies in the cone of the unit vectors from the other two
///   points to p (inside-out; minus it outside-in).
/// - Foot of j on an arc: p is on the line through the centre and p_j.
/// - Foot of j on a line: p_j projects onto the segment.
fn may_hold(fs: &[Feature; 3], boxes: &[Aabb; 3], i: usize, rule: Rule, sign: f64) -> bool {
    let Feature::Element { e, .. } = fs[i] else { return true };
    let slack = 1e-6;
    match (rule, arc_angles(&e)) {
        (Rule::Stationary, Some((_, angles))) => {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            let cone = hull(directions(&boxes[i], &boxes[j], slack), directions(&boxes[i], &boxes[k], slack));
            overlaps(angles, if sign > 0.0 { cone } else { negate(cone) })
        }
        (Rule::Foot(j), Some((centre, angles))) => {
            let towards = directions(&boxes[j], &(centre, centre), slack);
            overlaps(angles, towards) || overlaps(angles, negate(towards))
        }
        (Rule::Foot(j), None) => {
            let Element::Line { a, b } = e else { return true };
            let t = (b - a).normalize();
            let (lo, hi) = (t.dot(&a.coords).min(t.dot(&b.coords)), t.dot(&a.coords).max(t.dot(&b.coords)));
            let bj = &boxes[j];
            let proj: Vec<f64> = [(bj.0.x, bj.0.y), (bj.0.x, bj.1.y), (bj.1.x, bj.0.y), (bj.1.x, bj.1.y)]
                .iter()
                .map(|c| t.x * c.0 + t.y * c.1)
                .collect();
            let (plo, phi) = proj.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |m, v| (m.0.min(*v), m.1.max(*v)));
            phi >= lo - slack && plo <= hi + slack
        }
        (Rule::End(far), _) => {
            // The perimeter must grow on past the end: t · (u_ij + u_ik) > 0
            // for the outward tangent t, u the unit vectors from the others.
            let (len, end) = (e.len(), e.point(if far { e.len() } else { 0.0 }));
            let out = if far { e.tangent(len) } else { -e.tangent(0.0) };
            let heading = out.y.atan2(out.x);
            let best_rate = |j: usize| {
                // The largest cos(angle − heading) over the directions of end − p_j.
                let (from, width) = directions(&(end, end), &boxes[j], slack);
                if width >= TAU {
                    return 1.0;
                }
                let off = (heading - from).rem_euclid(TAU);
                if off <= width {
                    1.0
                } else {
                    (from - heading).cos().max((from + width - heading).cos())
                }
            };
            best_rate((i + 1) % 3) + best_rate((i + 2) % 3) > 0.0
        }
        _ => true,
    }
}

/// Seeds for walks along the held triples of three smooth contacts: two
/// points at element ends where the next element continues smoothly (or
/// one there and the other at its foot), the third (marked stationary, its
/// arc length a guess) placed by the others' normals once they move
/// ([`moved_triple`]). No equation is solved: the points are explicit.
fn walk_seeds(
    fs: &[Feature; 3],
    boxes: &[Aabb; 3],
    corners: &[Point2<f64>],
    sign: f64,
) -> Vec<([Option<Rule>; 3], [f64; 3])> {
    let mut out = Vec::new();
    let Some(elements) = fs.iter().map(Feature::element).collect::<Option<Vec<Element>>>() else { return out };
    let ends: [Vec<(Rule, f64)>; 3] = std::array::from_fn(|i| {
        let e = &elements[i];
        [false, true]
            .into_iter()
            .filter(|&far| {
                let end = e.point(if far { e.len() } else { 0.0 });
                !at_corner(corners, end) && may_hold(fs, boxes, i, Rule::End(far), sign)
            })
            .map(|far| (Rule::End(far), if far { e.len() } else { 0.0 }))
            .collect()
    });
    let ends_of = |i: usize| ends[i].iter().copied();
    let feet_of = |i: usize, q: Point2<f64>| feet_within(&elements[i], q);
    for c in 0..3 {
        let (a, b) = ((c + 1) % 3, (c + 2) % 3);
        let mut pairs: Vec<([Rule; 2], [f64; 2])> = Vec::new();
        for (ra, sa) in ends_of(a) {
            // b at an end too, or at a's foot.
            for (rb, sb) in ends_of(b) {
                pairs.push(([ra, rb], [sa, sb]));
            }
            for sb in feet_of(b, elements[a].point(sa)) {
                pairs.push(([ra, Rule::Foot(a)], [sa, sb]));
            }
        }
        // ... or a at the foot of b at an end.
        for (rb, sb) in ends_of(b) {
            for sa in feet_of(a, elements[b].point(sb)) {
                pairs.push(([Rule::Foot(b), rb], [sa, sb]));
            }
        }
        for ([ra, rb], [sa, sb]) in pairs {
            let mut rules = [None; 3];
            let mut s = [0.0; 3];
            (rules[a], rules[b], rules[c]) = (Some(ra), Some(rb), Some(Rule::Stationary));
            (s[a], s[b], s[c]) = (sa, sb, elements[c].len() / 2.0);
            out.push((rules, s));
        }
    }
    out
}

/// The directions (an interval) of the force a finger on element `f`
/// applies to the part: from its centre to its contact, the curve's normal
/// on the part's side (found at the element's middle; it turns with an arc).
/// `None` for corners and where no contact is found.
fn force_directions(part: &PartModel, f: &Feature, radius_mm: f64) -> Option<Arc> {
    let Feature::Element { e, loop_index } = *f else { return None };
    let mid = e.len() / 2.0;
    let t = e.tangent(mid);
    let left = Vector2::new(-t.y, t.x);
    let (_, force) = *crate::certify::contacts_at(part, loop_index, e.point(mid), radius_mm).first()?;
    let side = if force.dot(&left) >= 0.0 { 1.0 } else { -1.0 };
    let normal_at = |s: f64| {
        let t = e.tangent(s);
        let n = Vector2::new(-t.y, t.x) * side;
        n.y.atan2(n.x)
    };
    match e {
        Element::Line { .. } => Some((normal_at(0.0), 0.0)),
        Element::Arc { sweep_rad, .. } => {
            // The normal turns with the tangent, in the sweep's sense.
            let (a, b) = (normal_at(0.0), normal_at(e.len()));
            Some(if sweep_rad >= 0.0 { (a, sweep_rad) } else { (b, -sweep_rad) })
        }
    }
}

/// Whether step 3 can hold for the triple at all, by boxes alone: each
/// point needs, for each way it can leave along its curve, a side that can
/// shorten (inside-out; lengthen outside-in) that way. Checked for corners
/// and lines (arcs turn, and pass).
fn triple_possible(fs: &[Feature; 3], boxes: &[Aabb; 3], sign: f64) -> bool {
    let corners = |b: &Aabb| [Point2::new(b.0.x, b.0.y), Point2::new(b.0.x, b.1.y), Point2::new(b.1.x, b.0.y), b.1];
    (0..3).all(|i| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let (points, dirs): (Vec<Point2<f64>>, [Vector2<f64>; 2]) = match fs[i] {
            Feature::Corner { p, e_prev, e_next, .. } => (vec![p], [e_prev, e_next]),
            Feature::Element { e: Element::Line { a, b }, .. } => {
                let t = (b - a).normalize();
                (vec![a, b], [t, -t])
            }
            Feature::Element { .. } => return true,
        };
        // The smallest rate of a side, over the point's positions and the other's box.
        let can_shorten = |e: &Vector2<f64>, other: usize| {
            points.iter().any(|p| corners(&boxes[other]).iter().any(|q| sign * e.dot(&(p - q)) < 0.0))
        };
        dirs.iter().all(|e| can_shorten(e, j) || can_shorten(e, k))
    })
}

/// The equation that places an element point.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rule {
    /// The perimeter is stationary along the element.
    Stationary,
    /// The side to the given other point is stationary (the foot of that point).
    Foot(usize),
    /// The fingers are just clear of each other: the side to the given
    /// point is [`apart_mm`] long (regions bounded by the collision test).
    Apart(usize, f64),
    /// The point sits at an end of its element (`true`: the far end) where
    /// the next element continues smoothly. Three smooth contacts are held
    /// only at second order, and the curvature that decides it changes
    /// there, so the held part of a region can reach up to such an end
    /// while the lengths go on growing past it.
    End(bool),
    /// The point lies where a corner finger of the triple (`corner`),
    /// leaving along its `leave`-th direction, keeps its side to this point
    /// momentarily constant: on the line through the corner across that
    /// direction (`far`: the second crossing of an arc). Regions end there
    /// when the corner's own test of step 3 stops holding.
    Axis { corner: usize, leave: usize, far: bool },
}

/// The length of a side whose fingers (radius `r`) just clear each other.
fn apart_mm(r: f64) -> f64 {
    2.0 * r + 1e-6
}

/// A point of a candidate: where it is and how the curve leaves it.
#[derive(Debug, Clone, Copy)]
struct Located {
    p: Point2<f64>,
    /// Directions leaving the point along the curve, with the curve's
    /// curvature vector along each (zero on lines and at corners).
    leave: [(Vector2<f64>, Vector2<f64>); 2],
}

fn locate(f: &Feature, s: f64) -> Located {
    match *f {
        Feature::Corner { p, e_prev, e_next, .. } => {
            Located { p, leave: [(e_prev, Vector2::zeros()), (e_next, Vector2::zeros())] }
        }
        Feature::Element { e: e @ Element::Line { .. }, .. } => {
            let t = e.tangent(s);
            Located { p: e.point(s), leave: [(t, Vector2::zeros()), (-t, Vector2::zeros())] }
        }
        Feature::Element { e: Element::Arc { centre, radius, start_rad, sweep_rad }, .. } => {
            // One sine and cosine for the point, its tangent and curvature.
            let sg = sweep_rad.signum();
            let (sin, cos) = (start_rad + sg * s / radius).sin_cos();
            let p = centre + Vector2::new(cos, sin) * radius;
            let t = Vector2::new(-sin, cos) * sg;
            let k = Vector2::new(-cos, -sin) / radius;
            Located { p, leave: [(t, k), (-t, k)] }
        }
    }
}

/// Rate of change of |p − q| along (e, k) leaving p: (first, second) derivatives.
fn side_rates(p: &Located, q: Point2<f64>, e: Vector2<f64>, k: Vector2<f64>) -> (f64, f64) {
    let d = p.p - q;
    let len = d.norm().max(1e-300);
    let u = d / len;
    let first = e.dot(&u);
    let second = (1.0 - first * first) / len + k.dot(&u);
    (first, second)
}

/// Below this a first derivative counts as zero (the second order decides).
const RATE_TOL: f64 = 1e-9;

/// `sign · change < 0` (inside-out: strictly shortens), first order first.
fn improves(first: f64, second: f64, sign: f64) -> bool {
    if first.abs() > RATE_TOL {
        sign * first < 0.0
    } else {
        sign * second < -RATE_TOL
    }
}

/// Algorithm 1's step 3 for a located triple, in the continuum.
fn strictly_accepted(pts: &[Located; 3], criterion: SolutionCriterion, sign: f64) -> bool {
    (0..3).all(|i| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        pts[i].leave.iter().all(|&(e, kv)| {
            let (aj, bj) = side_rates(&pts[i], pts[j].p, e, kv);
            let (ak, bk) = side_rates(&pts[i], pts[k].p, e, kv);
            match criterion {
                SolutionCriterion::MaximalLengths => improves(aj, bj, sign) || improves(ak, bk, sign),
                SolutionCriterion::Perimeter => improves(aj + ak, bj + bk, sign),
            }
        })
    })
}

/// The arc length on element `e` of the foot of `q`: the closest point of
/// a line's extension, or the point of an arc's circle on the line through
/// its centre and `q` (`far`: the side away from `q`). May lie outside
/// `[0, len]`; the caller checks.
fn foot_on(e: &Element, q: Point2<f64>, far: bool) -> f64 {
    match *e {
        Element::Line { a, b } => (q - a).dot(&(b - a).normalize()),
        Element::Arc { centre, .. } => {
            let d = if far { centre - q } else { q - centre };
            arc_length_at(e, d.y.atan2(d.x))
        }
    }
}

/// The arc lengths within element `e` of the feet of `q` ([`foot_on`]:
/// one on a line, the near and far one on an arc).
fn feet_within(e: &Element, q: Point2<f64>) -> Vec<f64> {
    let branches: &[bool] = if e.is_arc() { &[false, true] } else { &[false] };
    branches.iter().map(|&far| foot_on(e, q, far)).filter(|v| (0.0..=e.len()).contains(v)).collect()
}

/// Whether `p` is one of the curves' corners (within 10⁻⁷ mm).
fn at_corner(corners: &[Point2<f64>], p: Point2<f64>) -> bool {
    corners.iter().any(|c| (c - p).norm() < 1e-7)
}

/// The arc length on arc `e` of the point at angle `phi` about its centre,
/// measured from its start in its sweep's sense, the turn chosen nearest
/// the arc's middle (may lie outside `[0, len]`). 0 on lines.
fn arc_length_at(e: &Element, phi: f64) -> f64 {
    let Element::Arc { radius, start_rad, sweep_rad, .. } = *e else { return 0.0 };
    let half = sweep_rad.abs() / 2.0;
    let from_start = ((phi - start_rad) * sweep_rad.signum() - half + std::f64::consts::PI).rem_euclid(TAU)
        - std::f64::consts::PI
        + half;
    from_start * radius
}

/// The arc length on element `e` where it crosses the line through `c`
/// across `dir` (`dir · (q − c) = 0`), if it does within the element
/// (`far`: an arc's second crossing; a line has one).
fn axis_on(e: &Element, c: Point2<f64>, dir: Vector2<f64>, far: bool) -> Option<f64> {
    let s = match *e {
        Element::Line { a, b } => {
            let t = (b - a).normalize();
            if far || dir.dot(&t).abs() < 1e-12 {
                return None;
            }
            dir.dot(&(c - a)) / dir.dot(&t)
        }
        Element::Arc { centre, radius, .. } => {
            // dir · (centre − c) + R |dir| cos(φ − θ) = 0.
            let v = -dir.dot(&(centre - c)) / (radius * dir.norm()).max(1e-300);
            if v.abs() > 1.0 {
                return None;
            }
            let theta = dir.y.atan2(dir.x);
            let phi = if far { theta - v.acos() } else { theta + v.acos() };
            arc_length_at(e, phi)
        }
    };
    (-1e-12..=e.len() + 1e-12).contains(&s).then(|| s.clamp(0.0, e.len()))
}

/// The rate of [`foot_on`]'s arc length as `q` moves along `tq` (the same
/// on both branches of an arc).
fn foot_rate(e: &Element, q: Point2<f64>, tq: Vector2<f64>) -> f64 {
    match *e {
        Element::Line { a, b } => (b - a).normalize().dot(&tq),
        Element::Arc { centre, radius, sweep_rad, .. } => {
            let d = q - centre;
            sweep_rad.signum() * radius * (d.x * tq.y - d.y * tq.x) / d.norm_squared().max(1e-300)
        }
    }
}

/// The side from point `q` to point `p` of a triple, seen from `p`: its
/// rate along `p`'s curve (`t · u`) and that rate's derivatives by the two
/// points' arc lengths, for Newton's method.
struct Side {
    u: Vector2<f64>,
    len: f64,
    rate: f64,
    /// The curvature vector of `p`'s curve along `u`.
    k_u: f64,
    /// `p`'s and `q`'s tangents along their curves.
    t_own: Vector2<f64>,
    t_other: Vector2<f64>,
}

impl Side {
    fn new(p: &Located, q: &Located) -> Side {
        let d = p.p - q.p;
        let len = d.norm().max(1e-300);
        let u = d / len;
        let (t_own, k) = p.leave[0];
        Side { u, len, rate: t_own.dot(&u), k_u: k.dot(&u), t_own, t_other: q.leave[0].0 }
    }
    /// d(t · u)/ds along `p`'s own curve.
    fn by_own(&self) -> f64 {
        self.k_u + (self.t_own.norm_squared() - self.rate * self.rate) / self.len
    }
    /// d(t · u)/ds along `q`'s curve.
    fn by_other(&self) -> f64 {
        -(self.t_own.dot(&self.t_other) - self.rate * self.u.dot(&self.t_other)) / self.len
    }
}

/// Solves the rules of the element points of one feature triple.
///
/// Behavior: a foot point is an explicit function of the point it is the
/// foot of ([`foot_on`], two branches on arcs), so only the stationary and
/// "apart" points (or one point of a cycle of feet) are unknowns of
/// Newton's method; the feet follow.
///
/// Returns every distinct root found from the starts, as arc lengths
/// (0 for corners).
fn solve_rules(features: &[Feature; 3], rules: &[Option<Rule>; 3]) -> Vec<[f64; 3]> {
    let lens: [f64; 3] = std::array::from_fn(|i| features[i].element().map_or(0.0, |e| e.len()));
    let element = |i: usize| features[i].element();
    let foot_of = |i: usize| match rules[i] {
        Some(Rule::Foot(j)) => Some(j),
        _ => None,
    };
    // Three feet in a cycle: the first is solved for, the others follow.
    let cycle = (0..3).all(|i| foot_of(i).is_some());
    // Index sets of at most three points, without allocating (this runs
    // thousands of times per solve).
    let pick = |keep: &dyn Fn(usize) -> bool| {
        let (mut set, mut n) = ([0usize; 3], 0);
        for i in (0..3).filter(|&i| keep(i)) {
            set[n] = i;
            n += 1;
        }
        (set, n)
    };
    let is_axis = |i: usize| matches!(rules[i], Some(Rule::Axis { .. }));
    let (unknowns, nu) = pick(&|i| rules[i].is_some() && !is_axis(i) && (foot_of(i).is_none() || (cycle && i == 0)));
    let unknowns = &unknowns[..nu];
    let (followers, nf) = pick(&|i| foot_of(i).is_some() && !unknowns.contains(&i));
    let followers = &followers[..nf];
    // Branches of the followers on arcs (near or far side).
    let (branchy, nb) = pick(&|i| followers.contains(&i) && element(i).is_some_and(|e| e.is_arc()));
    let branchy = &branchy[..nb];
    let d = unknowns.len();
    // Corners and axis points stay where they are: located once.
    let mut base = [0.0; 3];
    for i in 0..3 {
        if let (Some(Rule::Axis { corner, leave, far }), Some(e)) = (rules[i], element(i)) {
            let Feature::Corner { p, e_prev, e_next, .. } = features[corner] else { return Vec::new() };
            let Some(s) = axis_on(&e, p, if leave == 0 { e_prev } else { e_next }, far) else { return Vec::new() };
            base[i] = s;
        }
    }
    let placed: [Located; 3] = std::array::from_fn(|i| locate(&features[i], base[i]));
    let mut roots: Vec<[f64; 3]> = Vec::new();
    // A foot on an arc lies where the line from its centre through the point
    // it follows meets the arc: the near branch only if the arc faces that
    // point's box, the far one only if it faces away.
    let branch_possible = |i: usize, far: bool| -> bool {
        let (Some(e), Some(j)) = (element(i), foot_of(i)) else { return true };
        let Some((centre, angles)) = arc_angles(&e) else { return true };
        let towards = directions(&features[j].bbox(), &(centre, centre), 1e-6);
        overlaps(angles, if far { negate(towards) } else { towards })
    };
    for branches in 0..(1usize << branchy.len()) {
        let far = |i: usize| branchy.iter().position(|&k| k == i).is_some_and(|bit| branches & (1 << bit) != 0);
        if branchy.iter().any(|&i| !branch_possible(i, far(i))) {
            continue;
        }
        // All three arc lengths from the unknowns' values, with their
        // derivatives by the unknowns (`dx[m][slot]`): a follower's is its
        // foot's rate along the point it follows (chain rule).
        let complete = |s: &[f64; 3]| -> ([f64; 3], [[f64; 3]; 3], [Located; 3]) {
            let mut x = *s;
            let mut dx = [[0.0; 3]; 3];
            for (slot, &i) in unknowns.iter().enumerate() {
                dx[i][slot] = 1.0;
            }
            let mut known: [bool; 3] = std::array::from_fn(|i| !followers.contains(&i));
            let mut pts: [Located; 3] =
                std::array::from_fn(|i| if unknowns.contains(&i) { locate(&features[i], x[i]) } else { placed[i] });
            for _ in 0..3 {
                for &i in followers {
                    let j = foot_of(i).unwrap_or(i);
                    if !known[i] && known[j] {
                        if let Some(e) = element(i) {
                            x[i] = foot_on(&e, pts[j].p, far(i));
                            let rate = foot_rate(&e, pts[j].p, pts[j].leave[0].0);
                            dx[i] = dx[j].map(|v| v * rate);
                            pts[i] = locate(&features[i], x[i]);
                        }
                        known[i] = true;
                    }
                }
            }
            (x, dx, pts)
        };
        // The rules' residuals at `s` and their Jacobian by the unknowns.
        let evaluate = |s: &[f64; 3]| -> ([f64; 3], Matrix3<f64>, [f64; 3]) {
            let (x, dx, pts) = complete(s);
            let (mut r, mut jac) = ([0.0; 3], Matrix3::zeros());
            for (slot, &i) in unknowns.iter().enumerate() {
                // Partial derivatives by the three points' arc lengths.
                let mut by_x = [0.0; 3];
                r[slot] = match rules[i].unwrap() {
                    Rule::Stationary => {
                        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                        let (sj, sk) = (Side::new(&pts[i], &pts[j]), Side::new(&pts[i], &pts[k]));
                        by_x[i] = sj.by_own() + sk.by_own();
                        by_x[j] = sj.by_other();
                        by_x[k] = sk.by_other();
                        sj.rate + sk.rate
                    }
                    Rule::Foot(j) => {
                        let sj = Side::new(&pts[i], &pts[j]);
                        by_x[i] = sj.by_own();
                        by_x[j] = sj.by_other();
                        sj.rate
                    }
                    Rule::Apart(j, len) => {
                        let sj = Side::new(&pts[i], &pts[j]);
                        let scale = len.max(1.0);
                        by_x[i] = sj.rate / scale;
                        by_x[j] = -sj.u.dot(&sj.t_other) / scale;
                        (sj.len - len) / scale
                    }
                    Rule::End(_) | Rule::Axis { .. } => unreachable!("placed, not solved for"),
                };
                for col in 0..unknowns.len() {
                    jac[(slot, col)] = (0..3).map(|m| by_x[m] * dx[m][col]).sum();
                }
            }
            (r, jac, x)
        };
        let starts_of = |i: usize| -> Vec<f64> {
            match features[i] {
                Feature::Element { e: Element::Arc { sweep_rad, .. }, .. }
                    if sweep_rad.abs() > std::f64::consts::PI =>
                {
                    vec![lens[i] / 6.0, lens[i] / 2.0, lens[i] * 5.0 / 6.0]
                }
                // Beyond a quarter turn a foot or an extremum can have two roots.
                Feature::Element { e: Element::Arc { sweep_rad, .. }, .. }
                    if sweep_rad.abs() > std::f64::consts::FRAC_PI_2 + 1e-9 =>
                {
                    vec![lens[i] * 0.25, lens[i] * 0.75]
                }
                _ => vec![lens[i] * 0.5],
            }
        };
        let mut starts: Vec<[f64; 3]> = vec![base];
        for &i in unknowns {
            starts = starts
                .into_iter()
                .flat_map(|s| {
                    starts_of(i).into_iter().map(move |v| {
                        let mut x = s;
                        x[i] = v;
                        x
                    })
                })
                .collect();
        }
        for mut s in starts {
            let mut converged = d == 0;
            // Unknowns held at their clamp by the last step (a root beyond the element).
            let mut pinned = [false; 3];
            for iteration in 0..30 {
                if d == 0 {
                    break;
                }
                let (r, jac, _) = evaluate(&s);
                let norm = r.iter().take(d).fold(0.0f64, |m, v| m.max(v.abs()));
                if norm < 1e-11 {
                    converged = true;
                    break;
                }
                // Newton converges fast or not at all: give up on a start
                // that is still far from a root.
                if (iteration >= 8 && norm > 1e-4) || (iteration >= 16 && norm > 1e-8) {
                    break;
                }
                // Newton's step (unused unknowns padded with the
                // identity); where the Jacobian is singular, the
                // regularised least-squares step.
                let mut square = jac;
                for slot in d..3 {
                    square[(slot, slot)] = 1.0;
                }
                let r3 = Vector3::new(r[0], r[1], r[2]);
                let step = match square.try_inverse() {
                    Some(inv) if inv.iter().all(|v| v.is_finite() && v.abs() < 1e12) => -(inv * r3),
                    _ => {
                        let lhs = square.transpose() * square + Matrix3::identity() * 1e-14;
                        let Some(step) = lhs.cholesky().map(|c| c.solve(&-(square.transpose() * r3))) else { break };
                        step
                    }
                };
                let mut stuck = false;
                for (slot, &i) in unknowns.iter().enumerate() {
                    let cap = 0.25 * lens[i].max(1e-9);
                    let (lo, hi) = (-0.05 * lens[i], 1.05 * lens[i]);
                    let want = s[i] + step[slot].clamp(-cap, cap);
                    let clamped = !(lo..=hi).contains(&want);
                    stuck |= clamped && pinned[slot];
                    pinned[slot] = clamped;
                    s[i] = want.clamp(lo, hi);
                }
                // Pushed out of its element twice running: the root, if
                // any, lies beyond it.
                if stuck {
                    break;
                }
            }
            if !converged {
                continue;
            }
            let (_, _, mut x) = evaluate(&s);
            let tol = 1e-9;
            if (0..3).any(|i| rules[i].is_some() && (x[i] < -tol || x[i] > lens[i] + tol)) {
                continue;
            }
            for i in 0..3 {
                if rules[i].is_some() {
                    x[i] = x[i].clamp(0.0, lens[i]);
                }
            }
            if roots.iter().all(|q| (0..3).any(|i| (q[i] - x[i]).abs() > 1e-7)) {
                roots.push(x);
            }
        }
    }
    roots
}

/// The centre curves' features: corners and elements.
fn features(curves: &[CentreCurve]) -> Result<Vec<Feature>, SolveError> {
    let mut out = Vec::new();
    for curve in curves {
        let li = curve.loop_index;
        for c in &curve.corners {
            out.push(Feature::Corner { p: c.point, e_prev: c.e_prev, e_next: c.e_next, loop_index: li });
        }
        for e in &curve.elements {
            if e.len() > 1e-9 {
                out.push(Feature::Element { e: *e, loop_index: li });
            }
        }
        if out.len() > MAX_FEATURES {
            return Err(SolveError::TooManyFeatures { features: out.len(), limit: MAX_FEATURES });
        }
    }
    Ok(out)
}

/// The features of the grasped centre curves, with what the scan of their
/// triples needs to know of each: its box, the directions of its contact
/// force (elements), the corners' points.
struct FeatureSet<'a> {
    req: &'a SolveRequest,
    /// +1 inside-out, −1 outside-in.
    sign: f64,
    feats: Vec<Feature>,
    boxes: Vec<Aabb>,
    forces: Vec<Option<Arc>>,
    corners: Vec<Point2<f64>>,
}

impl<'a> FeatureSet<'a> {
    fn new(part: &PartModel, req: &'a SolveRequest, curves: &[CentreCurve]) -> Result<Self, SolveError> {
        let feats = features(curves)?;
        let sign = req.mode.sign();
        let boxes: Vec<_> = feats.iter().map(Feature::bbox).collect();
        let forces = feats.iter().map(|f| force_directions(part, f, req.finger_radius_mm)).collect();
        let corners = feats
            .iter()
            .filter_map(|f| match f {
                Feature::Corner { p, .. } => Some(*p),
                Feature::Element { .. } => None,
            })
            .collect();
        Ok(FeatureSet { req, sign, feats, boxes, forces, corners })
    }

    /// Feature triples with the box bound on their perimeter, best bound
    /// first (so the pruning bound rises early).
    fn triples(&self) -> Vec<(f64, [usize; 3])> {
        let (feats, boxes) = (&self.feats, &self.boxes);
        let f = feats.len();
        let mut triples: Vec<(f64, [usize; 3])> = Vec::new();
        for i in 0..f {
            for j in i..f {
                for k in j..f {
                    let idx = [i, j, k];
                    // A corner holds one finger; two fingers on one line cannot both
                    // be solutions (each would have to lie between the others).
                    let repeated = |a: usize, b: usize| {
                        idx[a] == idx[b] && !matches!(feats[idx[a]], Feature::Element { e: Element::Arc { .. }, .. })
                    };
                    if repeated(0, 1) || repeated(1, 2) {
                        continue;
                    }
                    // Two features too small and close for two fingers (a fillet
                    // smaller than a finger, say): every triple there collides
                    // (step 4), so none is solved for.
                    let pairs = [(i, j), (j, k), (i, k)];
                    if pairs
                        .iter()
                        .any(|&(a, b)| max_box_distance(&boxes[a], &boxes[b]) < 2.0 * self.req.finger_radius_mm)
                    {
                        continue;
                    }
                    let bound = max_box_distance(&boxes[i], &boxes[j])
                        + max_box_distance(&boxes[j], &boxes[k])
                        + max_box_distance(&boxes[i], &boxes[k]);
                    triples.push((bound, idx));
                }
            }
        }
        triples.sort_by(|a, b| b.0.total_cmp(&a.0));
        triples
    }

    /// The equations that may place point `i` of triple `idx` (`None`: a
    /// corner, placed already), each passing the box tests of [`may_hold`].
    fn rule_choices(&self, idx: [usize; 3], i: usize) -> Vec<Option<Rule>> {
        let (req, sign) = (self.req, self.sign);
        let fs: [Feature; 3] = idx.map(|k| self.feats[k]);
        let Feature::Element { e, .. } = fs[i] else { return vec![None] };
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let mut rules = Vec::new();
        // Inside-out, a point inside a straight element is never a maximum of
        // the perimeter (it is convex there): no stationary rule on lines.
        if sign < 0.0 || e.is_arc() {
            rules.push(Some(Rule::Stationary));
        }
        if req.criterion == SolutionCriterion::MaximalLengths {
            rules.push(Some(Rule::Foot(j)));
            rules.push(Some(Rule::Foot(k)));
            // Regions cut by a corner finger's own test.
            for other in [j, k] {
                let Feature::Corner { p, e_prev, e_next, .. } = fs[other] else { continue };
                for (leave, dir) in [e_prev, e_next].into_iter().enumerate() {
                    for far in [false, true] {
                        if axis_on(&e, p, dir, far).is_some() {
                            rules.push(Some(Rule::Axis { corner: other, leave, far }));
                        }
                    }
                }
            }
        }
        // Regions cut by the collision test end where two fingers just clear.
        for other in [j, k] {
            if req.finger_radius_mm > 0.0 && self.near(idx[i], idx[other]) {
                rules.push(Some(Rule::Apart(other, apart_mm(req.finger_radius_mm))));
            }
        }
        let tbox: [Aabb; 3] = idx.map(|m| self.boxes[m]);
        rules.retain(|r| r.is_none_or(|r| may_hold(&fs, &tbox, i, r, sign)));
        rules
    }

    /// Whether two features' boxes come within [`apart_mm`] of each other.
    fn near(&self, a: usize, b: usize) -> bool {
        let (p, q) = (&self.boxes[a], &self.boxes[b]);
        let dx = (p.0.x - q.1.x).max(q.0.x - p.1.x).max(0.0);
        let dy = (p.0.y - q.1.y).max(q.0.y - p.1.y).max(0.0);
        dx.hypot(dy) <= apart_mm(self.req.finger_radius_mm)
    }

    /// The candidates of feature triple `idx`: its roots of every choice of
    /// rules (and, for three smooth contacts, its walk seeds) that satisfy
    /// step 3, as points and how they may walk on. `None` when the triple
    /// is three smooth contacts whose forces cannot balance (never held)
    /// and `with_unheld` is off.
    fn triple_candidates(&self, idx: [usize; 3], with_unheld: bool) -> Option<Vec<([Point2<f64>; 3], Option<Walk>)>> {
        let (req, sign) = (self.req, self.sign);
        let fs: [Feature; 3] = idx.map(|i| self.feats[i]);
        let tbox: [Aabb; 3] = idx.map(|i| self.boxes[i]);
        if !triple_possible(&fs, &tbox, sign) {
            return Some(Vec::new());
        }
        // Three smooth contacts (no corner): held at second order only, and
        // only where their forces can balance: not all pushing into one
        // half-plane.
        let smooth = fs.iter().all(|f| matches!(f, Feature::Element { .. }));
        let can_balance = || match idx.map(|i| self.forces[i]) {
            [Some(a), Some(b), Some(c)] => hull(hull(a, b), c).1 >= std::f64::consts::PI - 1e-9,
            _ => true,
        };
        let smooth_held = smooth && can_balance();
        // Triples that can never hold are only worth their candidates when
        // nothing holds (for the error's best candidate).
        if smooth && !smooth_held && !with_unheld {
            return None;
        }
        let per_point: [Vec<Option<Rule>>; 3] = std::array::from_fn(|i| self.rule_choices(idx, i));
        let mut roots: Vec<([Option<Rule>; 3], [f64; 3])> = Vec::new();
        for r0 in &per_point[0] {
            for r1 in &per_point[1] {
                for r2 in &per_point[2] {
                    let rules = [*r0, *r1, *r2];
                    // Two points each at the other's foot: parallel elements
                    // at constant distance, never strict.
                    let mutual = (0..3).any(|i| match rules[i] {
                        Some(Rule::Foot(j)) => rules[j] == Some(Rule::Foot(i)),
                        Some(Rule::Apart(j, _)) => matches!(rules[j], Some(Rule::Apart(k, _)) if k == i),
                        _ => false,
                    });
                    if mutual {
                        continue;
                    }
                    for s in solve_rules(&fs, &rules) {
                        roots.push((rules, s));
                    }
                }
            }
        }
        if smooth_held && req.criterion == SolutionCriterion::MaximalLengths {
            roots.extend(walk_seeds(&fs, &tbox, &self.corners, sign));
        }
        let accepted = roots
            .into_iter()
            .filter_map(|(rules, s)| accept(&fs, &rules, s, req.criterion, sign))
            // An element's end at a corner is the corner's (its own leaving directions).
            .filter(|(pts, _)| !(0..3).any(|m| fs[m].element().is_some() && at_corner(&self.corners, pts[m])))
            .collect();
        Some(accepted)
    }
}

/// Solves `req` exactly: inside-out or outside-in, either criterion, three fingers.
///
/// Errors: the same as Algorithm 1's.
pub fn solve_exact(part: &PartModel, req: &SolveRequest) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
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
    let sign = set.sign;
    let triples = set.triples();
    // Candidates from the triples, best bound first; `next` is where the
    // scan stopped, so a search down to a lower floor resumes there.
    let mut cands: Vec<Candidate> = Vec::new();
    let mut best: f64 = 0.0;
    let mut next = 0;
    let (with_unheld, skipped_unheld) = (std::cell::Cell::new(false), std::cell::Cell::new(false));
    let mut scan = |floor: f64, cands: &mut Vec<Candidate>, next: &mut usize| {
        while *next < triples.len() {
            let (bound, idx) = triples[*next];
            let threshold = (req.min_perimeter_fraction * best).min(floor);
            if bound < threshold - 1e-9 {
                return;
            }
            *next += 1;
            let Some(found) = set.triple_candidates(idx, with_unheld.get()) else {
                skipped_unheld.set(true);
                continue;
            };
            for (pts, walk) in found {
                let perimeter = perimeter_of(&pts);
                // The same triple (points within 10⁻⁶ mm, so perimeters within 6·10⁻⁶).
                if cands.iter().any(|c| {
                    (c.perimeter - perimeter).abs() < 1e-5
                        && (0..3).all(|m| (0..3).any(|n| (c.pts[m] - pts[n]).norm() < 1e-6))
                }) {
                    continue;
                }
                best = best.max(perimeter);
                cands.push(Candidate { perimeter, pts, loops: idx.map(|i| set.feats[i].loop_index()), walk });
            }
        }
    };
    let mut floor = f64::INFINITY;
    loop {
        scan(floor, &mut cands, &mut next);
        // Step 4 first (collisions, collinear, steep), then the lazy closure tests.
        let mut points: Vec<(Point2<f64>, usize)> = Vec::new();
        let mut filter = CandidateFilter::new(part, req);
        for c in &cands {
            let base = points.len();
            for m in 0..3 {
                points.push((c.pts[m], c.loops[m]));
            }
            filter.consider(c.perimeter, &[base, base + 1, base + 2], &points);
        }
        let (kept, rejected) = filter.into_parts();
        let kept: Vec<Candidate> = kept.iter().map(|(_, idx)| cands[idx[0] / 3].clone()).collect();
        let mut found = Vec::new();
        for c in lazily_held(part, req, &kept, sign) {
            let base = points.len();
            for m in 0..3 {
                points.push((c.pts[m], c.loops[m]));
            }
            found.push((c.perimeter, vec![base, base + 1, base + 2]));
        }
        let search = Search { started, searched: set.feats.len(), points: &points, found, rejected };
        let result = finish(part, req, &curves, search);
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

/// A triple that passed step 3, before certification.
#[derive(Debug, Clone)]
struct Candidate {
    perimeter: f64,
    pts: [Point2<f64>; 3],
    loops: [usize; 3],
    walk: Option<Walk>,
}

/// The candidates worth certifying, best perimeter first. A triple on a
/// region's boundary is tested for being held when it could still be
/// reported (at most `max_results` held ones, down to the perimeter
/// fraction of the best held); if it is not, it walks into its region
/// ([`walk_until_held`]) and the walked triple takes its place by its own
/// perimeter.
fn lazily_held(part: &PartModel, req: &SolveRequest, cands: &[Candidate], sign: f64) -> Vec<Candidate> {
    let mut queue: Vec<Candidate> = cands.to_vec();
    queue.sort_by(|a, b| a.perimeter.total_cmp(&b.perimeter));
    let mut out = Vec::new();
    let (mut held_count, mut best_held) = (0usize, None::<f64>);
    while let Some(c) = queue.pop() {
        if held_count >= req.max_results || best_held.is_some_and(|b| c.perimeter < req.min_perimeter_fraction * b) {
            out.push(c);
            out.extend(queue.drain(..).rev());
            break;
        }
        // Only a boundary triple needs the test now (to decide on walking);
        // the others are certified once, by `finish`.
        let Some(walk) = c.walk else {
            out.push(c);
            continue;
        };
        let is_held = |p: &[Point2<f64>; 3]| held(part, p, c.loops, req);
        if is_held(&c.pts) {
            held_count += 1;
            best_held.get_or_insert(c.perimeter);
            out.push(c);
            continue;
        }
        let walked = walk_until_held(&walk, req.criterion, sign, &is_held);
        match walked {
            Some(p) => {
                let moved = Candidate { perimeter: perimeter_of(&p), pts: p, loops: c.loops, walk: None };
                let at = queue.partition_point(|x| x.perimeter < moved.perimeter);
                queue.insert(at, moved);
            }
            // Kept so that its reason (not closed) is reported.
            None => out.push(c),
        }
    }
    out
}

/// The certification of [`crate::pipeline::finish`] (planar, then the
/// V-groove contacts in 3-D) for finger centres `p`.
fn held(part: &PartModel, p: &[Point2<f64>; 3], loops: [usize; 3], req: &SolveRequest) -> bool {
    let fingers: Vec<rfa_shared::msg::FingerPlan> = (0..3)
        .map(|i| rfa_shared::msg::FingerPlan {
            centre_mm: p[i],
            contacts_mm: Vec::new(),
            approach: Vector2::zeros(),
            loop_index: loops[i],
            height_mm: 0.0,
        })
        .collect();
    crate::certify::holds(part, &fingers, req.finger_radius_mm, req.groove_included_angle_rad)
}

/// The triple `s` of a feature triple with its foot points moved by `t`
/// (mm) in the senses of `combo` (bit k set: the k-th foot point moves
/// backwards) and its end points moved `t` into their elements, if it stays
/// inside the elements and satisfies the criterion strictly.
///
/// Three smooth contacts are held only where their normals meet in one
/// point: when the others move and one point stays, that point is moved to
/// where its normal passes through the others' normals' intersection
/// ([`concurrent_on`]), so that the walk follows the triples that can hold.
fn moved_triple(
    fs: &[Feature; 3],
    rules: &[Option<Rule>; 3],
    s: [f64; 3],
    combo: usize,
    t: f64,
    criterion: SolutionCriterion,
    sign: f64,
) -> Option<[Point2<f64>; 3]> {
    let mut x = s;
    let mut bit = 0;
    let mut staying = Vec::new();
    for i in 0..3 {
        let Feature::Element { e, .. } = fs[i] else { continue };
        let dir = match rules[i] {
            Some(Rule::Foot(_) | Rule::Axis { .. }) => {
                bit += 1;
                if combo & (1 << (bit - 1)) == 0 {
                    1.0
                } else {
                    -1.0
                }
            }
            Some(Rule::End(far)) => {
                if far {
                    -1.0
                } else {
                    1.0
                }
            }
            _ => {
                staying.push(i);
                continue;
            }
        };
        x[i] += dir * t;
        if x[i] < 0.0 || x[i] > e.len() {
            return None;
        }
    }
    let smooth = fs.iter().all(|f| matches!(f, Feature::Element { .. }));
    if smooth && staying.len() == 1 && t > 0.0 {
        let c = staying[0];
        x[c] = concurrent_on(fs, &x, c)?;
    }
    let pts: [Located; 3] = std::array::from_fn(|i| locate(&fs[i], x[i]));
    if pts.iter().enumerate().any(|(i, a)| pts.iter().skip(i + 1).any(|b| (a.p - b.p).norm() < 1e-9)) {
        return None;
    }
    strictly_accepted(&pts, criterion, sign).then(|| pts.map(|l| l.p))
}

/// Where on its element point `c` of a smooth triple has its normal through
/// the intersection of the other two points' normals (the branch nearest
/// its arc length in `x`); `None` when those normals are parallel or no
/// such point lies on the element.
fn concurrent_on(fs: &[Feature; 3], x: &[f64; 3], c: usize) -> Option<f64> {
    let Feature::Element { e, .. } = fs[c] else { return None };
    let (a, b) = ((c + 1) % 3, (c + 2) % 3);
    let (pa, pb) = (locate(&fs[a], x[a]), locate(&fs[b], x[b]));
    // A normal is the line through the point across its tangent: t · q = t · p.
    let (ta, tb) = (pa.leave[0].0, pb.leave[0].0);
    let det = ta.x * tb.y - ta.y * tb.x;
    if det.abs() < 1e-12 {
        return None;
    }
    let (ra, rb) = (ta.dot(&pa.p.coords), tb.dot(&pb.p.coords));
    let q = Point2::new((ra * tb.y - rb * ta.y) / det, (ta.x * rb - tb.x * ra) / det);
    feet_within(&e, q).into_iter().min_by(|u, v| (u - x[c]).abs().total_cmp(&(v - x[c]).abs()))
}

fn perimeter_of(p: &[Point2<f64>; 3]) -> f64 {
    (p[0] - p[1]).norm() + (p[1] - p[2]).norm() + (p[0] - p[2]).norm()
}

/// How a candidate on a region's boundary may walk into the region.
#[derive(Debug, Clone, Copy)]
struct Walk {
    fs: [Feature; 3],
    rules: [Option<Rule>; 3],
    s: [f64; 3],
    combo: usize,
}

/// Checks a root: the triple itself when it satisfies the criterion
/// strictly (a foot point can, at second order: outside-in the side is at
/// its shortest, so both moves lengthen it), or else with its foot points
/// nudged [`NUDGE_MM`] into the region they bound. Returns the points and
/// how they may walk on (see [`walk_until_held`]).
fn accept(
    fs: &[Feature; 3],
    rules: &[Option<Rule>; 3],
    s: [f64; 3],
    criterion: SolutionCriterion,
    sign: f64,
) -> Option<([Point2<f64>; 3], Option<Walk>)> {
    // Feet and axis points bound regions: they are nudged into them.
    let feet = rules.iter().filter(|r| matches!(r, Some(Rule::Foot(_) | Rule::Axis { .. }))).count();
    let ends = rules.iter().any(|r| matches!(r, Some(Rule::End(_))));
    let nudged = || {
        (0..(1usize << feet)).find_map(|combo| {
            moved_triple(fs, rules, s, combo, NUDGE_MM, criterion, sign)
                .map(|p| (p, Some(Walk { fs: *fs, rules: *rules, s, combo })))
        })
    };
    if ends {
        // A walk seed (its third point is placed by the others' normals
        // once they move): taken where the perimeter grows on past its
        // ends (the element's best triple would otherwise lie inside).
        let (p, walk) = nudged()?;
        let pts: [Located; 3] = std::array::from_fn(|i| locate(&fs[i], s[i]));
        let grows_past = |i: usize, far: bool| {
            let (out, k) = pts[i].leave[if far { 0 } else { 1 }];
            let rate = |j: usize| side_rates(&pts[i], p[j], out, k).0;
            rate((i + 1) % 3) + rate((i + 2) % 3) > RATE_TOL
        };
        return (0..3).all(|i| !matches!(rules[i], Some(Rule::End(far)) if !grows_past(i, far))).then_some((p, walk));
    }
    if let Some(p) = moved_triple(fs, rules, s, 0, 0.0, criterion, sign) {
        return Some((p, None));
    }
    if feet == 0 {
        return None;
    }
    nudged()
}

/// A region's boundary can also bound where the part is held (the contact
/// forces stop balancing before the lengths stop changing): the foot and
/// end points walk on into the region (three smooth contacts keeping their
/// normals concurrent, [`moved_triple`]), and the first held triple (found
/// by doubling then bisecting, to 10⁻³ mm) is returned.
fn walk_until_held(
    w: &Walk,
    criterion: SolutionCriterion,
    sign: f64,
    held: &dyn Fn(&[Point2<f64>; 3]) -> bool,
) -> Option<[Point2<f64>; 3]> {
    let at = |t: f64| moved_triple(&w.fs, &w.rules, w.s, w.combo, t, criterion, sign);
    let (mut lo, mut t) = (NUDGE_MM, NUDGE_MM * 4.0);
    while let Some(p) = at(t) {
        if held(&p) {
            let mut hi = t;
            while hi - lo > 1e-3 {
                let mid = 0.5 * (lo + hi);
                match at(mid) {
                    Some(q) if held(&q) => hi = mid,
                    _ => lo = mid,
                }
            }
            return Some(at(hi).unwrap_or(p));
        }
        lo = t;
        t *= 4.0;
    }
    None
}

#[cfg(test)]
mod tests {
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
        plate(vec![
            Point2::new(60.0, 40.0),
            Point2::new(140.0, 40.0),
            Point2::new(140.0, 100.0),
            Point2::new(60.0, 100.0),
        ])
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
                        && g.fingers.iter().all(|f| {
                            x.fingers.iter().any(|y| (y.centre_mm - f.centre_mm).norm() <= 2.0 * req.spacing_mm)
                        })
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
                let (dx, dy, th) =
                    (rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05), rng.gen_range(-0.002..0.002));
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
                assert!(err.contains("holds the part"), "{err}");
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
}
