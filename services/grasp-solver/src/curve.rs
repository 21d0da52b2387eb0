//! The exact curve of finger centres of a loop: lines and circular arcs.
//!
//! A finger of radius r touches the loop when its centre lies on the loop
//! offset by r into the free space (the right of the loop's direction, by
//! the conventions of [`rfa_shared::part`]). The loop's exact pieces
//! ([`PartLoop::pieces`]: straight edges and true arcs) offset to lines and
//! arcs; where the loop turns towards the free space the finger rolls round
//! the vertex (an arc of radius r); where it turns away the offsets cross
//! and the finger wedges between two pieces (a [`Corner`], two contacts).
//! A piece that the offset would reverse (a fillet smaller than the finger,
//! a short edge between two wedges) is unreachable: it is dropped and its
//! neighbours meet, as the finger does on the part.
//!
//! Entry points: [`CentreCurve::build`]; [`Element`] for points, tangents
//! and lengths along the curve; [`sample`] for Algorithm 1's step 1 on it.

use nalgebra::{Point2, Vector2};
use rfa_shared::part::{LoopPiece, PartLoop};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OffsetError {
    #[error("loop {loop_index}: finger radius {radius_mm} mm is too large for the feature near ({x:.3}, {y:.3}) mm; use thinner fingers (gripper.finger_radius_mm) or mark the loop graspable = false")]
    TooTight { loop_index: usize, radius_mm: f64, x: f64, y: f64 },
}

/// A smooth piece of a centre curve, parametrised by arc length `s ∈ [0, len]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Element {
    Line {
        a: Point2<f64>,
        b: Point2<f64>,
    },
    /// From `start_rad` sweeping `sweep_rad` (positive counter-clockwise).
    Arc {
        centre: Point2<f64>,
        radius: f64,
        start_rad: f64,
        sweep_rad: f64,
    },
}

/// A loop's pieces as curve elements (lines and exact arcs).
pub fn elements_of(lp: &PartLoop) -> Vec<Element> {
    lp.pieces().into_iter().map(Element::from).collect()
}

/// Every loop's pieces as curve elements ([`elements_of`]), in the part's
/// loop order (a search makes them once for its many contact tests).
pub fn loop_elements(part: &rfa_shared::part::PartModel) -> Vec<Vec<Element>> {
    part.loops.iter().map(elements_of).collect()
}

impl From<LoopPiece> for Element {
    fn from(p: LoopPiece) -> Element {
        match p {
            LoopPiece::Line(a, b) => Element::Line { a, b },
            LoopPiece::Arc { centre_mm, radius_mm, start_rad, sweep_rad } => {
                Element::Arc { centre: centre_mm, radius: radius_mm, start_rad, sweep_rad }
            }
        }
    }
}

impl Element {
    pub fn len(&self) -> f64 {
        match *self {
            Element::Line { a, b } => (b - a).norm(),
            Element::Arc { radius, sweep_rad, .. } => radius * sweep_rad.abs(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() <= 0.0
    }

    pub fn point(&self, s: f64) -> Point2<f64> {
        match *self {
            Element::Line { a, b } => {
                let l = (b - a).norm();
                if l > 0.0 {
                    a + (b - a) * (s / l)
                } else {
                    a
                }
            }
            Element::Arc { centre, radius, start_rad, sweep_rad } => {
                let t = start_rad + sweep_rad.signum() * s / radius;
                centre + Vector2::new(t.cos(), t.sin()) * radius
            }
        }
    }

    /// Unit tangent in the direction of increasing `s`.
    pub fn tangent(&self, s: f64) -> Vector2<f64> {
        match *self {
            Element::Line { a, b } => (b - a).normalize(),
            Element::Arc { radius, start_rad, sweep_rad, .. } => {
                let sg = sweep_rad.signum();
                let t = start_rad + sg * s / radius;
                Vector2::new(-t.sin(), t.cos()) * sg
            }
        }
    }

    pub fn start(&self) -> Point2<f64> {
        self.point(0.0)
    }

    pub fn end(&self) -> Point2<f64> {
        self.point(self.len())
    }

    pub fn is_arc(&self) -> bool {
        matches!(self, Element::Arc { .. })
    }

    /// The closest point of the element to `p`: `(s, point)`.
    pub fn closest(&self, p: &Point2<f64>) -> (f64, Point2<f64>) {
        match *self {
            Element::Line { a, b } => {
                let ab = b - a;
                let l2 = ab.norm_squared();
                let t = if l2 > 0.0 { ((p - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
                (t * l2.sqrt(), a + ab * t)
            }
            Element::Arc { centre, radius, start_rad, sweep_rad } => {
                let w = p - centre;
                let phi = w.y.atan2(w.x);
                let sg = sweep_rad.signum();
                // Angle from the start in the sweep's sense, in [0, 2π).
                let mut d = (phi - start_rad) * sg;
                d = d.rem_euclid(std::f64::consts::TAU);
                if d <= sweep_rad.abs() && w.norm() > 0.0 {
                    let s = d * radius;
                    (s, self.point(s))
                } else {
                    let (s0, s1) = (self.start(), self.end());
                    if (p - s0).norm() <= (p - s1).norm() {
                        (0.0, s0)
                    } else {
                        (self.len(), s1)
                    }
                }
            }
        }
    }
}

/// A corner of a centre curve: the finger touches both neighbouring pieces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    pub point: Point2<f64>,
    /// Unit directions leaving the corner along the curve, backwards and forwards.
    pub e_prev: Vector2<f64>,
    pub e_next: Vector2<f64>,
}

/// The exact centre curve of one loop.
#[derive(Debug, Clone)]
pub struct CentreCurve {
    pub loop_index: usize,
    /// In loop order; consecutive elements meet at a corner or smoothly.
    pub elements: Vec<Element>,
    pub corners: Vec<Corner>,
}

fn right_normal(t: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(t.y, -t.x)
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// An offset piece with trimmable ends: lines by their points, arcs by
/// their (unwrapped) end angles.
#[derive(Debug, Clone, Copy)]
enum Raw {
    Line { a: Point2<f64>, b: Point2<f64>, dir: Vector2<f64> },
    Arc { centre: Point2<f64>, radius: f64, t0: f64, t1: f64, sign: f64 },
}

impl Raw {
    fn element(&self) -> Element {
        match *self {
            Raw::Line { a, b, .. } => Element::Line { a, b },
            Raw::Arc { centre, radius, t0, t1, .. } => {
                Element::Arc { centre, radius, start_rad: t0, sweep_rad: t1 - t0 }
            }
        }
    }
    fn reversed(&self) -> bool {
        match *self {
            Raw::Line { a, b, dir } => (b - a).dot(&dir) <= 1e-9,
            Raw::Arc { radius, t0, t1, sign, .. } => (t1 - t0) * sign * radius <= 1e-9,
        }
    }
    fn end_tangent(&self) -> Vector2<f64> {
        match *self {
            Raw::Line { dir, .. } => dir,
            Raw::Arc { t1, sign, .. } => Vector2::new(-t1.sin(), t1.cos()) * sign,
        }
    }
    fn start_tangent(&self) -> Vector2<f64> {
        match *self {
            Raw::Line { dir, .. } => dir,
            Raw::Arc { t0, sign, .. } => Vector2::new(-t0.sin(), t0.cos()) * sign,
        }
    }
    fn set_start(&mut self, x: Point2<f64>) {
        match self {
            Raw::Line { a, .. } => *a = x,
            Raw::Arc { centre, t0, .. } => *t0 = unwrap_near((x - *centre).y.atan2((x - *centre).x), *t0),
        }
    }
    fn set_end(&mut self, x: Point2<f64>) {
        match self {
            Raw::Line { b, .. } => *b = x,
            Raw::Arc { centre, t1, .. } => *t1 = unwrap_near((x - *centre).y.atan2((x - *centre).x), *t1),
        }
    }
    fn midpoint(&self) -> Point2<f64> {
        self.element().point(self.element().len() / 2.0)
    }
}

fn unwrap_near(angle: f64, near: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    near + (angle - near + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI
}

/// Intersections of two raw pieces' full lines or circles.
fn intersections(p: &Raw, q: &Raw) -> Vec<Point2<f64>> {
    let line_circle = |a: Point2<f64>, d: Vector2<f64>, c: Point2<f64>, r: f64| -> Vec<Point2<f64>> {
        let f = a - c;
        let (bq, cq) = (f.dot(&d), f.norm_squared() - r * r);
        let disc = bq * bq - cq;
        if disc < -1e-12 {
            return Vec::new();
        }
        let s = disc.max(0.0).sqrt();
        vec![a + d * (-bq - s), a + d * (-bq + s)]
    };
    match (*p, *q) {
        (Raw::Line { a, dir: d, .. }, Raw::Line { a: b, dir: e, .. }) => {
            let den = cross(d, e);
            if den.abs() < 1e-12 {
                return Vec::new();
            }
            let t = cross(b - a, e) / den;
            vec![a + d * t]
        }
        (Raw::Line { a, dir, .. }, Raw::Arc { centre, radius, .. })
        | (Raw::Arc { centre, radius, .. }, Raw::Line { a, dir, .. }) => line_circle(a, dir, centre, radius),
        (Raw::Arc { centre: c0, radius: r0, .. }, Raw::Arc { centre: c1, radius: r1, .. }) => {
            let dv = c1 - c0;
            let d = dv.norm();
            if d < 1e-12 || d > r0 + r1 + 1e-9 || d < (r0 - r1).abs() - 1e-9 {
                return Vec::new();
            }
            let a = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d);
            let h = (r0 * r0 - a * a).max(0.0).sqrt();
            let m = c0 + dv * (a / d);
            let perp = Vector2::new(-dv.y, dv.x) / d;
            vec![m + perp * h, m - perp * h]
        }
    }
}

/// How two consecutive offset pieces meet.
#[derive(Debug, Clone, Copy)]
enum Joint {
    Smooth,
    /// The loop turns towards the free space at `vertex`: the finger rolls.
    Roll {
        vertex: Point2<f64>,
    },
    /// The offsets cross near `estimate`: a wedge corner.
    Wedge {
        estimate: Point2<f64>,
    },
}

impl CentreCurve {
    /// The curve's length (mm): its elements' lengths summed.
    pub fn length_mm(&self) -> f64 {
        self.elements.iter().map(Element::len).sum()
    }

    /// Builds the centre curve of `lp` for fingers of radius `r` (mm).
    ///
    /// Errors: [`OffsetError::TooTight`] when the loop has no room for the
    /// finger (every piece unreachable, or offsets that do not meet).
    pub fn build(lp: &PartLoop, loop_index: usize, r: f64) -> Result<CentreCurve, OffsetError> {
        let pieces: Vec<LoopPiece> = lp.pieces().into_iter().filter(|p| p.length_mm() > 1e-12).collect();
        let too_tight = |x: Point2<f64>| OffsetError::TooTight { loop_index, radius_mm: r, x: x.x, y: x.y };
        let first = lp.vertices_mm.first().copied().unwrap_or(Point2::origin());
        if pieces.is_empty() {
            return Err(too_tight(first));
        }
        // Offsets, untrimmed, and the joint after each.
        let mut raws: Vec<Raw> = Vec::new();
        let mut joints: Vec<Joint> = Vec::new();
        let n = pieces.len();
        let tangent_at = |p: &LoopPiece, end: bool| -> Vector2<f64> {
            match *p {
                LoopPiece::Line(a, b) => (b - a).normalize(),
                LoopPiece::Arc { start_rad, sweep_rad, .. } => {
                    let t = if end { start_rad + sweep_rad } else { start_rad };
                    Vector2::new(-t.sin(), t.cos()) * sweep_rad.signum()
                }
            }
        };
        let mut dropped_first = Vec::new();
        for (k, p) in pieces.iter().enumerate() {
            let raw = match *p {
                LoopPiece::Line(a, b) => {
                    let dir = (b - a).normalize();
                    let nrm = right_normal(dir);
                    Raw::Line { a: a + nrm * r, b: b + nrm * r, dir }
                }
                LoopPiece::Arc { centre_mm, radius_mm, start_rad, sweep_rad } => {
                    // Counter-clockwise travel has the free space outside the circle.
                    let radius = if sweep_rad > 0.0 { radius_mm + r } else { radius_mm - r };
                    Raw::Arc {
                        centre: centre_mm,
                        radius,
                        t0: start_rad,
                        t1: start_rad + sweep_rad,
                        sign: sweep_rad.signum(),
                    }
                }
            };
            let degenerate = matches!(raw, Raw::Arc { radius, .. } if radius <= 1e-9);
            if degenerate {
                dropped_first.push(k);
            }
            raws.push(raw);
            let next = &pieces[(k + 1) % n];
            let (t0, t1) = (tangent_at(p, true), tangent_at(next, false));
            let vertex = p.point_at(1.0);
            let turn = cross(t0, t1);
            let joint = if turn.abs() < 1e-9 && t0.dot(&t1) > 0.0 {
                Joint::Smooth
            } else if turn > 0.0 {
                Joint::Roll { vertex }
            } else {
                let (n0, n1) = (right_normal(t0), right_normal(t1));
                Joint::Wedge { estimate: vertex + (n0 + n1) * (r / (1.0 + n0.dot(&n1)).max(1e-9)) }
            };
            joints.push(joint);
        }
        let mut alive: Vec<bool> = (0..n).map(|k| !dropped_first.contains(&k)).collect();
        loop {
            let live: Vec<usize> = (0..n).filter(|&k| alive[k]).collect();
            if live.is_empty() {
                return Err(too_tight(first));
            }
            let mut trimmed: Vec<Raw> = raws.clone();
            let m = live.len();
            // The joint between live[i] and live[i+1] is the joint recorded
            // after live[i] when nothing between them was dropped.
            let mut corner_at: Vec<Option<Point2<f64>>> = vec![None; m];
            let mut roll_at: Vec<Option<Point2<f64>>> = vec![None; m];
            let mut failed = None;
            for i in 0..m {
                let (ka, kb) = (live[i], live[(i + 1) % m]);
                // Pieces dropped between two live ones: their neighbours meet.
                let joint = if (ka + 1) % n == kb {
                    joints[ka]
                } else {
                    Joint::Wedge { estimate: raws[(ka + 1) % n].midpoint() }
                };
                match joint {
                    Joint::Smooth => {}
                    Joint::Roll { vertex } => {
                        if r > 0.0 {
                            roll_at[i] = Some(vertex);
                        } else {
                            corner_at[i] = Some(vertex);
                        }
                    }
                    Joint::Wedge { estimate } => {
                        if m == 1 {
                            failed = Some(estimate);
                            break;
                        }
                        let xs = intersections(&raws[ka], &raws[kb]);
                        let Some(x) =
                            xs.into_iter().min_by(|p, q| (p - estimate).norm().total_cmp(&(q - estimate).norm()))
                        else {
                            failed = Some(estimate);
                            break;
                        };
                        trimmed[ka].set_end(x);
                        trimmed[kb].set_start(x);
                        corner_at[i] = Some(x);
                    }
                }
            }
            if let Some(x) = failed {
                return Err(too_tight(x));
            }
            // A reversed piece is unreachable: drop it and join its neighbours.
            if let Some(&k) = live.iter().find(|&&k| trimmed[k].reversed()) {
                alive[k] = false;
                continue;
            }
            let mut elements = Vec::new();
            let mut corners = Vec::new();
            for i in 0..m {
                let (ka, kb) = (live[i], live[(i + 1) % m]);
                elements.push(trimmed[ka].element());
                if let Some(v) = roll_at[i] {
                    let (n0, n1) = (right_normal(trimmed[ka].end_tangent()), right_normal(trimmed[kb].start_tangent()));
                    let a0 = n0.y.atan2(n0.x);
                    let sweep = cross(n0, n1).atan2(n0.dot(&n1)).rem_euclid(std::f64::consts::TAU);
                    elements.push(Element::Arc { centre: v, radius: r, start_rad: a0, sweep_rad: sweep });
                }
                if let Some(x) = corner_at[i] {
                    corners.push(Corner {
                        point: x,
                        e_prev: -trimmed[ka].end_tangent(),
                        e_next: trimmed[kb].start_tangent(),
                    });
                }
            }
            return Ok(CentreCurve { loop_index, elements: merge_collinear(elements), corners });
        }
    }

    /// Distance from `p` to the curve.
    pub fn distance(&self, p: &Point2<f64>) -> f64 {
        self.elements.iter().map(|e| (e.closest(p).1 - p).norm()).fold(f64::INFINITY, f64::min)
    }
}

/// Consecutive lines that continue one another (a polyline drawn in
/// pieces, a mesh's edge) become one line: fewer features, same curve.
fn merge_collinear(elements: Vec<Element>) -> Vec<Element> {
    let continues = |a: &Element, b: &Element| match (a, b) {
        (Element::Line { a: a0, b: a1 }, Element::Line { a: b0, b: b1 }) => {
            let (u, v) = (a1 - a0, b1 - b0);
            (a1 - b0).norm() < 1e-9 && cross(u, v).abs() <= 1e-12 * u.norm() * v.norm() && u.dot(&v) > 0.0
        }
        _ => false,
    };
    let mut out: Vec<Element> = Vec::with_capacity(elements.len());
    for e in elements {
        match (out.last_mut(), e) {
            (Some(last @ Element::Line { .. }), Element::Line { b, .. }) if continues(last, &e) => {
                if let Element::Line { b: end, .. } = last {
                    *end = b;
                }
            }
            _ => out.push(e),
        }
    }
    // The closing joint: the last line may continue into the first.
    if out.len() > 1 && continues(&out[out.len() - 1], &out[0]) {
        if let (Element::Line { a, .. }, Element::Line { b, .. }) = (out[out.len() - 1], out[0]) {
            out[0] = Element::Line { a, b };
            out.pop();
        }
    }
    out
}

/// How many samples [`sample`] takes on an element of length `len_mm` (a
/// float, so that a hostile spacing counts without overflow).
pub fn element_pieces(len_mm: f64, spacing_mm: f64) -> f64 {
    (len_mm / spacing_mm).ceil().max(1.0)
}

/// Algorithm 1 step 1 on a centre curve: every element's ends and points
/// equally spaced at most `spacing_mm` apart along it (arcs followed
/// exactly). Returns the points in curve order (a closed chain).
pub fn sample(curve: &CentreCurve, spacing_mm: f64) -> Vec<Point2<f64>> {
    let mut out = Vec::new();
    for e in &curve.elements {
        let l = e.len();
        let pieces = element_pieces(l, spacing_mm) as usize;
        for j in 0..pieces {
            out.push(e.point(l * j as f64 / pieces as f64));
        }
    }
    out
}

/// The convergent region of a grasp (mm, see
/// [`rfa_shared::msg::GraspQuality::convergent_region_mm`]): for each
/// finger, the distance along its centre curve, each way from its place,
/// over which the sum of its two sides keeps falling (inside-out; rising
/// outside-in), so that a finger started there is driven back; the
/// smallest over fingers and directions, at most half the curve.
///
/// `sign` is +1 inside-out, −1 outside-in. Performance: walks the curves
/// in steps of 10 `step_mm`, then resolves the last to `step_mm`.
pub fn convergent_region_mm(curves: &[&CentreCurve], centres: &[Point2<f64>], sign: f64, step_mm: f64) -> f64 {
    let mut region = f64::INFINITY;
    for (i, (curve, c)) in curves.iter().zip(centres).enumerate() {
        let lens: Vec<f64> = curve.elements.iter().map(Element::len).collect();
        let total: f64 = lens.iter().sum();
        if total <= 0.0 {
            return 0.0;
        }
        // Where the finger sits: arc length along the whole curve.
        let (mut at, mut best, mut before) = (0.0, f64::INFINITY, 0.0);
        for (e, l) in curve.elements.iter().zip(&lens) {
            let (s, q) = e.closest(c);
            if (q - c).norm() < best {
                best = (q - c).norm();
                at = before + s;
            }
            before += l;
        }
        let point_at = |mut s: f64| -> Point2<f64> {
            s = s.rem_euclid(total);
            for (e, l) in curve.elements.iter().zip(&lens) {
                if s <= *l {
                    return e.point(s);
                }
                s -= l;
            }
            curve.elements[0].start()
        };
        let sides = |p: Point2<f64>| -> f64 {
            sign * centres.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, q)| (p - q).norm()).sum::<f64>()
        };
        for dir in [1.0, -1.0] {
            // From `walked`, steps of `step` while the sides keep falling.
            let walk = |mut walked: f64, step: f64| {
                let mut last = sides(point_at(at + dir * walked));
                while walked < total / 2.0 {
                    let next = sides(point_at(at + dir * (walked + step)));
                    if next >= last {
                        break;
                    }
                    last = next;
                    walked += step;
                }
                walked
            };
            // Coarse steps of ten, then the last one again at full resolution.
            region = region.min(walk(walk(0.0, 10.0 * step_mm), step_mm));
        }
    }
    if region.is_finite() {
        region
    } else {
        0.0
    }
}

/// Every `t` at which the line `p + d t` (d a unit vector) meets the
/// element, pushed onto `out`.
fn line_hits(e: &Element, p: &Point2<f64>, d: &Vector2<f64>, out: &mut Vec<f64>) {
    match *e {
        Element::Line { a, b } => {
            let ab = b - a;
            let det = d.y * ab.x - d.x * ab.y;
            if det.abs() < 1e-12 * ab.norm().max(1e-300) {
                return;
            }
            let w = a - p;
            let t = (w.y * ab.x - w.x * ab.y) / det;
            let u = (w.y * d.x - w.x * d.y) / det;
            if (-1e-12..=1.0 + 1e-12).contains(&u) {
                out.push(t);
            }
        }
        Element::Arc { centre, radius, start_rad, sweep_rad } => {
            let w = p - centre;
            let half_b = d.dot(&w);
            let disc = half_b * half_b - (w.norm_squared() - radius * radius);
            if disc < 0.0 {
                return;
            }
            for t in [-half_b - disc.sqrt(), -half_b + disc.sqrt()] {
                let q = p + d * t - centre;
                let along = ((q.y.atan2(q.x) - start_rad) * sweep_rad.signum()).rem_euclid(std::f64::consts::TAU);
                if along <= sweep_rad.abs() + 1e-12 {
                    out.push(t);
                }
            }
        }
    }
}

/// The convergent region of a parallel-jaw grasp (mm, as
/// [`rfa_shared::msg::GraspQuality::convergent_region_mm`]): how far the
/// part may start off its planned place, in any direction of its planar
/// motions (x, y and a turn about the fingers' centroid, the turn measured
/// as the farthest finger moves), and the jaw's one closing motion still
/// drives it back.
///
/// Behavior: the jaw's fingers share one travel, each along its own
/// approach (`approaches`, part frame, from
/// [`rfa_shared::gripper::jaw_layout`]), so at a displaced part the jaw
/// can travel as far as the first finger to meet its centre curve allows:
/// T(g) = min over fingers of the travel from the planned centre to the
/// curve along its approach (the meeting nearest the plan). The plan is
/// where T is largest (0); frictionless, the part slides while the jaw
/// pushes so that T grows. Along each of [`JAW_DIRECTIONS`] directions
/// (the six axes and a Fibonacci lattice of the sphere of (x, y, turn))
/// the region is the distance over which T keeps falling, so that a part
/// started there is pushed back; the smallest over the directions. A plan
/// that is a saddle of T (it falls along the axes, rises along some mix of
/// them) gets 0. Walks in steps of 10 `step_mm`, then resolves the last to
/// `step_mm`; at most `limit_mm`.
///
/// Returns 0 where some direction leaves T flat (the fingers on a slot's
/// straight sides, slid along them) or rising, or where a finger's line
/// misses its curve.
///
/// Performance: a few hundred line-curve intersections per direction.
pub fn jaw_convergent_region_mm(
    curves: &[&CentreCurve],
    centres: &[Point2<f64>],
    approaches: &[Vector2<f64>],
    step_mm: f64,
    limit_mm: f64,
) -> f64 {
    if centres.is_empty() || curves.len() != centres.len() || approaches.len() != centres.len() {
        return 0.0;
    }
    let centroid = Point2::from(centres.iter().map(|c| c.coords).sum::<Vector2<f64>>() / centres.len() as f64);
    let lever = centres.iter().map(|c| (c - centroid).norm()).fold(0.0, f64::max).max(1e-9);
    let jaw = JawLines { curves, centres, approaches, centroid, lever };
    let mut hits = Vec::new();
    let mut region = limit_mm;
    for direction in jaw_directions() {
        let mut walk = |mut walked: f64, step: f64, limit: f64| {
            let Some(mut last) = jaw.travel(&direction, walked, &mut hits) else { return walked };
            while walked < limit {
                match jaw.travel(&direction, walked + step, &mut hits) {
                    Some(next) if next < last => {
                        last = next;
                        walked += step;
                    }
                    _ => break,
                }
            }
            walked
        };
        let coarse = walk(0.0, 10.0 * step_mm, region);
        region = region.min(walk(coarse, step_mm, region));
    }
    region
}

/// How many directions of the part's planar motions
/// [`jaw_convergent_region_mm`] walks.
pub const JAW_DIRECTIONS: usize = 6 + 64;

/// The six axes of (x, y, turn) each way, and 64 directions spread evenly
/// over the sphere (a Fibonacci lattice).
fn jaw_directions() -> impl Iterator<Item = [f64; 3]> {
    let axes = (0..6).map(|k| {
        let mut d = [0.0; 3];
        d[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
        d
    });
    let n = JAW_DIRECTIONS - 6;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let lattice = (0..n).map(move |k| {
        let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
        let r = (1.0 - z * z).sqrt();
        let a = golden * k as f64;
        [r * a.cos(), r * a.sin(), z]
    });
    axes.chain(lattice)
}

/// The jaw's finger lines against their centre curves, for
/// [`jaw_convergent_region_mm`].
struct JawLines<'a> {
    curves: &'a [&'a CentreCurve],
    centres: &'a [Point2<f64>],
    approaches: &'a [Vector2<f64>],
    centroid: Point2<f64>,
    lever: f64,
}

impl JawLines<'_> {
    /// The jaw's travel (mm, from the plan) with the part moved by `u` mm
    /// along the unit `direction` (x, y, and the turn about the centroid
    /// as the lever's end moves); `None` where a finger's line misses its
    /// curve.
    fn travel(&self, direction: &[f64; 3], u: f64, hits: &mut Vec<f64>) -> Option<f64> {
        let shift = Vector2::new(direction[0], direction[1]) * u;
        let angle = direction[2] * u / self.lever;
        // The fingers stay where they are; in the moved part's frame their
        // lines are moved back by the inverse motion.
        let back = nalgebra::Rotation2::new(-angle);
        let mut least = f64::INFINITY;
        for ((curve, c), a) in self.curves.iter().zip(self.centres).zip(self.approaches) {
            let p = self.centroid + back * (c - self.centroid - shift);
            let d = back * a;
            hits.clear();
            for e in &curve.elements {
                line_hits(e, &p, &d, hits);
            }
            let t = hits.iter().copied().min_by(|x, y| x.abs().total_cmp(&y.abs()))?;
            least = least.min(t);
        }
        Some(least)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::{LoopArc, LoopKind};

    /// A `s` x `s` mm square hole with exact fillets.
    fn rounded_square_hole(s: f64, fillet: f64, segs: usize) -> PartLoop {
        crate::reference::filleted_rectangle_hole(0.0, 0.0, s, s, fillet, segs)
    }

    #[test]
    fn a_filleted_hole_offsets_to_lines_and_smaller_arcs() {
        let c = CentreCurve::build(&rounded_square_hole(40.0, 5.0, 8), 1, 3.0).unwrap();
        assert!(c.corners.is_empty(), "{:?}", c.corners);
        assert_eq!(c.elements.iter().filter(|e| e.is_arc()).count(), 4);
        let perimeter = c.length_mm();
        // Four lines of 40 − 2·5 and four quarter circles of radius 2.
        assert!((perimeter - (4.0 * 30.0 + std::f64::consts::TAU * 2.0)).abs() < 1e-9, "{perimeter}");
        for e in &c.elements {
            for k in 0..=10 {
                let p = e.point(e.len() * k as f64 / 10.0);
                let lp = rounded_square_hole(40.0, 5.0, 8);
                assert!((lp.distance_to_boundary_mm(&p) - 3.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn the_convergent_region_is_the_plain_walk_to_its_resolution() {
        // Three fingers in a 40 mm filleted square hole, at random places
        // on its centre curve: the coarse-to-fine walk ends where a walk in
        // single steps does (within one step).
        use rand::{Rng, SeedableRng};
        let c = CentreCurve::build(&rounded_square_hole(40.0, 5.0, 8), 1, 3.0).unwrap();
        let total = c.length_mm();
        let point_at = |mut s: f64| {
            s = s.rem_euclid(total);
            for e in &c.elements {
                if s <= e.len() {
                    return e.point(s);
                }
                s -= e.len();
            }
            c.elements[0].start()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let step = 0.05;
        for _ in 0..2000 {
            let at: [f64; 3] = std::array::from_fn(|_| rng.gen_range(0.0..total));
            let centres = at.map(point_at);
            let plain = (0..3)
                .flat_map(|i| [1.0, -1.0].map(|dir| (i, dir)))
                .map(|(i, dir)| {
                    let sides = |s: f64| -> f64 {
                        (0..3).filter(|&j| j != i).map(|j| (point_at(at[i] + dir * s) - centres[j]).norm()).sum()
                    };
                    let mut walked = 0.0;
                    while walked < total / 2.0 && sides(walked + step) < sides(walked) {
                        walked += step;
                    }
                    walked
                })
                .fold(f64::INFINITY, f64::min);
            let region = convergent_region_mm(&[&c, &c, &c], &centres, 1.0, step);
            assert!((region - plain).abs() <= step + 1e-9, "{region} vs {plain}");
        }
    }

    /// A pentagonal hole with sharp corners, two on its left side that
    /// open towards +x (the jaw's pair, pressed along −x) and an apex on
    /// its right (the third finger, along +x).
    fn pentagon_hole() -> PartLoop {
        let v = [(0.0, 0.0), (0.0, 40.0), (60.0, 50.0), (80.0, 20.0), (60.0, -10.0)];
        PartLoop::new(LoopKind::Hole, true, v.iter().map(|&(x, y)| Point2::new(x, y)).collect())
    }

    #[test]
    fn a_jaw_in_three_corners_is_driven_back_and_one_on_a_slots_sides_is_not() {
        let c = CentreCurve::build(&pentagon_hole(), 1, 3.0).unwrap();
        assert_eq!(c.corners.len(), 5, "{:?}", c.elements);
        let mut k: Vec<Point2<f64>> = c.corners.iter().map(|k| k.point).collect();
        k.sort_by(|a, b| a.x.total_cmp(&b.x));
        let centres = [k[0], k[1], k[4]];
        let approaches = [Vector2::new(-1.0, 0.0), Vector2::new(-1.0, 0.0), Vector2::new(1.0, 0.0)];
        // Each finger wedged in its corner: the jaw's travel falls whichever
        // way the part starts off, until a finger's line leaves its corner.
        let region = jaw_convergent_region_mm(&[&c, &c, &c], &centres, &approaches, 0.05, 100.0);
        assert!(region > 1.0, "{region} from {centres:?}");
        // The same jaw on the straight sides of a slot: slid along them the
        // part leaves the jaw's travel as it was, so nothing brings it back.
        let slot = PartLoop::new(
            LoopKind::Hole,
            true,
            [(0.0, 0.0), (0.0, 40.0), (80.0, 40.0), (80.0, 0.0)].iter().map(|&(x, y)| Point2::new(x, y)).collect(),
        );
        let slot = CentreCurve::build(&slot, 1, 3.0).unwrap();
        let centres = [Point2::new(3.0, 10.0), Point2::new(3.0, 30.0), Point2::new(77.0, 20.0)];
        let region = jaw_convergent_region_mm(&[&slot; 3], &centres, &approaches, 0.05, 100.0);
        assert_eq!(region, 0.0, "a slot leaves the part free along its sides");
    }

    #[test]
    fn fillets_smaller_than_the_finger_become_wedges() {
        let c = CentreCurve::build(&rounded_square_hole(40.0, 1.0, 8), 1, 3.0).unwrap();
        assert_eq!(c.corners.len(), 4, "{:?}", c.elements);
        assert!(c.corners.iter().any(|k| (k.point - Point2::new(3.0, 3.0)).norm() < 1e-9));
        assert_eq!(c.elements.len(), 4);
    }

    #[test]
    fn outline_corners_roll_and_circles_stay_circles() {
        let outer = PartLoop::new(
            LoopKind::Outer,
            true,
            vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0), Point2::new(10.0, 10.0), Point2::new(0.0, 10.0)],
        );
        let c = CentreCurve::build(&outer, 0, 1.0).unwrap();
        assert!(c.corners.is_empty());
        let perimeter = c.length_mm();
        assert!((perimeter - (40.0 + std::f64::consts::TAU)).abs() < 1e-9, "{perimeter}");
        let mut hole = PartLoop::new(
            LoopKind::Hole,
            true,
            (0..12)
                .map(|k| {
                    let a = -(k as f64) * std::f64::consts::TAU / 12.0;
                    Point2::new(5.0 * a.cos(), 5.0 * a.sin())
                })
                .collect(),
        );
        hole.arcs = vec![LoopArc { first_vertex: 0, edge_count: 12, centre_mm: Point2::origin(), radius_mm: 5.0 }];
        let c = CentreCurve::build(&hole, 1, 2.0).unwrap();
        assert_eq!(c.elements.len(), 1);
        assert!((c.elements[0].len() - std::f64::consts::TAU * 3.0).abs() < 1e-9);
        assert!(CentreCurve::build(&hole, 1, 5.5).is_err());
    }
}
