//! The features of the centre curves (corners and elements) and the
//! triples of them worth solving ([`FeatureSet`]).

use super::*;

#[derive(Debug, Clone, Copy)]
pub(super) enum Feature {
    Corner { p: Point2<f64>, e_prev: Vector2<f64>, e_next: Vector2<f64>, loop_index: usize },
    Element { e: Element, loop_index: usize },
}

impl Feature {
    /// The curve element, `None` for a corner.
    pub(super) fn element(&self) -> Option<Element> {
        match *self {
            Feature::Element { e, .. } => Some(e),
            Feature::Corner { .. } => None,
        }
    }
    pub(super) fn loop_index(&self) -> usize {
        match *self {
            Feature::Corner { loop_index, .. } | Feature::Element { loop_index, .. } => loop_index,
        }
    }
    /// Axis-aligned box (min, max), conservative for arcs.
    pub(super) fn bbox(&self) -> (Point2<f64>, Point2<f64>) {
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

/// The centre curves' features: corners and elements.
pub(super) fn features(curves: &[CentreCurve]) -> Result<Vec<Feature>, SolveError> {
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

/// Buffers [`FeatureSet::triple_candidates`] reuses from one triple to the
/// next (a solve scans hundreds of triples): each point's rule choices and
/// the roots of their systems, with the roots checked so far; and the
/// candidates found, as points and how they may walk on.
#[derive(Default)]
pub(super) struct TripleScratch {
    per_point: [Vec<Option<Rule>>; 3],
    roots: Vec<([Option<Rule>; 3], [f64; 3])>,
    checked: Vec<([Motion; 3], [u64; 3])>,
    pub(super) found: Vec<([Point2<f64>; 3], Option<Walk>)>,
}

/// The features of the grasped centre curves, with what the scan of their
/// triples needs to know of each: its box, the directions of its contact
/// force (elements), the corners' points.
pub(super) struct FeatureSet<'a> {
    pub(super) req: &'a SolveRequest,
    /// +1 inside-out, −1 outside-in.
    pub(super) sign: f64,
    pub(super) feats: Vec<Feature>,
    pub(super) boxes: Vec<Aabb>,
    pub(super) forces: Vec<Option<AngleRange>>,
    pub(super) corners: Vec<Point2<f64>>,
}

impl<'a> FeatureSet<'a> {
    pub(super) fn new(part: &PartModel, req: &'a SolveRequest, curves: &[CentreCurve]) -> Result<Self, SolveError> {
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
    pub(super) fn triples(&self) -> Vec<(f64, [usize; 3])> {
        let (feats, boxes) = (&self.feats, &self.boxes);
        let f = feats.len();
        // The pairs' box distances, once each (the loops below ask each
        // pair about F times).
        let pair: Vec<f64> = (0..f * f).map(|ab| max_box_distance(&boxes[ab / f], &boxes[ab % f])).collect();
        let dist = |a: usize, b: usize| pair[a * f + b];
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
                    if pairs.iter().any(|&(a, b)| dist(a, b) < 2.0 * self.req.finger_radius_mm) {
                        continue;
                    }
                    let bound = dist(i, j) + dist(j, k) + dist(i, k);
                    triples.push((bound, idx));
                }
            }
        }
        triples.sort_by(|a, b| b.0.total_cmp(&a.0));
        triples
    }

    /// The equations that may place point `i` of triple `idx` (`None`: a
    /// corner, placed already), each passing the box tests of [`may_hold`].
    /// `fs` and `tbox`: the triple's features and boxes.
    pub(super) fn rule_choices(
        &self,
        idx: [usize; 3],
        fs: &[Feature; 3],
        tbox: &[Aabb; 3],
        i: usize,
        rules: &mut Vec<Option<Rule>>,
    ) {
        let (req, sign) = (self.req, self.sign);
        rules.clear();
        let Feature::Element { e, .. } = fs[i] else {
            rules.push(None);
            return;
        };
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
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
        rules.retain(|r| r.is_none_or(|r| may_hold(fs, tbox, i, r, sign)));
    }

    /// Whether two features' boxes come within [`apart_mm`] of each other.
    pub(super) fn near(&self, a: usize, b: usize) -> bool {
        let (p, q) = (&self.boxes[a], &self.boxes[b]);
        let dx = (p.0.x - q.1.x).max(q.0.x - p.1.x).max(0.0);
        let dy = (p.0.y - q.1.y).max(q.0.y - p.1.y).max(0.0);
        dx.hypot(dy) <= apart_mm(self.req.finger_radius_mm)
    }

    /// The candidates of feature triple `idx`, into `scratch.found`: its
    /// roots of every choice of rules (and, for three smooth contacts, its
    /// walk seeds) that satisfy step 3, as points and how they may walk on.
    /// `None` (and `found` left as it was) when the triple is three smooth
    /// contacts whose forces cannot balance (never held) and `with_unheld`
    /// is off.
    pub(super) fn triple_candidates(
        &self,
        idx: [usize; 3],
        with_unheld: bool,
        scratch: &mut TripleScratch,
    ) -> Option<()> {
        let (req, sign) = (self.req, self.sign);
        let fs: [Feature; 3] = idx.map(|i| self.feats[i]);
        let tbox: [Aabb; 3] = idx.map(|i| self.boxes[i]);
        if !triple_possible(&fs, &tbox, sign) {
            scratch.found.clear();
            return Some(());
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
        let TripleScratch { per_point, roots, checked, found } = scratch;
        for (i, rules) in per_point.iter_mut().enumerate() {
            self.rule_choices(idx, &fs, &tbox, i, rules);
        }
        roots.clear();
        solve_rule_choices(&fs, per_point, roots);
        if smooth_held && req.criterion == SolutionCriterion::MaximalLengths {
            roots.extend(walk_seeds(&fs, &tbox, &self.corners, sign));
        }
        // Several rule systems can have the very same root (a corner's foot
        // on a line parallel to one of its edges is also where that edge's
        // axis meets it): `accept` sees only the points and how they move,
        // so it would accept the second as it did the first, and the scan
        // of `solve_exact` would drop it as the same triple (test
        // `roots_with_the_same_points_and_motions_are_accepted_alike`).
        checked.clear();
        let mut first_time = |rules: &[Option<Rule>; 3], s: &[f64; 3]| {
            let key = (motions(rules), s.map(f64::to_bits));
            let new = !checked.contains(&key);
            if new {
                checked.push(key);
            }
            new
        };
        found.clear();
        found.extend(
            roots
                .drain(..)
                .filter(|(rules, s)| first_time(rules, s))
                .filter_map(|(rules, s)| accept(&fs, &rules, s, req.criterion, sign))
                // An element's end at a corner is the corner's (its own leaving directions).
                .filter(|(pts, _)| !(0..3).any(|m| fs[m].element().is_some() && at_corner(&self.corners, pts[m]))),
        );
        Some(())
    }
}
