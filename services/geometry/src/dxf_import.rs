//! DXF flat patterns into part loops (mm).
//!
//! Supported: LINE, ARC, CIRCLE, LWPOLYLINE (with bulges, i.e. exact arcs),
//! in the XY plane, with extrusion (0, 0, 1) or (0, 0, −1) (mirrored object
//! coordinates: x is negated). Arcs are turned into polygons whose chords
//! stay within [`crate::descriptor::CIRCLE_CHORD_ERROR_MM`]. Text, dimensions,
//! hatches and other annotation are skipped and counted. Other geometry
//! (SPLINE, ELLIPSE, INSERT, old POLYLINE) is refused with its handle and
//! layer, so a drawing is never imported with pieces silently missing.
//!
//! Units: `$INSUNITS` inch, foot, cm, m are scaled to mm; unitless files use
//! the descriptor's `units` with a warning giving the part's size in mm.
//!
//! Loose pieces are chained into closed loops end to end within
//! `chain_tolerance_mm` (default 0.001 mm), in any order and direction; an
//! end that meets no other end, or a point where three or more ends meet, is
//! an error with its coordinates.

use nalgebra::Point2;
use std::path::Path;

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
    pub skipped_annotation: usize,
    pub skipped_by_layer: usize,
    pub warnings: Vec<String>,
    /// Closed loops that came from one CIRCLE entity.
    pub circles: Vec<bool>,
}

fn units_scale(name: &str) -> Option<f64> {
    match name {
        "mm" | "millimeter" | "millimetre" => Some(1.0),
        "cm" => Some(10.0),
        "m" | "meter" | "metre" => Some(1000.0),
        "inch" | "in" => Some(25.4),
        "foot" | "ft" => Some(304.8),
        _ => None,
    }
}

fn arc_points(cx: f64, cy: f64, r: f64, a0: f64, sweep: f64) -> Vec<Point2<f64>> {
    let half = (1.0 - (crate::descriptor::CIRCLE_CHORD_ERROR_MM / r).min(1.0)).acos().max(1e-3);
    let n = ((sweep.abs() / (2.0 * half)).ceil() as usize).max(1);
    (0..=n)
        .map(|k| {
            let a = a0 + sweep * k as f64 / n as f64;
            Point2::new(cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// Points of a bulged segment from `p` to `q` (bulge = tan(sweep / 4)).
fn bulge_points(p: Point2<f64>, q: Point2<f64>, bulge: f64) -> Vec<Point2<f64>> {
    if bulge.abs() < 1e-12 {
        return vec![p, q];
    }
    let sweep = 4.0 * bulge.atan();
    let chord = q - p;
    let r = chord.norm() / (2.0 * (sweep / 2.0).sin()).abs();
    let mid = p + chord / 2.0;
    let normal = nalgebra::Vector2::new(-chord.y, chord.x).normalize();
    let h = r * (sweep / 2.0).cos();
    let c = mid + normal * h * sweep.signum();
    let a0 = (p.y - c.y).atan2(p.x - c.x);
    let mut pts = arc_points(c.x, c.y, r, a0, sweep);
    *pts.last_mut().unwrap() = q;
    pts[0] = p;
    pts
}

/// Imports the loops of a DXF file (mm). Returns closed loops (last point
/// not repeated) and the report.
pub fn import_dxf(path: &Path, opts: &DxfOptions) -> Result<(Vec<Vec<Point2<f64>>>, DxfReport), String> {
    let where_ = path.display().to_string();
    let drawing = dxf::Drawing::load_file(path).map_err(|e| format!("{where_}: not a readable DXF file: {e}"))?;
    let mut report = DxfReport::default();
    use dxf::enums::Units;
    let scale = match drawing.header.default_drawing_units {
        Units::Millimeters => 1.0,
        Units::Centimeters => 10.0,
        Units::Meters => 1000.0,
        Units::Inches => 25.4,
        Units::Feet => 304.8,
        Units::Unitless => {
            let s = units_scale(&opts.fallback_units).ok_or_else(|| {
                format!("{where_}: units = {:?} is not one of mm, cm, m, inch, foot", opts.fallback_units)
            })?;
            report.warnings.push(format!(
                "{where_}: $INSUNITS missing or unitless; using units = {:?} from the descriptor",
                opts.fallback_units
            ));
            s
        }
        other => {
            return Err(format!("{where_}: $INSUNITS = {other:?} is not supported; save the drawing in mm or inch"))
        }
    };
    let mut pieces: Vec<Vec<Point2<f64>>> = Vec::new();
    let mut closed: Vec<(Vec<Point2<f64>>, bool)> = Vec::new();
    for e in drawing.entities() {
        let layer = &e.common.layer;
        if (!opts.layers.is_empty() && !opts.layers.contains(layer)) || opts.ignore_layers.contains(layer) {
            report.skipped_by_layer += 1;
            continue;
        }
        let id = format!("entity {:?} on layer {layer:?}", e.common.handle);
        let flip = |nz: f64| -> Result<f64, String> {
            if (nz.abs() - 1.0).abs() > 1e-9 {
                return Err(format!("{where_}: {id} is not in the XY plane (extrusion z = {nz}); flatten the drawing"));
            }
            Ok(nz.signum())
        };
        use dxf::entities::EntityType as T;
        match &e.specific {
            T::Line(l) => {
                let s = flip(l.extrusion_direction.z)?;
                if l.p1.z.abs() > 1e-9 || l.p2.z.abs() > 1e-9 {
                    return Err(format!("{where_}: {id} has z ≠ 0 ({}, {}); flatten the drawing", l.p1.z, l.p2.z));
                }
                pieces.push(vec![
                    Point2::new(s * l.p1.x * scale, l.p1.y * scale),
                    Point2::new(s * l.p2.x * scale, l.p2.y * scale),
                ]);
            }
            T::Arc(a) => {
                let s = flip(a.normal.z)?;
                let (a0, mut a1) = (a.start_angle.to_radians(), a.end_angle.to_radians());
                while a1 <= a0 {
                    a1 += std::f64::consts::TAU;
                }
                let pts = arc_points(a.center.x, a.center.y, a.radius, a0, a1 - a0);
                pieces.push(pts.into_iter().map(|p| Point2::new(s * p.x * scale, p.y * scale)).collect());
            }
            T::Circle(c) => {
                let s = flip(c.normal.z)?;
                let mut pts = arc_points(c.center.x, c.center.y, c.radius, 0.0, std::f64::consts::TAU);
                pts.pop();
                closed.push((pts.into_iter().map(|p| Point2::new(s * p.x * scale, p.y * scale)).collect(), true));
            }
            T::LwPolyline(lw) => {
                let s = flip(lw.extrusion_direction.z)?;
                let v = &lw.vertices;
                if v.len() < 2 {
                    continue;
                }
                let is_closed = lw.flags & 1 != 0;
                let mut pts: Vec<Point2<f64>> = Vec::new();
                let segs = if is_closed { v.len() } else { v.len() - 1 };
                for k in 0..segs {
                    let (p, q) = (&v[k], &v[(k + 1) % v.len()]);
                    let seg = bulge_points(Point2::new(p.x, p.y), Point2::new(q.x, q.y), p.bulge);
                    let skip = if pts.is_empty() { 0 } else { 1 };
                    pts.extend(seg.into_iter().skip(skip));
                }
                let pts: Vec<Point2<f64>> =
                    pts.into_iter().map(|p| Point2::new(s * p.x * scale, p.y * scale)).collect();
                if is_closed {
                    let mut pts = pts;
                    pts.pop();
                    closed.push((pts, false));
                } else {
                    pieces.push(pts);
                }
            }
            other => {
                let name = format!("{other:?}");
                let name = name.split(['(', ' ', '{']).next().unwrap_or("?").to_string();
                if name.contains("Text")
                    || name.contains("Dimension")
                    || [
                        "Leader",
                        "Tolerance",
                        "Attribute",
                        "AttributeDefinition",
                        "Hatch",
                        "Point",
                        "ModelPoint",
                        "Image",
                        "Wipeout",
                    ]
                    .contains(&name.as_str())
                {
                    report.skipped_annotation += 1;
                } else {
                    return Err(format!("{where_}: {id} is a {name}, which this importer does not read yet (supported: LINE, ARC, CIRCLE, LWPOLYLINE); explode or convert it"));
                }
            }
        }
    }
    let mut loops = chain(pieces, opts.chain_tolerance_mm, &where_)?;
    report.circles = vec![false; loops.len()];
    for (pts, circle) in closed {
        loops.push(pts);
        report.circles.push(circle);
    }
    Ok((loops, report))
}

/// Turns imported loops into part loops: the loop enclosing the largest
/// area is the outline, the others holes; holes are graspable unless they
/// came from a CIRCLE and `round_holes_graspable` is off. `None` when there
/// is no loop.
pub fn classify_loops(
    raw: Vec<Vec<Point2<f64>>>,
    report: &DxfReport,
    round_holes_graspable: bool,
) -> Option<Vec<rfa_shared::part::PartLoop>> {
    use rfa_shared::part::{LoopKind, PartLoop};
    let loops: Vec<PartLoop> =
        raw.into_iter().map(|v| PartLoop { kind: LoopKind::Hole, graspable: true, vertices_mm: v }).collect();
    let outer = (0..loops.len())
        .max_by(|&a, &b| loops[a].signed_area_mm2().abs().total_cmp(&loops[b].signed_area_mm2().abs()))?;
    Some(
        loops
            .into_iter()
            .enumerate()
            .map(|(i, mut l)| {
                if i == outer {
                    l.kind = LoopKind::Outer;
                }
                l.graspable = l.kind == LoopKind::Hole && (round_holes_graspable || !report.circles[i]);
                l
            })
            .collect(),
    )
}

/// Chains open pieces into closed loops (see the module doc).
fn chain(mut pieces: Vec<Vec<Point2<f64>>>, tol: f64, where_: &str) -> Result<Vec<Vec<Point2<f64>>>, String> {
    let mut loops = Vec::new();
    while let Some(mut current) = pieces.pop() {
        loop {
            let start = current[0];
            let end = *current.last().unwrap();
            if current.len() > 2 && (end - start).norm() <= tol {
                current.pop();
                loops.push(current);
                break;
            }
            let matches: Vec<(usize, bool)> = pieces
                .iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    if (p[0] - end).norm() <= tol {
                        Some((i, false))
                    } else if (p.last().unwrap() - end).norm() <= tol {
                        Some((i, true))
                    } else {
                        None
                    }
                })
                .collect();
            match matches.as_slice() {
                [] => {
                    let nearest = pieces
                        .iter()
                        .flat_map(|p| [p[0], *p.last().unwrap()])
                        .chain([start])
                        .map(|q| (q - end).norm())
                        .filter(|d| *d > tol)
                        .fold(f64::INFINITY, f64::min);
                    return Err(format!(
                        "{where_}: open contour: the end at ({:.4}, {:.4}) mm meets no other end (nearest {:.4} mm away); close the drawing or raise chain_tolerance_mm",
                        end.x, end.y, nearest
                    ));
                }
                [(i, reversed)] => {
                    let mut next = pieces.swap_remove(*i);
                    if *reversed {
                        next.reverse();
                    }
                    current.extend(next.into_iter().skip(1));
                }
                _ => {
                    return Err(format!("{where_}: three or more ends meet at ({:.4}, {:.4}) mm; the outline is ambiguous (remove duplicate or crossing entities)", end.x, end.y));
                }
            }
        }
    }
    Ok(loops)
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
        assert_eq!(report.circles, vec![false, true]);
        let xs: Vec<f64> = loops[0].iter().map(|v| v.x).collect();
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
    fn a_bulged_polyline_is_an_exact_arc() {
        // A closed LWPOLYLINE: a 20 mm slot with semicircular ends (bulge 1).
        let mut lw = LwPolyline::default();
        lw.flags = 1;
        for (x, y, b) in [(0.0, 0.0, 0.0), (20.0, 0.0, 1.0), (20.0, 10.0, 0.0), (0.0, 10.0, 1.0)] {
            lw.vertices.push(LwPolylineVertex { x, y, bulge: b, ..Default::default() });
        }
        let p = save("slot", vec![Entity::new(EntityType::LwPolyline(lw))], dxf::enums::Units::Millimeters);
        let (loops, _) = import_dxf(&p, &DxfOptions::default()).unwrap();
        let max_x = loops[0].iter().map(|v| v.x).fold(f64::MIN, f64::max);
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
