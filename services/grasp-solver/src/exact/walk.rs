//! Walks along the held triples of three smooth contacts, seeded at
//! element ends ([`walk_seeds`], [`Bracket`]).

use super::*;

/// Seeds for walks along the held triples of three smooth contacts: two
/// points at element ends where the next element continues smoothly (or
/// one there and the other at its foot), the third (marked stationary, its
/// arc length a guess) placed by the others' normals once they move
/// ([`Moves::lengths`]). No equation is solved: the points are explicit.
pub(super) fn walk_seeds(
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

/// How a point of a root moves when the root is nudged or walked from
/// ([`Moves`]): all that [`accept`] and the walks ask of its rule, so
/// roots with the same points and motions are accepted alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Motion {
    /// Corners, stationary and "apart" points.
    Stays,
    /// Foot and axis points, which bound regions: nudged either way.
    Nudged,
    /// A walk seed's end point: into its element (`far`: from its far end).
    FromEnd { far: bool },
}

/// Each point's [`Motion`] under `rules`.
pub(super) fn motions(rules: &[Option<Rule>; 3]) -> [Motion; 3] {
    rules.map(|r| match r {
        Some(Rule::Foot(_) | Rule::Axis { .. }) => Motion::Nudged,
        Some(Rule::End(far)) => Motion::FromEnd { far },
        _ => Motion::Stays,
    })
}

/// A root's points and how they move ([`Moves::triple`]), found once for
/// the many moves tried from it (its nudges, a walk's steps).
pub(super) struct Moves<'a> {
    fs: &'a [Feature; 3],
    s: [f64; 3],
    /// The points that move, as (point, its element's length, sense,
    /// end's direction): sense `Some(bit)` a foot or axis point (backwards
    /// where bit `bit` of the combination is set), `None` an end point,
    /// moving into its element in the end's direction (+1 from its start,
    /// −1 from its far end); points that stay (corners, stationary and
    /// "apart" points) are not listed.
    moving: [(usize, f64, Option<usize>, f64); 3],
    n_moving: usize,
    /// The point placed by the others' normals once they move ([`placed_by_normals`]).
    normals: Option<usize>,
    /// The points at `s`.
    pub(super) at_root: [Located; 3],
}

impl<'a> Moves<'a> {
    #[inline(always)]
    pub(super) fn new(fs: &'a [Feature; 3], motions: &[Motion; 3], s: [f64; 3]) -> Self {
        let mut moving = [(0, 0.0, None, 0.0); 3];
        let (mut n_moving, mut bit) = (0, 0);
        for i in 0..3 {
            let Feature::Element { e, .. } = fs[i] else { continue };
            let (sense, end_dir) = match motions[i] {
                Motion::Nudged => {
                    bit += 1;
                    (Some(bit - 1), 0.0)
                }
                Motion::FromEnd { far } => (None, if far { -1.0 } else { 1.0 }),
                Motion::Stays => continue,
            };
            moving[n_moving] = (i, e.len(), sense, end_dir);
            n_moving += 1;
        }
        let at_root = std::array::from_fn(|i| locate(&fs[i], s[i]));
        Moves { fs, s, moving, n_moving, normals: placed_by_normals(fs, motions), at_root }
    }

    /// The arc lengths of the triple with its foot points moved by `t`
    /// (mm) in the senses of `combo` (bit k set: the k-th foot point moves
    /// backwards) and its end points moved `t` into their elements, if
    /// they stay inside their elements.
    ///
    /// Three smooth contacts are held only where their normals meet in one
    /// point: when the others move and one point stays, that point is moved
    /// to where its normal passes through the others' normals' intersection
    /// ([`concurrent_on`]), so that a walk follows the triples that can hold.
    #[inline(always)]
    pub(super) fn lengths(&self, combo: usize, t: f64) -> Option<[f64; 3]> {
        let mut x = self.s;
        for &(i, len, sense, end_dir) in &self.moving[..self.n_moving] {
            let dir = match sense {
                Some(bit) if combo & (1 << bit) != 0 => -1.0,
                Some(_) => 1.0,
                None => end_dir,
            };
            x[i] += dir * t;
            if x[i] < 0.0 || x[i] > len {
                return None;
            }
        }
        if t > 0.0 {
            if let Some(c) = self.normals {
                x[c] = concurrent_on(self.fs, &x, c)?;
            }
        }
        Some(x)
    }

    /// The triple moved by [`Moves::lengths`], if it satisfies the
    /// criterion strictly (and no two of its points coincide).
    pub(super) fn triple(
        &self,
        combo: usize,
        t: f64,
        criterion: SolutionCriterion,
        sign: f64,
    ) -> Option<[Point2<f64>; 3]> {
        let x = self.lengths(combo, t)?;
        let mut pts = self.at_root;
        for &(i, ..) in &self.moving[..self.n_moving] {
            pts[i] = locate(&self.fs[i], x[i]);
        }
        if let Some(c) = self.normals.filter(|_| t > 0.0) {
            pts[c] = locate(&self.fs[c], x[c]);
        }
        if pts.iter().enumerate().any(|(i, a)| pts.iter().skip(i + 1).any(|b| (a.p - b.p).norm() < 1e-9)) {
            return None;
        }
        strictly_accepted(&pts, criterion, sign).then(|| pts.map(|l| l.p))
    }
}

/// The point of three smooth contacts that a walk places where its normal
/// passes through the others' (the one element point with no foot, axis
/// or end rule: the others move along their elements), if there is one.
fn placed_by_normals(fs: &[Feature; 3], motions: &[Motion; 3]) -> Option<usize> {
    if !fs.iter().all(|f| matches!(f, Feature::Element { .. })) {
        return None;
    }
    let mut staying = (0..3).filter(|&i| motions[i] == Motion::Stays);
    match (staying.next(), staying.next()) {
        (Some(c), None) => Some(c),
        _ => None,
    }
}

/// Where on its element point `c` of a smooth triple has its normal through
/// the intersection of the other two points' normals (the branch nearest
/// its arc length in `x`); `None` when those normals are parallel or no
/// such point lies on the element.
pub(super) fn concurrent_on(fs: &[Feature; 3], x: &[f64; 3], c: usize) -> Option<f64> {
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

pub(super) fn perimeter_of(p: &[Point2<f64>; 3]) -> f64 {
    (p[0] - p[1]).norm() + (p[1] - p[2]).norm() + (p[0] - p[2]).norm()
}

/// How a candidate on a region's boundary may walk into the region.
#[derive(Debug, Clone, Copy)]
pub(super) struct Walk {
    pub(super) fs: [Feature; 3],
    pub(super) rules: [Option<Rule>; 3],
    pub(super) s: [f64; 3],
    pub(super) combo: usize,
}

/// Checks a root: the triple itself when it satisfies the criterion
/// strictly (a foot point can, at second order: outside-in the side is at
/// its shortest, so both moves lengthen it), or else with its foot points
/// nudged [`NUDGE_MM`] into the region they bound. Returns the points and
/// how they may walk on (see [`Bracket`]).
pub(super) fn accept(
    fs: &[Feature; 3],
    rules: &[Option<Rule>; 3],
    s: [f64; 3],
    criterion: SolutionCriterion,
    sign: f64,
) -> Option<([Point2<f64>; 3], Option<Walk>)> {
    // Feet and axis points bound regions: they are nudged into them.
    let motions = motions(rules);
    let feet = motions.iter().filter(|&&m| m == Motion::Nudged).count();
    let ends = motions.iter().any(|m| matches!(m, Motion::FromEnd { .. }));
    let moves = Moves::new(fs, &motions, s);
    let nudged = || {
        (0..(1usize << feet)).find_map(|combo| {
            moves.triple(combo, NUDGE_MM, criterion, sign).map(|p| (p, Some(Walk { fs: *fs, rules: *rules, s, combo })))
        })
    };
    if ends {
        // A walk seed (its third point is placed by the others' normals
        // once they move): taken where the perimeter grows on past its
        // ends (the element's best triple would otherwise lie inside).
        let (p, walk) = nudged()?;
        let pts = &moves.at_root;
        let grows_past = |i: usize, far: bool| {
            let (out, k) = pts[i].leave[if far { 0 } else { 1 }];
            let rate = |j: usize| side_rates(&pts[i], p[j], out, k).0;
            rate((i + 1) % 3) + rate((i + 2) % 3) > RATE_TOL
        };
        return (0..3)
            .all(|i| !matches!(motions[i], Motion::FromEnd { far } if !grows_past(i, far)))
            .then_some((p, walk));
    }
    if let Some(p) = moves.triple(0, 0.0, criterion, sign) {
        return Some((p, None));
    }
    if feet == 0 {
        return None;
    }
    nudged()
}

/// Where along a walk its first held triple lies: past `lo` (mm, walked
/// and not held there) and at or before `hi` (held there, at `at_hi`).
///
/// A region's boundary can also bound where the part is held (the contact
/// forces stop balancing before the lengths stop changing): the foot and
/// end points walk on into the region (three smooth contacts keeping their
/// normals concurrent, [`Moves::lengths`]), and the first held triple is
/// found by doubling ([`bracket_held`]) then bisecting to 10⁻³ mm
/// ([`bisect_held`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Bracket {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) at_hi: [Point2<f64>; 3],
}

impl Bracket {
    /// Whether [`bisect_held`] has nothing left to do: `at_hi` is the answer.
    pub(super) fn is_closed(&self) -> bool {
        self.hi - self.lo <= 1e-3
    }
}

/// The doubling half of a walk ([`Bracket`]): 4·10⁻⁴ mm, then four times
/// as far each test until a triple holds; `None` when the walk leaves its
/// elements or the criterion first.
pub(super) fn bracket_held(
    w: &Walk,
    criterion: SolutionCriterion,
    sign: f64,
    held: &dyn Fn(&[Point2<f64>; 3]) -> bool,
) -> Option<Bracket> {
    let moves = Moves::new(&w.fs, &motions(&w.rules), w.s);
    let at = |t: f64| moves.triple(w.combo, t, criterion, sign);
    let (mut lo, mut t) = (NUDGE_MM, NUDGE_MM * 4.0);
    while let Some(p) = at(t) {
        if held(&p) {
            return Some(Bracket { lo, hi: t, at_hi: p });
        }
        lo = t;
        t *= 4.0;
    }
    None
}

/// The bisecting half of a walk ([`Bracket`]): the first held triple of
/// `b`'s interval, to 10⁻³ mm.
pub(super) fn bisect_held(
    w: &Walk,
    b: &Bracket,
    criterion: SolutionCriterion,
    sign: f64,
    held: &dyn Fn(&[Point2<f64>; 3]) -> bool,
) -> [Point2<f64>; 3] {
    let moves = Moves::new(&w.fs, &motions(&w.rules), w.s);
    let at = |t: f64| moves.triple(w.combo, t, criterion, sign);
    let (mut lo, mut hi) = (b.lo, b.hi);
    while hi - lo > 1e-3 {
        let mid = 0.5 * (lo + hi);
        match at(mid) {
            Some(q) if held(&q) => hi = mid,
            _ => lo = mid,
        }
    }
    at(hi).unwrap_or(b.at_hi)
}

/// The most perimeter (mm) the triple [`bisect_held`] would find in `b`
/// can have, where it is known without bisecting; `None` otherwise.
///
/// Behavior: where every point of the walk moves along a straight line
/// (on a line element, or staying: a corner, or an element point that no
/// normal moves), each side is the length of an affine function of the
/// walked length, so it and the perimeter are convex in it: their largest
/// value over `[lo, hi]` is at an end. Arcs and the concurrent-normals
/// walk of three smooth contacts move points along curves: `None`.
pub(super) fn walk_perimeter_bound(w: &Walk, b: &Bracket) -> Option<f64> {
    let motions = motions(&w.rules);
    let straight = (0..3)
        .all(|i| motions[i] == Motion::Stays || matches!(w.fs[i], Feature::Element { e: Element::Line { .. }, .. }));
    if !straight || placed_by_normals(&w.fs, &motions).is_some() {
        return None;
    }
    let moves = Moves::new(&w.fs, &motions, w.s);
    let perimeter_at = |t: f64| {
        let x = moves.lengths(w.combo, t)?;
        Some(perimeter_of(&std::array::from_fn(|i| locate(&w.fs[i], x[i]).p)))
    };
    // 10⁻⁹ mm over the ends: rounding in the bisected triple's perimeter.
    Some(perimeter_at(b.lo)?.max(perimeter_at(b.hi)?) + 1e-9)
}
