//! The equations that place a solution's points ([`Rule`]) and their
//! solution for one feature triple ([`solve_rules`]), with the criterion's
//! strict test of the triples found.

use super::*;

/// The equation that places an element point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Rule {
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
pub(super) fn apart_mm(r: f64) -> f64 {
    2.0 * r + 1e-6
}

/// A point of a candidate: where it is and how the curve leaves it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Located {
    pub(super) p: Point2<f64>,
    /// Directions leaving the point along the curve, with the curve's
    /// curvature vector along each (zero on lines and at corners).
    pub(super) leave: [(Vector2<f64>, Vector2<f64>); 2],
}

#[inline]
pub(super) fn locate(f: &Feature, s: f64) -> Located {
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
pub(super) fn side_rates(p: &Located, q: Point2<f64>, e: Vector2<f64>, k: Vector2<f64>) -> (f64, f64) {
    let d = p.p - q;
    let len = d.norm().max(1e-300);
    let u = d / len;
    let first = e.dot(&u);
    let second = (1.0 - first * first) / len + k.dot(&u);
    (first, second)
}

/// Below this a first derivative counts as zero (the second order decides).
pub(super) const RATE_TOL: f64 = 1e-9;

/// `sign · change < 0` (inside-out: strictly shortens), first order first.
pub(super) fn improves(first: f64, second: f64, sign: f64) -> bool {
    if first.abs() > RATE_TOL {
        sign * first < 0.0
    } else {
        sign * second < -RATE_TOL
    }
}

/// Algorithm 1's step 3 for a located triple, in the continuum.
pub(super) fn strictly_accepted(pts: &[Located; 3], criterion: SolutionCriterion, sign: f64) -> bool {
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
pub(super) fn foot_on(e: &Element, q: Point2<f64>, far: bool) -> f64 {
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
pub(super) fn feet_within(e: &Element, q: Point2<f64>) -> Vec<f64> {
    let branches: &[bool] = if e.is_arc() { &[false, true] } else { &[false] };
    branches.iter().map(|&far| foot_on(e, q, far)).filter(|v| (0.0..=e.len()).contains(v)).collect()
}

/// Whether `p` is one of the curves' corners (within 10⁻⁷ mm).
pub(super) fn at_corner(corners: &[Point2<f64>], p: Point2<f64>) -> bool {
    corners.iter().any(|c| (c - p).norm() < 1e-7)
}

/// The arc length on arc `e` of the point at angle `phi` about its centre,
/// measured from its start in its sweep's sense, the turn chosen nearest
/// the arc's middle (may lie outside `[0, len]`). 0 on lines.
pub(super) fn arc_length_at(e: &Element, phi: f64) -> f64 {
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
pub(super) fn axis_on(e: &Element, c: Point2<f64>, dir: Vector2<f64>, far: bool) -> Option<f64> {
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
pub(super) fn foot_rate(e: &Element, q: Point2<f64>, tq: Vector2<f64>) -> f64 {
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
pub(super) struct Side {
    pub(super) u: Vector2<f64>,
    pub(super) len: f64,
    pub(super) rate: f64,
    /// The curvature vector of `p`'s curve along `u`.
    pub(super) k_u: f64,
    /// `p`'s and `q`'s tangents along their curves.
    pub(super) t_own: Vector2<f64>,
    pub(super) t_other: Vector2<f64>,
}

impl Side {
    pub(super) fn new(p: &Located, q: &Located) -> Side {
        let d = p.p - q.p;
        let len = d.norm().max(1e-300);
        let u = d / len;
        let (t_own, k) = p.leave[0];
        Side { u, len, rate: t_own.dot(&u), k_u: k.dot(&u), t_own, t_other: q.leave[0].0 }
    }
    /// d(t · u)/ds along `p`'s own curve.
    pub(super) fn by_own(&self) -> f64 {
        self.k_u + (self.t_own.norm_squared() - self.rate * self.rate) / self.len
    }
    /// d(t · u)/ds along `q`'s curve.
    pub(super) fn by_other(&self) -> f64 {
        -(self.t_own.dot(&self.t_other) - self.rate * self.u.dot(&self.t_other)) / self.len
    }
}

/// Solves the rules of the element points of one feature triple.
///
/// Behavior: a foot point is an explicit function of the point it is the
/// foot of ([`foot_on`], two branches on arcs), so only the stationary and
/// "apart" points (or one point of a cycle of feet) are unknowns of
/// Newton's method ([`newton`]); the feet follow. Every possible choice of
/// the followers' branches is solved from every start ([`starts`]).
///
/// Returns every distinct root found from the starts, as arc lengths
/// (0 for corners), each pushed with `rules` onto `out`.
fn solve_rules(features: &[Feature; 3], rules: &[Option<Rule>; 3], out: &mut Vec<([Option<Rule>; 3], [f64; 3])>) {
    let lens: [f64; 3] = std::array::from_fn(|i| features[i].element().map_or(0.0, |e| e.len()));
    let element = |i: usize| features[i].element();
    let feet: [Option<usize>; 3] = std::array::from_fn(|i| foot_of(rules, i));
    let foot_of = |i: usize| feet[i];
    // Three feet in a cycle: the first is solved for, the others follow.
    let cycle = (0..3).all(|i| foot_of(i).is_some());
    let is_axis = |i: usize| matches!(rules[i], Some(Rule::Axis { .. }));
    let (unknowns, nu) = pick(&|i| rules[i].is_some() && !is_axis(i) && (foot_of(i).is_none() || (cycle && i == 0)));
    let unknowns = &unknowns[..nu];
    let (followers, nf) = pick(&|i| foot_of(i).is_some() && !unknowns.contains(&i));
    let followers = &followers[..nf];
    // Branches of the followers on arcs (near or far side).
    let (branchy, nb) = pick(&|i| followers.contains(&i) && element(i).is_some_and(|e| e.is_arc()));
    let branchy = &branchy[..nb];
    // Corners and axis points stay where they are: located once.
    let mut base = [0.0; 3];
    for i in 0..3 {
        if let (Some(Rule::Axis { corner, leave, far }), Some(e)) = (rules[i], element(i)) {
            let Feature::Corner { p, e_prev, e_next, .. } = features[corner] else { return };
            let Some(s) = axis_on(&e, p, if leave == 0 { e_prev } else { e_next }, far) else { return };
            base[i] = s;
        }
    }
    // (The unknowns and followers are located afresh at every evaluation,
    // before they are read: a follower is read once the point it follows
    // is, and every chain of feet starts at an unknown or a placed point,
    // since two points each at the other's foot are never solved for:
    // [`solve_rule_choices`].)
    let unplaced = Located { p: Point2::origin(), leave: [(Vector2::zeros(), Vector2::zeros()); 2] };
    let mut system = RuleSystem { features, rules, feet, unknowns, followers, pts: [unplaced; 3], far: [false; 3] };
    for i in 0..3 {
        if !unknowns.contains(&i) && !followers.contains(&i) {
            system.pts[i] = locate(&features[i], base[i]);
        }
    }
    // This system's roots are the ones pushed from here on.
    let first = out.len();
    // A foot on an arc lies where the line from its centre through the point
    // it follows meets the arc: the near branch only if the arc faces that
    // point's box, the far one only if it faces away.
    let branch_possible = |i: usize, far: bool| -> bool {
        let (Some(e), Some(j)) = (element(i), foot_of(i)) else { return true };
        let Some((centre, angles)) = arc_angles(&e) else { return true };
        let towards = directions(&features[j].bbox(), &(centre, centre), 1e-6);
        overlaps(angles, if far { negate(towards) } else { towards })
    };
    let starts = starts(features, &lens, base, unknowns);
    for branches in 0..(1usize << branchy.len()) {
        let far: [bool; 3] =
            std::array::from_fn(|i| branchy.iter().position(|&k| k == i).is_some_and(|bit| branches & (1 << bit) != 0));
        if branchy.iter().any(|&i| !branch_possible(i, far[i])) {
            continue;
        }
        system.far = far;
        for start in starts.iter() {
            let Some(mut x) = newton(&mut system, &lens, start) else { continue };
            let tol = 1e-9;
            if (0..3).any(|i| rules[i].is_some() && (x[i] < -tol || x[i] > lens[i] + tol)) {
                continue;
            }
            for i in 0..3 {
                if rules[i].is_some() {
                    x[i] = x[i].clamp(0.0, lens[i]);
                }
            }
            if out[first..].iter().all(|(_, q)| (0..3).any(|i| (q[i] - x[i]).abs() > 1e-7)) {
                out.push((*rules, x));
            }
        }
    }
}

/// [`solve_rules`] for every choice of one rule per point from `choices`,
/// pushing every root onto `out`, except where two points are each at the
/// other's foot (or each just apart from the other): parallel elements at
/// constant distance, never strict.
pub(super) fn solve_rule_choices(
    features: &[Feature; 3],
    choices: &[Vec<Option<Rule>>; 3],
    out: &mut Vec<([Option<Rule>; 3], [f64; 3])>,
) {
    for r0 in &choices[0] {
        for r1 in &choices[1] {
            for r2 in &choices[2] {
                let rules = [*r0, *r1, *r2];
                let mutual = (0..3).any(|i| match rules[i] {
                    Some(Rule::Foot(j)) => rules[j] == Some(Rule::Foot(i)),
                    Some(Rule::Apart(j, _)) => matches!(rules[j], Some(Rule::Apart(k, _)) if k == i),
                    _ => false,
                });
                if !mutual {
                    solve_rules(features, &rules, out);
                }
            }
        }
    }
}

/// The point whose foot the `i`-th point is, if its rule is a foot.
fn foot_of(rules: &[Option<Rule>; 3], i: usize) -> Option<usize> {
    match rules[i] {
        Some(Rule::Foot(j)) => Some(j),
        _ => None,
    }
}

/// The indices (of three) that `keep` keeps, and how many: a set of at most
/// three points without allocating (this runs thousands of times per solve).
fn pick(keep: &dyn Fn(usize) -> bool) -> ([usize; 3], usize) {
    let (mut set, mut n) = ([0usize; 3], 0);
    for i in (0..3).filter(|&i| keep(i)) {
        set[n] = i;
        n += 1;
    }
    (set, n)
}

/// One feature triple's rules for one choice of the followers' branches:
/// the unknowns Newton's method solves for, the feet that follow them, the
/// points placed once (corners, axis points).
struct RuleSystem<'a> {
    features: &'a [Feature; 3],
    rules: &'a [Option<Rule>; 3],
    /// The point each point is the foot of, if its rule is a foot.
    feet: [Option<usize>; 3],
    unknowns: &'a [usize],
    followers: &'a [usize],
    /// The points: those placed once (corners, axis points) as placed,
    /// the unknowns and followers as the last evaluation located them
    /// (kept here, not copied out, as Newton's method evaluates the
    /// system a few thousand times a solve).
    pts: [Located; 3],
    /// Each follower's branch on its arc (`true`: the far side).
    far: [bool; 3],
}

impl RuleSystem<'_> {
    /// All three arc lengths from the unknowns' values `s`, with their
    /// derivatives by the unknowns if `rates` (`dx[m][slot]`: a follower's
    /// is its foot's rate along the point it follows, by the chain rule),
    /// locating the points they place into `self.pts`.
    #[inline(always)]
    fn complete(&mut self, s: &[f64; 3], rates: bool) -> ([f64; 3], [[f64; 3]; 3]) {
        let features = self.features;
        let mut x = *s;
        let mut dx = [[0.0; 3]; 3];
        for (slot, &i) in self.unknowns.iter().enumerate() {
            dx[i][slot] = 1.0;
            self.pts[i] = locate(&features[i], x[i]);
        }
        let mut known: [bool; 3] = std::array::from_fn(|i| !self.followers.contains(&i));
        let pts = &mut self.pts;
        for _ in 0..3 {
            for &i in self.followers {
                let j = self.feet[i].unwrap_or(i);
                if !known[i] && known[j] {
                    if let Some(e) = features[i].element() {
                        x[i] = foot_on(&e, pts[j].p, self.far[i]);
                        if rates {
                            let rate = foot_rate(&e, pts[j].p, pts[j].leave[0].0);
                            dx[i] = dx[j].map(|v| v * rate);
                        }
                        pts[i] = locate(&features[i], x[i]);
                    }
                    known[i] = true;
                }
            }
        }
        (x, dx)
    }

    /// The three arc lengths of a system without unknowns (every point
    /// placed or a foot: explicit).
    fn explicit(&mut self, s: &[f64; 3]) -> [f64; 3] {
        self.complete(s, false).0
    }

    /// The rules' residuals at `s` and their Jacobian by the unknowns, and
    /// the three arc lengths.
    fn evaluate(&mut self, s: &[f64; 3]) -> ([f64; 3], Matrix3<f64>, [f64; 3]) {
        let (x, dx) = self.complete(s, true);
        let pts = &self.pts;
        let (mut r, mut jac) = ([0.0; 3], Matrix3::zeros());
        for (slot, &i) in self.unknowns.iter().enumerate() {
            // Partial derivatives by the three points' arc lengths.
            let mut by_x = [0.0; 3];
            r[slot] = match self.rules[i].unwrap() {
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
            for col in 0..self.unknowns.len() {
                jac[(slot, col)] = (0..3).map(|m| by_x[m] * dx[m][col]).sum();
            }
        }
        (r, jac, x)
    }
}

/// Newton's starts: `base` with each unknown at one, two or three points of
/// its element (arcs beyond a quarter turn can hold two roots of a foot or
/// an extremum, beyond a half turn three).
fn starts(features: &[Feature; 3], lens: &[f64; 3], base: [f64; 3], unknowns: &[usize]) -> Starts {
    let starts_of = |i: usize| -> ([f64; 3], usize) {
        match features[i] {
            Feature::Element { e: Element::Arc { sweep_rad, .. }, .. } if sweep_rad.abs() > std::f64::consts::PI => {
                ([lens[i] / 6.0, lens[i] / 2.0, lens[i] * 5.0 / 6.0], 3)
            }
            Feature::Element { e: Element::Arc { sweep_rad, .. }, .. }
                if sweep_rad.abs() > std::f64::consts::FRAC_PI_2 + 1e-9 =>
            {
                ([lens[i] * 0.25, lens[i] * 0.75, 0.0], 2)
            }
            _ => ([lens[i] * 0.5, 0.0, 0.0], 1),
        }
    };
    let mut out = Starts { base, unknowns: [0; 3], values: [[0.0; 3]; 3], counts: [1; 3], n: unknowns.len() };
    for (slot, &i) in unknowns.iter().enumerate() {
        out.unknowns[slot] = i;
        (out.values[slot], out.counts[slot]) = starts_of(i);
    }
    out
}

/// Newton's starts ([`starts`]): every combination of each unknown's one
/// to three values, the earlier unknowns varying slowest; made as they are
/// asked for (this runs for every rule choice of every triple).
struct Starts {
    base: [f64; 3],
    unknowns: [usize; 3],
    values: [[f64; 3]; 3],
    counts: [usize; 3],
    n: usize,
}

impl Starts {
    fn iter(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        let total: usize = self.counts[..self.n].iter().product();
        (0..total).map(move |k| {
            let (mut x, mut rest) = (self.base, k);
            for slot in (0..self.n).rev() {
                x[self.unknowns[slot]] = self.values[slot][rest % self.counts[slot]];
                rest /= self.counts[slot];
            }
            x
        })
    }
}

/// Newton's method on `system` from `start`: the three arc lengths at the
/// root, or `None` when the start does not converge (still far from a root
/// after 8 or 16 iterations, pushed out of its element twice running, or
/// 30 iterations).
///
/// Behavior: each step is Newton's (unused unknowns padded with the
/// identity), the regularised least-squares step where the Jacobian is
/// singular; a step moves an unknown at most a quarter of its element and
/// keeps it within 5 % beyond its ends.
fn newton(system: &mut RuleSystem, lens: &[f64; 3], start: [f64; 3]) -> Option<[f64; 3]> {
    let unknowns = system.unknowns;
    let d = unknowns.len();
    let mut s = start;
    if d == 0 {
        return Some(system.explicit(&s));
    }
    // Unknowns held at their clamp by the last step (a root beyond the element).
    let mut pinned = [false; 3];
    for iteration in 0..30 {
        let (r, jac, x) = system.evaluate(&s);
        let norm = r.iter().take(d).fold(0.0f64, |m, v| m.max(v.abs()));
        if norm < 1e-11 {
            // The arc lengths at the root, as evaluated.
            return Some(x);
        }
        // Newton converges fast or not at all: give up on a start that is
        // still far from a root.
        if (iteration >= 8 && norm > 1e-4) || (iteration >= 16 && norm > 1e-8) {
            break;
        }
        let step = match single_step(&jac, &r, d) {
            Some(step) => step,
            None => {
                let mut square = jac;
                for slot in d..3 {
                    square[(slot, slot)] = 1.0;
                }
                let r3 = Vector3::new(r[0], r[1], r[2]);
                match square.try_inverse() {
                    Some(inv) if inv.iter().all(|v| v.is_finite() && v.abs() < 1e12) => -(inv * r3),
                    _ => {
                        let lhs = square.transpose() * square + Matrix3::identity() * 1e-14;
                        let Some(step) = lhs.cholesky().map(|c| c.solve(&-(square.transpose() * r3))) else { break };
                        step
                    }
                }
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
        // Pushed out of its element twice running: the root, if any, lies
        // beyond it.
        if stuck {
            break;
        }
    }
    None
}

/// Newton's step for a system of one unknown (most systems), where the
/// padded Jacobian's inverse passes [`newton`]'s test: that inverse is
/// 1/j beside the identity, and its product with the residuals has zeros
/// for all other terms, so the step is −((1/j)·r₀), the same to the bit
/// without the 3×3 inverse and product. `None` otherwise.
pub(super) fn single_step(jac: &Matrix3<f64>, r: &[f64; 3], d: usize) -> Option<Vector3<f64>> {
    let j = jac[(0, 0)];
    let inv = 1.0 / j;
    (d == 1 && j.is_finite() && j != 0.0 && inv.is_finite() && inv.abs() < 1e12)
        .then(|| Vector3::new(-(inv * r[0]), 0.0, 0.0))
}
