//! Reading a drawing's entities into pieces: lines, arcs, circles,
//! ellipses, polylines with bulges, splines, and blocks exploded with their
//! transforms.

use super::curves::*;
use super::*;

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
        let chord = crate::loops::CIRCLE_CHORD_ERROR_MM;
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

    pub(super) fn entities(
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
