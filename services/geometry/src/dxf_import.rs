//! DXF flat patterns into part loops (mm).
//!
//! ## Entry points
//! - [`import_dxf`]: a file into closed loops with their exact arcs, and a
//!   [`DxfReport`] of what was skipped, merged or assumed.
//! - [`classify_loops`]: imported loops into one outline and its holes, by
//!   containment (not file order).
//!
//! ## What is read
//! LINE, ARC, CIRCLE, ELLIPSE (full or partial), LWPOLYLINE and old-style
//! 2-D/3-D POLYLINE with bulges (exact arcs), SPLINE (control points with
//! knots and weights, or fit points only), and INSERT: blocks exploded with
//! their transform (base point, scale, rotation, column/row arrays, nested,
//! extrusion), entities on layer `0` inside a block taking the INSERT's
//! layer. Entities with extrusion (0, 0, −1) (mirrored object coordinates)
//! are placed correctly; anything not parallel to the XY plane is refused.
//! Text, dimensions, hatches and other annotation are skipped and counted;
//! so are bend lines, by their layer's name ([`is_bend_line_layer`]), with
//! a warning giving their end points. An entity that breaks the chain on
//! a layer of its own is named with the `ignore_layers` entry that drops it.
//! Any other entity is refused with its handle and layer, so a drawing is
//! never imported with pieces silently missing.
//!
//! Arcs stay exact: their samples (chord error ≤
//! [`crate::descriptor::CIRCLE_CHORD_ERROR_MM`]) carry a
//! [`rfa_shared::part::LoopArc`]. Ellipses and splines, which have no exact
//! form in the part model, are sampled finer ([`CURVE_CHORD_ERROR_MM`]).
//! An arc under a non-uniform block scale becomes an ellipse and is sampled.
//!
//! ## Normalisation
//! Units: `$INSUNITS` inch, foot, cm, m are scaled to mm; unitless files use
//! the descriptor's `units` with a warning giving the part's size in mm.
//! Duplicate edges (same line or arc twice) and overlapping collinear lines
//! are removed or merged, with a warning at their location. Loose pieces
//! are chained into closed loops end to end within `chain_tolerance_mm`, in
//! any order and direction; an end that meets no other end, or a point
//! where three or more ends meet, is an error with its coordinates.
//!
//! Performance: O(E log E) in the number of entities (hashed end points); a
//! 10 000-entity drawing imports in a few milliseconds (`cargo bench --bench geometry`).

use nalgebra::{Matrix2, Point2, Vector2};
use rfa_shared::part::LoopArc;
use std::collections::HashMap;
use std::f64::consts::TAU;
use std::path::Path;

/// Largest distance (mm) between an ellipse or spline and its samples.
pub const CURVE_CHORD_ERROR_MM: f64 = 0.0001;

/// Nested INSERTs deeper than this are taken for a cycle.
const MAX_BLOCK_DEPTH: usize = 16;

#[derive(Debug, Clone)]
pub struct DxfOptions {
    /// Units of a file without `$INSUNITS` ("mm", "inch", "m", "cm").
    pub fallback_units: String,
    /// Only these layers hold geometry (empty: all but `ignore_layers`).
    pub layers: Vec<String>,
    pub ignore_layers: Vec<String>,
    pub chain_tolerance_mm: f64,
}

impl Default for DxfOptions {
    fn default() -> Self {
        DxfOptions { fallback_units: "mm".into(), layers: vec![], ignore_layers: vec![], chain_tolerance_mm: 0.001 }
    }
}

/// What the import did besides producing loops.
#[derive(Debug, Default, Clone)]
pub struct DxfReport {
    /// Geometry entities read (after exploding blocks).
    pub entities_read: usize,
    pub skipped_annotation: usize,
    pub skipped_by_layer: usize,
    /// Entities on layers named for bend lines ([`is_bend_line_layer`]),
    /// skipped unless `layers` lists them.
    pub skipped_bend_lines: usize,
    /// Those layers, and the first bend lines' end points (mm), for the
    /// warning that says where they are.
    pub bend_line_layers: Vec<String>,
    pub bend_lines_mm: Vec<[Point2<f64>; 2]>,
    pub skipped_paper_space: usize,
    /// Duplicate edges removed and overlapping lines merged.
    pub duplicates_removed: usize,
    pub overlaps_merged: usize,
    pub warnings: Vec<String>,
}

/// One closed loop as imported (mm, drawing frame; orientation as drawn).
#[derive(Debug, Clone)]
pub struct ImportedLoop {
    pub vertices_mm: Vec<Point2<f64>>,
    pub arcs: Vec<LoopArc>,
    /// The loop is one CIRCLE (a rivet or locating hole, usually).
    pub from_circle: bool,
    /// The entities it came from, for messages ("LINE 1F on layer CUT", ...).
    pub origin: String,
    /// The layers of those entities (blocks: the effective layer).
    pub layers: Vec<String>,
}

/// mm per unit for a units name of the descriptor.
pub fn units_scale(name: &str) -> Option<f64> {
    match name {
        "mm" | "millimeter" | "millimetre" => Some(1.0),
        "cm" => Some(10.0),
        "m" | "meter" | "metre" => Some(1000.0),
        "inch" | "in" => Some(25.4),
        "foot" | "ft" => Some(304.8),
        _ => None,
    }
}

/// A 2-D affine map p ↦ m p + t (drawing units to mm, block transforms).
#[derive(Debug, Clone, Copy)]
struct Affine {
    m: Matrix2<f64>,
    t: Vector2<f64>,
}

impl Affine {
    fn scale(s: f64) -> Affine {
        Affine { m: Matrix2::identity() * s, t: Vector2::zeros() }
    }
    fn apply(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::from(self.m * p.coords + self.t)
    }
    /// self ∘ other: apply `other` first.
    fn then_after(&self, other: &Affine) -> Affine {
        Affine { m: self.m * other.m, t: self.m * other.t + self.t }
    }
    /// The uniform scale when the map keeps circles circles.
    fn conformal_scale(&self) -> Option<f64> {
        let g = self.m.transpose() * self.m;
        let s2 = (g[(0, 0)] + g[(1, 1)]) / 2.0;
        let tol = 1e-9 * s2.max(1e-300);
        ((g[(0, 0)] - g[(1, 1)]).abs() < tol && g[(0, 1)].abs() < tol).then(|| s2.sqrt())
    }
    fn mirrors(&self) -> bool {
        self.m.determinant() < 0.0
    }
}

/// Object coordinates of an entity with this extrusion direction, in the
/// world XY plane (the DXF arbitrary-axis algorithm for N = (0, 0, ±1)).
fn ocs(nz: f64, nx: f64, ny: f64, what: &str) -> Result<Affine, String> {
    if nx.abs() > 1e-9 || ny.abs() > 1e-9 || (nz.abs() - 1.0).abs() > 1e-9 {
        return Err(format!(
            "{what} is not in the XY plane (extrusion direction ({nx}, {ny}, {nz})); flatten the drawing to 2-D"
        ));
    }
    Ok(Affine { m: Matrix2::new(nz.signum(), 0.0, 0.0, 1.0), t: Vector2::zeros() })
}

/// One piece of an outline before chaining.
#[derive(Debug, Clone)]
struct Piece {
    pts: Vec<Point2<f64>>,
    arc: Option<(Point2<f64>, f64)>,
    circle: bool,
    origin: std::rc::Rc<str>,
    /// Set after the entity is read (blocks: the effective layer).
    layer: Option<std::rc::Rc<str>>,
}

fn arc_samples(c: Point2<f64>, r: f64, a0: f64, sweep: f64, chord_error: f64) -> Vec<Point2<f64>> {
    let half = (1.0 - (chord_error / r).min(1.0)).acos().max(1e-4);
    let n = ((sweep.abs() / (2.0 * half)).ceil() as usize).max(2);
    (0..=n)
        .map(|k| {
            let a = a0 + sweep * k as f64 / n as f64;
            Point2::new(c.x + r * a.cos(), c.y + r * a.sin())
        })
        .collect()
}

/// Samples a parametric curve on [t0, t1] so that no chord strays more than
/// `tol` from the curve (checked at chord midpoints, bisecting as needed).
fn sample_curve(f: &dyn Fn(f64) -> Point2<f64>, breaks: &[f64], tol: f64) -> Vec<Point2<f64>> {
    let mut out = vec![f(breaks[0])];
    fn refine(
        f: &dyn Fn(f64) -> Point2<f64>,
        t0: f64,
        p0: Point2<f64>,
        t1: f64,
        p1: Point2<f64>,
        tol: f64,
        depth: u32,
        out: &mut Vec<Point2<f64>>,
    ) {
        let tm = (t0 + t1) / 2.0;
        let pm = f(tm);
        // Quarter points too, so an S-shaped span is not taken for straight.
        let q1 = f((3.0 * t0 + t1) / 4.0);
        let q3 = f((t0 + 3.0 * t1) / 4.0);
        let dev =
            [pm, q1, q3].iter().map(|q| rfa_shared::part::point_segment_distance(q, &p0, &p1)).fold(0.0, f64::max);
        if depth < 24 && dev > tol {
            refine(f, t0, p0, tm, pm, tol, depth + 1, out);
            refine(f, tm, pm, t1, p1, tol, depth + 1, out);
        } else {
            out.push(p1);
        }
    }
    for w in breaks.windows(2) {
        // Four starting spans per break interval: a closed span's chord is a point.
        let ts: Vec<f64> = (0..=4).map(|k| w[0] + (w[1] - w[0]) * k as f64 / 4.0).collect();
        for s in ts.windows(2) {
            let p0 = *out.last().unwrap();
            refine(f, s[0], p0, s[1], f(s[1]), tol, 0, &mut out);
        }
    }
    out
}

/// A NURBS curve (de Boor, homogeneous coordinates).
fn nurbs_point(degree: usize, knots: &[f64], ctrl: &[Point2<f64>], weights: &[f64], u: f64) -> Point2<f64> {
    let n = ctrl.len();
    let mut k = degree;
    while k + 1 < n && knots[k + 1] <= u {
        k += 1;
    }
    let mut d: Vec<(Vector2<f64>, f64)> = (0..=degree)
        .map(|j| {
            let i = k + j - degree;
            let w = weights.get(i).copied().unwrap_or(1.0);
            (ctrl[i].coords * w, w)
        })
        .collect();
    for r in 1..=degree {
        for j in (r..=degree).rev() {
            let i = k + j - degree;
            let denom = knots[i + degree + 1 - r] - knots[i];
            let alpha = if denom.abs() < 1e-300 { 0.0 } else { (u - knots[i]) / denom };
            d[j] = (d[j - 1].0 * (1.0 - alpha) + d[j].0 * alpha, d[j - 1].1 * (1.0 - alpha) + d[j].1 * alpha);
        }
    }
    Point2::from(d[degree].0 / d[degree].1)
}

/// A C² cubic through fit points, chord-length parameter, with the given
/// end tangents (zero: natural end).
fn fit_cubic(pts: &[Point2<f64>], t_start: Vector2<f64>, t_end: Vector2<f64>) -> impl Fn(f64) -> Point2<f64> {
    let n = pts.len();
    let mut s = vec![0.0];
    for w in pts.windows(2) {
        s.push(s.last().unwrap() + (w[1] - w[0]).norm().max(1e-12));
    }
    // Second derivatives M by the tridiagonal system of the cubic spline.
    let solve = |vals: Vec<f64>, d0: Option<f64>, d1: Option<f64>| -> Vec<f64> {
        let h: Vec<f64> = s.windows(2).map(|w| w[1] - w[0]).collect();
        let (mut a, mut b, mut c, mut r) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        match d0 {
            Some(d) => {
                b[0] = 2.0 * h[0];
                c[0] = h[0];
                r[0] = 6.0 * ((vals[1] - vals[0]) / h[0] - d);
            }
            None => b[0] = 1.0,
        }
        for i in 1..n - 1 {
            a[i] = h[i - 1];
            b[i] = 2.0 * (h[i - 1] + h[i]);
            c[i] = h[i];
            r[i] = 6.0 * ((vals[i + 1] - vals[i]) / h[i] - (vals[i] - vals[i - 1]) / h[i - 1]);
        }
        match d1 {
            Some(d) => {
                a[n - 1] = h[n - 2];
                b[n - 1] = 2.0 * h[n - 2];
                r[n - 1] = 6.0 * (d - (vals[n - 1] - vals[n - 2]) / h[n - 2]);
            }
            None => b[n - 1] = 1.0,
        }
        for i in 1..n {
            let m = a[i] / b[i - 1];
            b[i] -= m * c[i - 1];
            r[i] -= m * r[i - 1];
        }
        let mut x = vec![0.0; n];
        x[n - 1] = r[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            x[i] = (r[i] - c[i] * x[i + 1]) / b[i];
        }
        x
    };
    let tangent = |t: Vector2<f64>| (t.norm() > 1e-12).then(|| t.normalize());
    let (ts, te) = (tangent(t_start), tangent(t_end));
    let mx = solve(pts.iter().map(|p| p.x).collect(), ts.map(|t| t.x), te.map(|t| t.x));
    let my = solve(pts.iter().map(|p| p.y).collect(), ts.map(|t| t.y), te.map(|t| t.y));
    let pts = pts.to_vec();
    move |u: f64| {
        let i = s.windows(2).position(|w| u <= w[1]).unwrap_or(n - 2);
        let h = s[i + 1] - s[i];
        let (a, b) = ((s[i + 1] - u) / h, (u - s[i]) / h);
        let f = |v0: f64, v1: f64, m0: f64, m1: f64| {
            a * v0 + b * v1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0
        };
        Point2::new(f(pts[i].x, pts[i + 1].x, mx[i], mx[i + 1]), f(pts[i].y, pts[i + 1].y, my[i], my[i + 1]))
    }
}

/// Collects the pieces of one drawing, exploding blocks.
struct Reader<'a> {
    blocks: HashMap<&'a str, &'a dxf::Block>,
    opts: &'a DxfOptions,
    file: String,
    report: DxfReport,
    pieces: Vec<Piece>,
    /// Entity kinds not read: count and the first one's description.
    unsupported: std::collections::BTreeMap<String, (usize, String)>,
}

fn entity_kind(e: &dxf::entities::EntityType) -> String {
    let name = format!("{e:?}");
    name.split(['(', ' ', '{']).next().unwrap_or("?").to_string()
}

fn is_annotation(kind: &str) -> bool {
    kind.contains("Text")
        || kind.contains("Dimension")
        || [
            "Leader",
            "MLeader",
            "Tolerance",
            "Attribute",
            "AttributeDefinition",
            "Hatch",
            "Solid",
            "Trace",
            "ModelPoint",
            "Image",
            "Wipeout",
            "Ray",
            "XLine",
            "Viewport",
            "Ole2Frame",
        ]
        .contains(&kind)
}

/// Layer names for a message: `"A", "B"`.
fn quoted<'s>(layers: impl IntoIterator<Item = &'s str>) -> String {
    layers.into_iter().map(|l| format!("{l:?}")).collect::<Vec<_>>().join(", ")
}

/// Whether a layer's name marks the bend lines of a flat pattern, as CAD
/// exports them (BEND, BENDLINES, BEND_UP, BEND-DOWN, IV_BEND, "Bend
/// lines", FOLD, ...): case and separators aside, it names a bend or a fold.
/// Bend lines cross the part and are not cut edges.
pub fn is_bend_line_layer(layer: &str) -> bool {
    let letters: String = layer.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_uppercase();
    letters.contains("BEND") || letters.contains("FOLD")
}

impl<'a> Reader<'a> {
    fn layer_wanted(&self, layer: &str) -> bool {
        (self.opts.layers.is_empty() || self.opts.layers.iter().any(|l| l == layer))
            && !self.opts.ignore_layers.iter().any(|l| l == layer)
    }

    fn arc(
        &mut self,
        t: &Affine,
        c: Point2<f64>,
        r: f64,
        a0: f64,
        sweep: f64,
        circle: bool,
        origin: &std::rc::Rc<str>,
    ) {
        let chord = crate::descriptor::CIRCLE_CHORD_ERROR_MM;
        match t.conformal_scale() {
            Some(s) => {
                let c2 = t.apply(c);
                let start = t.apply(Point2::new(c.x + r * a0.cos(), c.y + r * a0.sin())) - c2;
                let sweep2 = if t.mirrors() { -sweep } else { sweep };
                let mut pts = arc_samples(c2, r * s, start.y.atan2(start.x), sweep2, chord);
                if circle {
                    *pts.last_mut().unwrap() = pts[0];
                }
                self.pieces.push(Piece { pts, arc: Some((c2, r * s)), circle, origin: origin.clone(), layer: None });
            }
            None => {
                // An ellipse in the drawing: sampled finely in object space.
                let tol = CURVE_CHORD_ERROR_MM / t.m.norm().max(1e-12);
                let f = |u: f64| Point2::new(c.x + r * u.cos(), c.y + r * u.sin());
                let mut pts: Vec<Point2<f64>> =
                    sample_curve(&f, &[a0, a0 + sweep], tol).into_iter().map(|p| t.apply(p)).collect();
                if circle {
                    *pts.last_mut().unwrap() = pts[0];
                }
                self.pieces.push(Piece { pts, arc: None, circle: false, origin: origin.clone(), layer: None });
            }
        }
    }

    fn polyline(&mut self, t: &Affine, verts: &[(Point2<f64>, f64)], closed: bool, origin: &std::rc::Rc<str>) {
        let segs = if closed { verts.len() } else { verts.len().saturating_sub(1) };
        for k in 0..segs {
            let ((p, bulge), (q, _)) = (verts[k], verts[(k + 1) % verts.len()]);
            if (q - p).norm() < 1e-12 {
                continue;
            }
            if bulge.abs() < 1e-12 {
                self.pieces.push(Piece {
                    pts: vec![t.apply(p), t.apply(q)],
                    arc: None,
                    circle: false,
                    origin: origin.clone(),
                    layer: None,
                });
                continue;
            }
            // bulge = tan(sweep / 4), positive counter-clockwise.
            let sweep = 4.0 * bulge.atan();
            let chord = q - p;
            let r = chord.norm() / (2.0 * (sweep / 2.0).sin().abs());
            let normal = Vector2::new(-chord.y, chord.x).normalize();
            let c = p + chord / 2.0 + normal * r * (sweep / 2.0).cos() * sweep.signum();
            let a0 = (p.y - c.y).atan2(p.x - c.x);
            let before = self.pieces.len();
            self.arc(t, c, r, a0, sweep, false, origin);
            // Pin the ends to the vertices so neighbours chain exactly.
            let pts = &mut self.pieces[before].pts;
            pts[0] = t.apply(p);
            *pts.last_mut().unwrap() = t.apply(q);
        }
    }

    fn entities(
        &mut self,
        entities: &[&'a dxf::entities::Entity],
        t: &Affine,
        parent_layer: Option<&str>,
        path: &str,
        depth: usize,
    ) -> Result<(), String> {
        use dxf::entities::EntityType as T;
        for e in entities {
            if depth == 0 && e.common.is_in_paper_space {
                self.report.skipped_paper_space += 1;
                continue;
            }
            let own_layer = e.common.layer.as_str();
            let layer = match parent_layer {
                Some(pl) if own_layer == "0" => pl,
                _ => own_layer,
            };
            if !self.layer_wanted(layer) {
                self.report.skipped_by_layer += 1;
                continue;
            }
            // Layers chosen by name in `layers` are read whatever they are called.
            if self.opts.layers.is_empty() && is_bend_line_layer(layer) {
                let r = &mut self.report;
                r.skipped_bend_lines += 1;
                if !r.bend_line_layers.iter().any(|l| l == layer) {
                    r.bend_line_layers.push(layer.to_string());
                }
                if let dxf::entities::EntityType::Line(l) = &e.specific {
                    if r.bend_lines_mm.len() < 4 {
                        r.bend_lines_mm
                            .push([t.apply(Point2::new(l.p1.x, l.p1.y)), t.apply(Point2::new(l.p2.x, l.p2.y))]);
                    }
                }
                continue;
            }
            let kind = entity_kind(&e.specific);
            let what =
                format!("{}: {} {:X} on layer {layer:?}{path}", self.file, kind.to_uppercase(), e.common.handle.0);
            let origin: std::rc::Rc<str> = what.as_str().into();
            let mut counted = true;
            let first_new = self.pieces.len();
            match &e.specific {
                T::Line(l) => {
                    if (l.p1.z - l.p2.z).abs() > 1e-9 {
                        return Err(format!(
                            "{what} is not parallel to the XY plane (z {} to {}); flatten the drawing to 2-D",
                            l.p1.z, l.p2.z
                        ));
                    }
                    let (p, q) = (t.apply(Point2::new(l.p1.x, l.p1.y)), t.apply(Point2::new(l.p2.x, l.p2.y)));
                    if (q - p).norm() > 1e-12 {
                        self.pieces.push(Piece { pts: vec![p, q], arc: None, circle: false, origin, layer: None });
                    }
                }
                T::Arc(a) => {
                    let o = ocs(a.normal.z, a.normal.x, a.normal.y, &what)?;
                    let (a0, mut a1) = (a.start_angle.to_radians(), a.end_angle.to_radians());
                    while a1 <= a0 {
                        a1 += TAU;
                    }
                    let tt = t.then_after(&o);
                    self.arc(&tt, Point2::new(a.center.x, a.center.y), a.radius, a0, a1 - a0, false, &origin);
                }
                T::Circle(c) => {
                    let o = ocs(c.normal.z, c.normal.x, c.normal.y, &what)?;
                    if !(c.radius > 0.0) {
                        return Err(format!("{what} has radius {}; give it a positive radius", c.radius));
                    }
                    let tt = t.then_after(&o);
                    self.arc(&tt, Point2::new(c.center.x, c.center.y), c.radius, 0.0, TAU, true, &origin);
                }
                T::Ellipse(el) => {
                    // Centre and major axis are world coordinates; the minor
                    // axis is normal × major, scaled by the ratio.
                    let n = &el.normal;
                    if n.x.abs() > 1e-9 || n.y.abs() > 1e-9 || el.major_axis.z.abs() > 1e-9 {
                        return Err(format!("{what} is not in the XY plane; flatten the drawing to 2-D"));
                    }
                    let major = Vector2::new(el.major_axis.x, el.major_axis.y);
                    let minor = Vector2::new(-major.y, major.x) * n.z.signum() * el.minor_axis_ratio;
                    let c = Point2::new(el.center.x, el.center.y);
                    let (u0, mut u1) = (el.start_parameter, el.end_parameter);
                    while u1 <= u0 {
                        u1 += TAU;
                    }
                    let full = (u1 - u0 - TAU).abs() < 1e-9;
                    let tol = CURVE_CHORD_ERROR_MM / t.m.norm().max(1e-12);
                    let f = |u: f64| c + major * u.cos() + minor * u.sin();
                    let mut pts: Vec<Point2<f64>> =
                        sample_curve(&f, &[u0, u1], tol).into_iter().map(|p| t.apply(p)).collect();
                    if full {
                        *pts.last_mut().unwrap() = pts[0];
                    }
                    self.pieces.push(Piece { pts, arc: None, circle: false, origin, layer: None });
                }
                T::LwPolyline(lw) => {
                    let o = ocs(lw.extrusion_direction.z, lw.extrusion_direction.x, lw.extrusion_direction.y, &what)?;
                    let verts: Vec<(Point2<f64>, f64)> =
                        lw.vertices.iter().map(|v| (Point2::new(v.x, v.y), v.bulge)).collect();
                    self.polyline(&t.then_after(&o), &verts, lw.flags & 1 != 0, &origin);
                }
                T::Polyline(pl) => {
                    if pl.flags & (16 | 64) != 0 {
                        return Err(format!("{what} is a polygon or polyface mesh, not an outline; export the flat pattern as 2-D curves"));
                    }
                    let three_d = pl.flags & 8 != 0;
                    let o =
                        if three_d { Affine::scale(1.0) } else { ocs(pl.normal.z, pl.normal.x, pl.normal.y, &what)? };
                    let verts: Vec<&dxf::entities::Vertex> = pl.vertices().filter(|v| v.flags & 16 == 0).collect();
                    if three_d {
                        if let Some(v) = verts.iter().find(|v| (v.location.z - verts[0].location.z).abs() > 1e-9) {
                            return Err(format!(
                                "{what} leaves the XY plane at ({}, {}, {}); flatten the drawing to 2-D",
                                v.location.x, v.location.y, v.location.z
                            ));
                        }
                    }
                    let verts: Vec<(Point2<f64>, f64)> = verts
                        .iter()
                        .map(|v| (Point2::new(v.location.x, v.location.y), if three_d { 0.0 } else { v.bulge }))
                        .collect();
                    self.polyline(&t.then_after(&o), &verts, pl.flags & 1 != 0, &origin);
                }
                T::Spline(sp) => {
                    if sp.normal.x.abs() > 1e-9 || sp.normal.y.abs() > 1e-9 {
                        return Err(format!("{what} is not in the XY plane; flatten the drawing to 2-D"));
                    }
                    if let Some(p) = sp.control_points.iter().chain(&sp.fit_points).find(|p| p.z.abs() > 1e-9) {
                        return Err(format!(
                            "{what} has a point off the XY plane ({}, {}, {}); flatten the drawing to 2-D",
                            p.x, p.y, p.z
                        ));
                    }
                    let tol = CURVE_CHORD_ERROR_MM / t.m.norm().max(1e-12);
                    let pts: Vec<Point2<f64>> = if !sp.control_points.is_empty() {
                        let p = sp.degree_of_curve.max(1) as usize;
                        let ctrl: Vec<Point2<f64>> = sp.control_points.iter().map(|q| Point2::new(q.x, q.y)).collect();
                        let knots = &sp.knot_values;
                        if knots.len() != ctrl.len() + p + 1 {
                            return Err(format!("{what}: {} knots for {} control points of degree {p} (expected {}); the file is damaged, re-export the spline", knots.len(), ctrl.len(), ctrl.len() + p + 1));
                        }
                        if !sp.weight_values.is_empty() && sp.weight_values.len() != ctrl.len() {
                            return Err(format!(
                                "{what}: {} weights for {} control points; re-export the spline",
                                sp.weight_values.len(),
                                ctrl.len()
                            ));
                        }
                        let (lo, hi) = (knots[p], knots[ctrl.len()]);
                        let mut breaks: Vec<f64> = knots[p..=ctrl.len()].to_vec();
                        breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
                        if breaks.len() < 2 || !(hi > lo) {
                            return Err(format!("{what}: its knot vector spans no interval; re-export the spline"));
                        }
                        let f = |u: f64| nurbs_point(p, knots, &ctrl, &sp.weight_values, u.clamp(lo, hi));
                        sample_curve(&f, &breaks, tol)
                    } else if sp.fit_points.len() >= 2 {
                        let fit: Vec<Point2<f64>> = sp.fit_points.iter().map(|q| Point2::new(q.x, q.y)).collect();
                        let ts = Vector2::new(sp.start_tangent.x, sp.start_tangent.y);
                        let te = Vector2::new(sp.end_tangent.x, sp.end_tangent.y);
                        let f = fit_cubic(&fit, ts, te);
                        let mut s = vec![0.0];
                        for w in fit.windows(2) {
                            s.push(s.last().unwrap() + (w[1] - w[0]).norm().max(1e-12));
                        }
                        sample_curve(&f, &s, tol)
                    } else {
                        return Err(format!(
                            "{what} has neither control points nor two fit points; re-export the spline"
                        ));
                    };
                    let mut pts: Vec<Point2<f64>> = pts.into_iter().map(|q| t.apply(q)).collect();
                    if sp.flags & 1 != 0 && (pts[0] - *pts.last().unwrap()).norm() > self.opts.chain_tolerance_mm {
                        pts.push(pts[0]);
                    }
                    self.pieces.push(Piece { pts, arc: None, circle: false, origin, layer: None });
                }
                T::Insert(ins) => {
                    counted = false;
                    if depth >= MAX_BLOCK_DEPTH {
                        return Err(format!(
                            "{what}: blocks nested deeper than {MAX_BLOCK_DEPTH} (a block that inserts itself?)"
                        ));
                    }
                    let block = *self.blocks.get(ins.name.as_str()).ok_or_else(|| {
                        format!("{what} inserts block {:?}, which the file does not define", ins.name)
                    })?;
                    let o =
                        ocs(ins.extrusion_direction.z, ins.extrusion_direction.x, ins.extrusion_direction.y, &what)?;
                    let (sx, sy) = (ins.x_scale_factor, ins.y_scale_factor);
                    if sx == 0.0 || sy == 0.0 {
                        return Err(format!("{what} has scale ({sx}, {sy}); a zero scale flattens the block"));
                    }
                    let rot = ins.rotation.to_radians();
                    let rotm = Matrix2::new(rot.cos(), -rot.sin(), rot.sin(), rot.cos());
                    let base = Vector2::new(block.base_point.x, block.base_point.y);
                    let sub_path = format!(" in block {:?} (INSERT {:X}){path}", ins.name, e.common.handle.0);
                    for col in 0..ins.column_count.max(1) {
                        for row in 0..ins.row_count.max(1) {
                            let cell = Vector2::new(col as f64 * ins.column_spacing, row as f64 * ins.row_spacing);
                            let local = Affine {
                                m: rotm * Matrix2::new(sx, 0.0, 0.0, sy),
                                t: Vector2::new(ins.location.x, ins.location.y)
                                    + rotm * (cell - Matrix2::new(sx, 0.0, 0.0, sy) * base),
                            };
                            let tt = t.then_after(&o).then_after(&local);
                            let inner: Vec<&'a dxf::entities::Entity> = block.entities.iter().collect();
                            self.entities(&inner, &tt, Some(layer), &sub_path, depth + 1)?;
                        }
                    }
                }
                other => {
                    counted = false;
                    let name = entity_kind(other);
                    if is_annotation(&name) || name == "Point" {
                        self.report.skipped_annotation += 1;
                    } else {
                        self.unsupported.entry(name.to_uppercase()).or_insert((0, what.clone())).0 += 1;
                    }
                }
            }
            if counted {
                self.report.entities_read += 1;
                let layer: std::rc::Rc<str> = layer.into();
                for p in &mut self.pieces[first_new..] {
                    p.layer = Some(layer.clone());
                }
            }
        }
        Ok(())
    }
}

/// Imports the closed loops of a DXF file (mm).
///
/// # Errors
/// A message naming the file, the entity (handle, layer, block) or the
/// coordinates in mm, and the setting to change: unreadable or truncated
/// file (with the line), unsupported units or entities, curves off the XY
/// plane, open contours with the gap, three or more ends at one point.
pub fn import_dxf(path: &Path, opts: &DxfOptions) -> Result<(Vec<ImportedLoop>, DxfReport), String> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    let text = String::from_utf8_lossy(&bytes);
    // The dxf crate accepts a file cut short; a complete ASCII DXF ends with EOF.
    let is_binary = bytes.starts_with(b"AutoCAD Binary DXF");
    if !is_binary {
        let lines = text.lines().count();
        if text.lines().rev().find(|l| !l.trim().is_empty()).map(str::trim) != Some("EOF") {
            return Err(format!(
                "{file}: truncated: the file ends at line {lines} without the EOF marker; save or copy it again"
            ));
        }
    }
    let drawing = dxf::Drawing::load(&mut std::io::Cursor::new(&bytes))
        .map_err(|e| format!("{file}: not a readable DXF file: {e} (line numbers count DXF lines)"))?;
    let mut report = DxfReport::default();
    use dxf::enums::Units;
    let (scale, unitless) = match drawing.header.default_drawing_units {
        Units::Millimeters => (1.0, false),
        Units::Centimeters => (10.0, false),
        Units::Meters => (1000.0, false),
        Units::Inches => (25.4, false),
        Units::Feet => (304.8, false),
        Units::Unitless => (
            units_scale(&opts.fallback_units).ok_or_else(|| {
                format!(
                    "{file}: units = {:?} is not one of mm, cm, m, inch, foot; fix units in the descriptor",
                    opts.fallback_units
                )
            })?,
            true,
        ),
        other => return Err(format!("{file}: $INSUNITS = {other:?} is not supported; save the drawing in mm or inch")),
    };
    let mut reader = Reader {
        blocks: drawing.blocks().map(|b| (b.name.as_str(), b)).collect(),
        opts,
        file: file.clone(),
        report,
        pieces: Vec::new(),
        unsupported: Default::default(),
    };
    let top: Vec<&dxf::entities::Entity> = drawing.entities().collect();
    reader.entities(&top, &Affine::scale(scale), None, "", 0)?;
    let Reader { mut pieces, report: r, unsupported, .. } = reader;
    report = r;
    if !unsupported.is_empty() {
        let list: Vec<String> = unsupported.iter().map(|(k, (n, first))| format!("{n} {k} (first: {first})")).collect();
        return Err(format!(
            "{file}: {} entities this importer does not read: {}; the readable kinds are LINE, ARC, CIRCLE, ELLIPSE, LWPOLYLINE, POLYLINE, SPLINE and INSERT: explode or convert them, or move them to a layer in ignore_layers",
            unsupported.values().map(|v| v.0).sum::<usize>(),
            list.join(", ")
        ));
    }
    if unitless {
        let (lo, hi) = rfa_shared::part::bounds_mm(pieces.iter().flat_map(|p| p.pts.iter().copied()));
        report.warnings.push(format!(
            "{file}: $INSUNITS missing or unitless; assumed units = {:?} from the descriptor, which makes the drawing {:.3} x {:.3} mm",
            opts.fallback_units,
            hi.x - lo.x,
            hi.y - lo.y
        ));
    }
    if report.skipped_bend_lines > 0 {
        let lines: Vec<String> = report
            .bend_lines_mm
            .iter()
            .map(|[a, b]| format!("({:.3}, {:.3})-({:.3}, {:.3}) mm", a.x, a.y, b.x, b.y))
            .collect();
        report.warnings.push(format!(
            "{file}: skipped {} bend line(s) on layer(s) {} ({}{}): bend lines cross a flat pattern and are not cut edges; to fold the part along them give [[bends]] with their line_mm in the descriptor; to read them as geometry list the layers in layers",
            report.skipped_bend_lines,
            quoted(report.bend_line_layers.iter().map(String::as_str)),
            lines.join(", "),
            if report.skipped_bend_lines > lines.len() { ", ..." } else { "" }
        ));
    }
    let tol = opts.chain_tolerance_mm;
    remove_duplicates(&mut pieces, tol, &mut report);
    let loops = chain(pieces, tol)?;
    if loops.is_empty() && report.skipped_bend_lines > 0 {
        return Err(format!(
            "{file}: no closed contour: the only geometry is on layers {} that were taken for bend lines by their names and skipped; list the part's layers in layers",
            quoted(report.bend_line_layers.iter().map(String::as_str))
        ));
    }
    Ok((loops, report))
}

/// Removes edges drawn twice and merges overlapping collinear lines.
fn remove_duplicates(pieces: &mut Vec<Piece>, tol: f64, report: &mut DxfReport) {
    let q = |v: f64| (v / tol.max(1e-9)).round() as i64;
    // Arcs and curves: the same end points (either way), centre and radius.
    let mut seen: HashMap<(i64, i64, i64, i64, i64, i64, i64, usize), usize> = HashMap::new();
    let mut keep = vec![true; pieces.len()];
    for (i, p) in pieces.iter().enumerate() {
        if p.pts.len() == 2 && p.arc.is_none() {
            continue;
        }
        let (a, b) = (p.pts[0], *p.pts.last().unwrap());
        let (a, b) = if (a.x, a.y) <= (b.x, b.y) { (a, b) } else { (b, a) };
        let (c, r) = p.arc.unwrap_or((Point2::origin(), 0.0));
        // The middle of the curve tells the two arcs between the same ends apart.
        let mid = Point2::from((p.pts[(p.pts.len() - 1) / 2].coords + p.pts[p.pts.len() / 2].coords) / 2.0);
        let mid = if r > 0.0 { c + (mid - c).normalize() * r } else { mid };
        let key =
            (q(a.x), q(a.y), q(b.x), q(b.y), q(mid.x), q(mid.y), q(r), if p.arc.is_some() { 0 } else { p.pts.len() });
        if let Some(&first) = seen.get(&key) {
            keep[i] = false;
            report.duplicates_removed += 1;
            report.warnings.push(format!(
                "duplicate edge removed: {} repeats {} from ({:.4}, {:.4}) to ({:.4}, {:.4}) mm",
                p.origin, pieces[first].origin, a.x, a.y, b.x, b.y
            ));
        } else {
            seen.insert(key, i);
        }
    }
    // Lines: bucket by direction and offset, merge overlapping intervals.
    let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in pieces.iter().enumerate() {
        if p.pts.len() == 2 && p.arc.is_none() {
            let d = p.pts[1] - p.pts[0];
            let mut ang = d.y.atan2(d.x);
            if ang < 0.0 {
                ang += std::f64::consts::PI;
            }
            if ang >= std::f64::consts::PI - 1e-12 {
                ang = 0.0;
            }
            let n = Vector2::new(-ang.sin(), ang.cos());
            buckets.entry(((ang * 1e7).round() as i64, q(n.dot(&p.pts[0].coords)))).or_default().push(i);
        }
    }
    let mut added = Vec::new();
    for ((_, _), idx) in buckets {
        if idx.len() < 2 {
            continue;
        }
        let d = (pieces[idx[0]].pts[1] - pieces[idx[0]].pts[0]).normalize();
        let d = if d.x < -1e-12 || (d.x.abs() <= 1e-12 && d.y < 0.0) { -d } else { d };
        let mut iv: Vec<(f64, f64, usize)> = idx
            .iter()
            .map(|&i| {
                let (s0, s1) = (d.dot(&pieces[i].pts[0].coords), d.dot(&pieces[i].pts[1].coords));
                (s0.min(s1), s0.max(s1), i)
            })
            .collect();
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut k = 0;
        while k < iv.len() {
            let (mut lo, mut hi, first) = iv[k];
            let mut group = vec![first];
            while k + 1 < iv.len() && iv[k + 1].0 < hi - tol {
                k += 1;
                hi = hi.max(iv[k].1);
                lo = lo.min(iv[k].0);
                group.push(iv[k].2);
            }
            k += 1;
            if group.len() > 1 {
                let p0 = pieces[first].pts[0];
                let off = p0.coords - d * d.dot(&p0.coords);
                let (a, b) = (Point2::from(off + d * lo), Point2::from(off + d * hi));
                let exact_dup = group.iter().all(|&g| {
                    let (s0, s1) = (d.dot(&pieces[g].pts[0].coords), d.dot(&pieces[g].pts[1].coords));
                    (s0.min(s1) - lo).abs() <= tol && (s0.max(s1) - hi).abs() <= tol
                });
                if exact_dup {
                    report.duplicates_removed += group.len() - 1;
                    for &g in &group[1..] {
                        keep[g] = false;
                    }
                } else {
                    report.overlaps_merged += group.len() - 1;
                    for &g in &group {
                        keep[g] = false;
                    }
                    // Keep the merged line's ends exactly where a drawn end was.
                    let end_at = |s: f64| {
                        group
                            .iter()
                            .flat_map(|&g| pieces[g].pts.iter().copied())
                            .min_by(|x, y| (d.dot(&x.coords) - s).abs().total_cmp(&(d.dot(&y.coords) - s).abs()))
                            .unwrap()
                    };
                    added.push(Piece {
                        pts: vec![end_at(lo), end_at(hi)],
                        arc: None,
                        circle: false,
                        origin: pieces[first].origin.clone(),
                        layer: pieces[first].layer.clone(),
                    });
                }
                report.warnings.push(format!(
                    "{} overlapping lines from ({:.4}, {:.4}) to ({:.4}, {:.4}) mm {} ({} and others)",
                    group.len(),
                    a.x,
                    a.y,
                    b.x,
                    b.y,
                    if exact_dup { "were duplicates; one kept" } else { "merged into one" },
                    pieces[first].origin
                ));
            }
        }
    }
    let mut i = 0;
    pieces.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    pieces.extend(added);
}

/// Chains pieces into closed loops (see the module doc).
fn chain(pieces: Vec<Piece>, tol: f64) -> Result<Vec<ImportedLoop>, String> {
    // An entity that breaks the chain is often not a cut edge at all (a
    // bend, etch or centre line): say which ignore_layers entry leaves it out.
    let hint = |layers: &[&str]| -> String {
        if layers.is_empty() {
            return String::new();
        }
        let list = quoted(layers.iter().copied());
        format!("; if layer {list} holds no cut edges (bend, etch or centre lines), add ignore_layers = [{list}] to the descriptor")
    };
    // A line across the part ends on the middle of another edge.
    let touches_an_edge = |p: &Point2<f64>, not: usize| -> Option<usize> {
        pieces.iter().enumerate().position(|(i, q)| {
            i != not
                && q.pts.windows(2).any(|w| {
                    let (a, b) = (w[0], w[1]);
                    rfa_shared::part::point_segment_distance(p, &a, &b) <= tol
                        && (p - a).norm() > tol
                        && (p - b).norm() > tol
                })
        })
    };
    let cell = tol.max(1e-9) * 2.0;
    let key = |p: &Point2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<(usize, bool)>> = HashMap::new();
    for (i, p) in pieces.iter().enumerate() {
        grid.entry(key(&p.pts[0])).or_default().push((i, false));
        grid.entry(key(p.pts.last().unwrap())).or_default().push((i, true));
    }
    let mut used = vec![false; pieces.len()];
    let near = |p: &Point2<f64>, used: &[bool]| -> Vec<(usize, bool)> {
        let (kx, ky) = key(p);
        let mut out = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &(i, at_end) in grid.get(&(kx + dx, ky + dy)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    let q = if at_end { *pieces[i].pts.last().unwrap() } else { pieces[i].pts[0] };
                    if !used[i] && (q - p).norm() <= tol {
                        out.push((i, at_end));
                    }
                }
            }
        }
        out
    };
    let mut loops = Vec::new();
    for seed in 0..pieces.len() {
        if used[seed] {
            continue;
        }
        used[seed] = true;
        let mut pts = pieces[seed].pts.clone();
        let mut arcs = Vec::new();
        let mut origins = vec![pieces[seed].origin.clone()];
        let mut layers: Vec<String> = pieces[seed].layer.iter().map(|l| l.to_string()).collect();
        let mut last = seed;
        if let Some((c, r)) = pieces[seed].arc {
            arcs.push(LoopArc { first_vertex: 0, edge_count: pts.len() - 1, centre_mm: c, radius_mm: r });
        }
        loop {
            let (start, end) = (pts[0], *pts.last().unwrap());
            let others = near(&end, &used);
            let closes = pts.len() > 2 && (end - start).norm() <= tol;
            match (closes, others.as_slice()) {
                (true, []) => {
                    pts.pop();
                    let n = pts.len();
                    for a in &mut arcs {
                        a.first_vertex %= n;
                    }
                    // Chained ends are shared with the neighbouring piece,
                    // whose end may lie up to the chain tolerance away (CAD
                    // files round their coordinates): put an arc's vertices
                    // back on its circle, so that it stays exact.
                    for a in &arcs {
                        for k in 0..=a.edge_count {
                            let v = &mut pts[(a.first_vertex + k) % n];
                            let w = *v - a.centre_mm;
                            let off = (w.norm() - a.radius_mm).abs();
                            if off > 0.0 && off <= tol && w.norm() > 0.0 {
                                *v = a.centre_mm + w * (a.radius_mm / w.norm());
                            }
                        }
                    }
                    let origin = if origins.len() <= 3 {
                        origins.iter().map(|o| o.to_string()).collect::<Vec<_>>().join(", ")
                    } else {
                        format!("{}, {} and {} more", origins[0], origins[1], origins.len() - 2)
                    };
                    loops.push(ImportedLoop {
                        vertices_mm: pts,
                        arcs,
                        from_circle: origins.len() == 1 && pieces[seed].circle,
                        origin,
                        layers: std::mem::take(&mut layers),
                    });
                    break;
                }
                (false, []) => {
                    let nearest = pieces
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| !used[*i])
                        .flat_map(|(_, p)| [p.pts[0], *p.pts.last().unwrap()])
                        .chain([start])
                        .map(|q| (q - end).norm())
                        .filter(|d| *d > tol)
                        .fold(f64::INFINITY, f64::min);
                    return Err(format!(
                        "open contour: the end of {} at ({:.4}, {:.4}) mm meets no other end (the nearest end is {:.4} mm away, chain_tolerance_mm = {tol}); close the drawing there, or raise chain_tolerance_mm above the gap{}",
                        origins.last().unwrap(),
                        end.x,
                        end.y,
                        nearest,
                        match (touches_an_edge(&end, last), pieces[last].layer.as_deref()) {
                            (Some(j), Some(layer)) if pieces[j].layer.as_deref() != Some(layer) => format!(
                                "; it ends on the middle of {}, as a line across the part does{}",
                                pieces[j].origin,
                                hint(&[layer])
                            ),
                            _ => String::new(),
                        }
                    ));
                }
                (false, [(i, reversed)]) => {
                    let (i, reversed) = (*i, *reversed);
                    used[i] = true;
                    last = i;
                    let mut next = pieces[i].pts.clone();
                    if reversed {
                        next.reverse();
                    }
                    if let Some((c, r)) = pieces[i].arc {
                        arcs.push(LoopArc {
                            first_vertex: pts.len() - 1,
                            edge_count: next.len() - 1,
                            centre_mm: c,
                            radius_mm: r,
                        });
                    }
                    pts.extend(next.into_iter().skip(1));
                    origins.push(pieces[i].origin.clone());
                    if let Some(l) = &pieces[i].layer {
                        if !layers.iter().any(|x| x.as_str() == &**l) {
                            layers.push(l.to_string());
                        }
                    }
                }
                _ => {
                    let names: Vec<String> = others.iter().map(|(i, _)| pieces[*i].origin.to_string()).collect();
                    // The one layer with a single end here, beside a layer
                    // with two (the contour it would branch off), is suspect.
                    let mut count: Vec<(&str, usize)> = Vec::new();
                    for i in others.iter().map(|(i, _)| *i).chain([last]) {
                        if let Some(l) = pieces[i].layer.as_deref() {
                            match count.iter_mut().find(|c| c.0 == l) {
                                Some(c) => c.1 += 1,
                                None => count.push((l, 1)),
                            }
                        }
                    }
                    let single: Vec<&str> = count.iter().filter(|c| c.1 == 1).map(|c| c.0).collect();
                    let layers: Vec<&str> =
                        if single.len() == 1 && count.iter().any(|c| c.1 >= 2) { single } else { Vec::new() };
                    return Err(format!(
                        "three or more ends meet at ({:.4}, {:.4}) mm ({} and {}); the outline is ambiguous: remove the extra or crossing entity{}",
                        end.x,
                        end.y,
                        origins.last().unwrap(),
                        names.join(", "),
                        hint(&layers)
                    ));
                }
            }
        }
    }
    Ok(loops)
}

/// Turns imported loops into part loops by containment: the one loop that
/// no other contains is the outline, loops directly inside it are holes.
/// The outline is graspable (for outside-in grasps), and holes unless they
/// came from a CIRCLE and `round_holes_graspable` is off.
///
/// # Errors
/// No loop; two or more outlines (with their boxes in mm); a loop inside a
/// hole (an island).
pub fn classify_loops(
    raw: Vec<ImportedLoop>,
    round_holes_graspable: bool,
) -> Result<Vec<rfa_shared::part::PartLoop>, String> {
    use rfa_shared::part::{point_in_loop, LoopKind, PartLoop};
    if raw.is_empty() {
        return Err("no closed contour on the geometry layers; check layers / ignore_layers in the descriptor".into());
    }
    let loops: Vec<PartLoop> = raw
        .iter()
        .map(|l| {
            let mut p = PartLoop::new(LoopKind::Hole, true, l.vertices_mm.clone());
            p.arcs = l.arcs.clone();
            p
        })
        .collect();
    let boxes: Vec<(Point2<f64>, Point2<f64>)> =
        loops.iter().map(|l| rfa_shared::part::bounds_mm(l.vertices_mm.iter().copied())).collect();
    let areas: Vec<f64> = loops.iter().map(|l| l.signed_area_mm2().abs()).collect();
    let depth: Vec<usize> = (0..loops.len())
        .map(|i| {
            let v = loops[i].vertices_mm[0];
            (0..loops.len())
                .filter(|&j| {
                    let (lo, hi) = boxes[j];
                    j != i
                        && areas[j] > areas[i]
                        && (lo.x..=hi.x).contains(&v.x)
                        && (lo.y..=hi.y).contains(&v.y)
                        && point_in_loop(&v, &loops[j])
                })
                .count()
        })
        .collect();
    let outers: Vec<usize> = (0..loops.len()).filter(|&i| depth[i] == 0).collect();
    if outers.len() > 1 {
        let boxes: Vec<String> = outers
            .iter()
            .map(|&i| {
                let (lo, hi) = rfa_shared::part::bounds_mm(loops[i].vertices_mm.iter().copied());
                format!("[{:.3}, {:.3}] to [{:.3}, {:.3}] mm ({})", lo.x, lo.y, hi.x, hi.y, raw[i].origin)
            })
            .collect();
        return Err(format!(
            "{} outer contours, a part has one: {}; put the other parts on a layer in ignore_layers, or in their own file",
            outers.len(),
            boxes.join("; ")
        ));
    }
    if let Some(i) = (0..loops.len()).find(|&i| depth[i] > 1) {
        let v = loops[i].vertices_mm[0];
        return Err(format!(
            "an island: the contour through ({:.4}, {:.4}) mm ({}) lies inside a hole; islands are separate parts, remove it or ignore its layer",
            v.x, v.y, raw[i].origin
        ));
    }
    Ok(loops
        .into_iter()
        .enumerate()
        .map(|(i, mut l)| {
            if depth[i] == 0 {
                l.kind = LoopKind::Outer;
            }
            // The outline is graspable (outside-in); holes unless round and kept free.
            l.graspable = l.kind == LoopKind::Outer || round_holes_graspable || !raw[i].from_circle;
            l
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dxf::entities::*;
    use dxf::{LwPolylineVertex, Point};

    fn line(x1: f64, y1: f64, x2: f64, y2: f64) -> Entity {
        Entity::new(EntityType::Line(Line::new(Point::new(x1, y1, 0.0), Point::new(x2, y2, 0.0))))
    }

    fn save(name: &str, entities: Vec<Entity>, units: dxf::enums::Units) -> std::path::PathBuf {
        let mut d = dxf::Drawing::new();
        d.header.version = dxf::enums::AcadVersion::R2004;
        d.header.default_drawing_units = units;
        for e in entities {
            d.add_entity(e);
        }
        let p = std::env::temp_dir().join(format!("rfa-dxf-{}-{name}.dxf", std::process::id()));
        d.save_file(&p).unwrap();
        p
    }

    #[test]
    fn loose_lines_chain_in_any_order_and_inches_scale() {
        // A 4 x 2 inch rectangle drawn as shuffled, reversed lines, and a hole.
        let p = save(
            "rect",
            vec![
                line(4.0, 0.0, 4.0, 2.0),
                line(0.0, 0.0, 4.0, 0.0),
                line(0.0, 2.0, 0.0, 0.0),
                line(0.0, 2.0, 4.0, 2.0),
                Entity::new(EntityType::Circle(Circle::new(Point::new(1.0, 1.0, 0.0), 0.25))),
            ],
            dxf::enums::Units::Inches,
        );
        let (loops, report) = import_dxf(&p, &DxfOptions::default()).unwrap();
        assert_eq!(loops.len(), 2);
        let _ = report;
        assert_eq!(loops.iter().map(|l| l.from_circle).collect::<Vec<_>>(), vec![false, true]);
        let xs: Vec<f64> = loops[0].vertices_mm.iter().map(|v| v.x).collect();
        assert!((xs.iter().cloned().fold(f64::MIN, f64::max) - 101.6).abs() < 1e-9);
    }

    #[test]
    fn an_open_contour_is_an_error_with_coordinates() {
        let p = save(
            "open",
            vec![line(0.0, 0.0, 10.0, 0.0), line(10.0, 0.0, 10.0, 10.0), line(10.0, 10.0, 0.0, 10.5)],
            dxf::enums::Units::Millimeters,
        );
        let e = import_dxf(&p, &DxfOptions::default()).unwrap_err();
        assert!(e.contains("open contour") && e.contains("mm"), "{e}");
    }

    #[test]
    fn arc_ends_rounded_off_their_circle_stay_exact_arcs() {
        // A CAD export's rounding: the lines meet the corner arc 1e-5 mm off
        // its circle, far inside the chain tolerance.
        let arc = Entity::new(EntityType::Arc(Arc::new(Point::new(35.0, 25.0, 0.0), 5.0, 0.0, 90.0)));
        let p = save(
            "rounded",
            vec![
                line(0.0, 0.0, 40.0, 0.0),
                line(40.0, 0.0, 40.0, 25.0 - 1e-5),
                arc,
                line(35.0 + 1e-5, 30.0, 0.0, 30.0),
                line(0.0, 30.0, 0.0, 0.0),
            ],
            dxf::enums::Units::Millimeters,
        );
        let (loops, _) = import_dxf(&p, &DxfOptions::default()).unwrap();
        assert_eq!(loops[0].arcs.len(), 1, "the arc stays exact");
        let mut outline =
            rfa_shared::part::PartLoop::new(rfa_shared::part::LoopKind::Outer, false, loops[0].vertices_mm.clone());
        outline.arcs = loops[0].arcs.clone();
        rfa_shared::part::PartModel::from_loops("rounded", 1.0, vec![outline]).expect("a valid part");
    }

    #[test]
    fn a_bulged_polyline_is_an_exact_arc() {
        // A closed LWPOLYLINE: a 20 mm slot with semicircular ends (bulge 1).
        let mut lw = LwPolyline::default();
        lw.flags = 1;
        for (x, y, b) in [(0.0, 0.0, 0.0), (20.0, 0.0, 1.0), (20.0, 10.0, 0.0), (0.0, 10.0, 1.0)] {
            lw.vertices.push(LwPolylineVertex { x, y, bulge: b, ..Default::default() });
        }
        let p = save("slot", vec![Entity::new(EntityType::LwPolyline(lw))], dxf::enums::Units::Millimeters);
        let (loops, _) = import_dxf(&p, &DxfOptions::default()).unwrap();
        let max_x = loops[0].vertices_mm.iter().map(|v| v.x).fold(f64::MIN, f64::max);
        assert!((max_x - 25.0).abs() < 0.01, "{max_x}");
    }
}

/// Writes the shipped sample `cell-config/parts/cover.dxf` (run with
/// `cargo test --release --workspace -- --ignored write_sample_cover_dxf`):
/// an outline as one LWPOLYLINE with rounded corners, a cut-out drawn as
/// loose LINEs and ARCs (1 mm laser fillets), rivet holes as CIRCLEs and a
/// TEXT label, in mm.
#[cfg(test)]
#[test]
#[ignore]
fn write_sample_cover_dxf() {
    use dxf::entities::*;
    use dxf::{LwPolylineVertex, Point};
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2004;
    d.header.default_drawing_units = dxf::enums::Units::Millimeters;
    // Outline 180 x 120 with 5 mm corner radii: bulge tan(90°/4).
    let b = (std::f64::consts::FRAC_PI_2 / 4.0).tan();
    let mut lw = LwPolyline::default();
    lw.flags = 1;
    for (x, y, bulge) in [
        (5.0, 0.0, 0.0),
        (175.0, 0.0, b),
        (180.0, 5.0, 0.0),
        (180.0, 115.0, b),
        (175.0, 120.0, 0.0),
        (5.0, 120.0, b),
        (0.0, 115.0, 0.0),
        (0.0, 5.0, b),
    ] {
        lw.vertices.push(LwPolylineVertex { x, y, bulge, ..Default::default() });
    }
    let mut outline = Entity::new(EntityType::LwPolyline(lw));
    outline.common.layer = "OUTLINE".into();
    d.add_entity(outline);
    // Trapezoid cut-out (40,30) (140,30) (125,90) (55,90) with 1 mm fillets:
    // lines between tangent points, arcs at the corners.
    let corners = [(40.0f64, 30.0f64), (140.0, 30.0), (125.0, 90.0), (55.0, 90.0)];
    let r = 1.0;
    let n = corners.len();
    let mut tangents = Vec::new();
    for i in 0..n {
        let p = nalgebra::Vector2::new(corners[i].0, corners[i].1);
        let a = nalgebra::Vector2::new(corners[(i + n - 1) % n].0, corners[(i + n - 1) % n].1);
        let c = nalgebra::Vector2::new(corners[(i + 1) % n].0, corners[(i + 1) % n].1);
        let (u, w) = ((a - p).normalize(), (c - p).normalize());
        let half = u.angle(&w) / 2.0;
        let dist = r / half.tan();
        let centre = p + (u + w).normalize() * (r / half.sin());
        tangents.push((p + u * dist, p + w * dist, centre));
    }
    for i in 0..n {
        let (_, leave, _) = tangents[i];
        let (arrive, _, _) = tangents[(i + 1) % n];
        let mut l = Entity::new(EntityType::Line(Line::new(
            Point::new(leave.x, leave.y, 0.0),
            Point::new(arrive.x, arrive.y, 0.0),
        )));
        l.common.layer = "CUTOUT".into();
        d.add_entity(l);
        let (t_in, t_out, c) = tangents[i];
        let (a0, a1) = ((t_in - c).y.atan2((t_in - c).x).to_degrees(), (t_out - c).y.atan2((t_out - c).x).to_degrees());
        // CCW from the earlier to the later tangent point around the fillet.
        let (s, e) = if ((a1 - a0 + 360.0) % 360.0) < 180.0 { (a0, a1) } else { (a1, a0) };
        let mut arc = Entity::new(EntityType::Arc(Arc::new(Point::new(c.x, c.y, 0.0), r, s, e)));
        arc.common.layer = "CUTOUT".into();
        d.add_entity(arc);
    }
    for (x, y) in [(12.0, 12.0), (168.0, 12.0), (168.0, 108.0), (12.0, 108.0)] {
        let mut c = Entity::new(EntityType::Circle(Circle::new(Point::new(x, y, 0.0), 3.0)));
        c.common.layer = "HOLES".into();
        d.add_entity(c);
    }
    let mut t = Text::default();
    t.value = "COVER 1.2 DC04".into();
    t.location = Point::new(60.0, 10.0, 0.0);
    t.text_height = 3.0;
    d.add_entity(Entity::new(EntityType::Text(t)));
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config/parts/cover.dxf");
    d.save_file(&out).unwrap();
}
