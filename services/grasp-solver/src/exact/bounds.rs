//! Bounds that prune feature triples before any equation is solved:
//! boxes, the directions between them (angle ranges), and whether a triple
//! can hold or reach the best perimeter found.

use super::*;

pub(super) fn max_box_distance(a: &(Point2<f64>, Point2<f64>), b: &(Point2<f64>, Point2<f64>)) -> f64 {
    let dx = (a.1.x - b.0.x).abs().max((b.1.x - a.0.x).abs());
    let dy = (a.1.y - b.0.y).abs().max((b.1.y - a.0.y).abs());
    dx.hypot(dy)
}

pub(super) type Aabb = (Point2<f64>, Point2<f64>);

/// An interval of directions: (start angle, width), width ≥ 2π = all.
pub(super) type AngleRange = (f64, f64);

pub(super) const TAU: f64 = std::f64::consts::TAU;
pub(super) const ALL: AngleRange = (0.0, TAU);

/// Largest error (rad) of [`fast_atan2`].
pub(super) const FAST_ATAN2_ERR: f64 = 1e-7;

/// `y.atan2(x)` to within [`FAST_ATAN2_ERR`] (Abramowitz and Stegun
/// 4.4.49, error ≤ 2·10⁻⁸ on [−1, 1]), for the box tests, which run
/// thousands of times per solve and only need conservative angles.
pub(super) fn fast_atan2(y: f64, x: f64) -> f64 {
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
pub(super) fn directions(a: &Aabb, b: &Aabb, slack: f64) -> AngleRange {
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

pub(super) fn overlaps(a: AngleRange, b: AngleRange) -> bool {
    if a.1 >= TAU || b.1 >= TAU {
        return true;
    }
    let d = (b.0 - a.0).rem_euclid(TAU);
    d <= a.1 || d + b.1 >= TAU
}

/// The smallest interval holding both (all directions when that is over π).
pub(super) fn hull(a: AngleRange, b: AngleRange) -> AngleRange {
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

pub(super) fn negate(a: AngleRange) -> AngleRange {
    (a.0 + std::f64::consts::PI, a.1)
}

/// The angles an arc element covers, as a direction interval from its centre.
pub(super) fn arc_angles(e: &Element) -> Option<(Point2<f64>, AngleRange)> {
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
pub(super) fn may_hold(fs: &[Feature; 3], boxes: &[Aabb; 3], i: usize, rule: Rule, sign: f64) -> bool {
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

/// The directions (an interval) of the force a finger on element `f`
/// applies to the part: from its centre to its contact, the curve's normal
/// on the part's side (found at the element's middle; it turns with an arc).
/// `None` for corners and where no contact is found.
pub(super) fn force_directions(part: &PartModel, f: &Feature, radius_mm: f64) -> Option<AngleRange> {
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
pub(super) fn triple_possible(fs: &[Feature; 3], boxes: &[Aabb; 3], sign: f64) -> bool {
    let corners = |b: &Aabb| [Point2::new(b.0.x, b.0.y), Point2::new(b.0.x, b.1.y), Point2::new(b.1.x, b.0.y), b.1];
    (0..3).all(|i| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        // The point's extreme positions (a corner's one, a line's two ends).
        let (ends, n, dirs): ([Point2<f64>; 2], usize, [Vector2<f64>; 2]) = match fs[i] {
            Feature::Corner { p, e_prev, e_next, .. } => ([p, p], 1, [e_prev, e_next]),
            Feature::Element { e: Element::Line { a, b }, .. } => {
                let t = (b - a).normalize();
                ([a, b], 2, [t, -t])
            }
            Feature::Element { .. } => return true,
        };
        let points = &ends[..n];
        // The smallest rate of a side, over the point's positions and the other's box.
        let can_shorten = |e: &Vector2<f64>, other: usize| {
            points.iter().any(|p| corners(&boxes[other]).iter().any(|q| sign * e.dot(&(p - q)) < 0.0))
        };
        dirs.iter().all(|e| can_shorten(e, j) || can_shorten(e, k))
    })
}
