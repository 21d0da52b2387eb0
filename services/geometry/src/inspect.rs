//! What `rfa parts check` reports about a part: sizes, areas (arcs exact),
//! each hole's kind, centre and largest inscribed circle, and for parts
//! projected from 3-D the projection and sheet heights.
//!
//! ## Entry points
//! - [`load_any`]: a descriptor, a DXF, an STL or an OBJ file into a part.
//! - [`summarize`]: the [`PartSummary`] of a part.
//! - [`largest_inscribed_circle`]: the widest circle that fits in a hole.

use crate::descriptor::DescriptorError;
use nalgebra::{Point2, Vector2};
use rfa_shared::part::{LoopKind, PartLoop, PartModel};
use serde::Serialize;
use std::path::Path;

/// A part from any file `rfa parts check` accepts, with import warnings.
///
/// A bare DXF or mesh gets the descriptor defaults (`units` for a DXF
/// without `$INSUNITS`; a mesh's thickness is measured, its projection
/// chosen automatically); its id is the file stem.
///
/// # Errors
/// [`DescriptorError`]: the file's own (a descriptor's, its source's), or a
/// file of another kind.
pub fn load_any(path: &Path, units: &str) -> Result<(PartModel, Vec<String>), DescriptorError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    if ext == "toml" {
        let mut warnings = Vec::new();
        let part = crate::descriptor::load_descriptor_with_warnings(path, &mut warnings)?;
        return Ok((part, warnings));
    }
    let stem: String = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("part")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c.to_ascii_lowercase() } else { '-' })
        .collect();
    let text = match ext.as_str() {
        "dxf" => {
            format!("id = {stem:?}\nthickness_mm = 1.0\nsource = {:?}\nunits = {units:?}\n", path.display().to_string())
        }
        "stl" | "obj" => format!("id = {stem:?}\nsource = {:?}\n", path.display().to_string()),
        _ => {
            return Err(DescriptorError::Invalid {
                path: path.to_path_buf(),
                message: "give a part descriptor (.toml), a DXF, an STL or an OBJ file".into(),
            })
        }
    };
    let mut warnings = Vec::new();
    let part = crate::descriptor::parse_descriptor(path, &text, Path::new("."), &mut warnings)?;
    Ok((part, warnings))
}

#[derive(Debug, Clone, Serialize)]
pub struct OuterSummary {
    /// [min x, min y, max x, max y], mm.
    pub bbox: [f64; 4],
    pub area: f64,
    pub perimeter_mm: f64,
    pub graspable: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct HoleSummary {
    /// "circle", "slot" (two half circles joined by lines), "rounded"
    /// (arcs and lines), "polygon" or "curve" (sampled ellipse or spline).
    pub kind: String,
    pub graspable: bool,
    /// Area centroid, mm.
    pub centroid: [f64; 2],
    /// Width and height of its box, mm.
    pub size_mm: [f64; 2],
    /// mm², arcs exact.
    pub area: f64,
    /// Diameter (mm) of the largest circle that fits inside.
    pub inscribed_diameter: f64,
    /// Parts projected from 3-D: [lowest, highest] sheet height along the
    /// hole's edge (mm) and the largest sheet angle there (rad).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sheet_height_mm: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sheet_angle_rad: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct PartSummary {
    pub part: String,
    pub units: &'static str,
    pub thickness_mm: f64,
    pub size_mm: [f64; 2],
    pub outer: OuterSummary,
    pub holes: Vec<HoleSummary>,
    /// Outline area minus the holes, mm².
    pub net_area: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub projection: Option<rfa_shared::part::Projection>,
    pub warnings: Vec<String>,
}

fn bbox(l: &PartLoop) -> [f64; 4] {
    let (lo, hi) = rfa_shared::part::bounds_mm(l.vertices_mm.iter().copied());
    let mut b = [lo.x, lo.y, hi.x, hi.y];
    // An arc bulges past its samples by up to the chord error: widen exactly.
    for a in &l.arcs {
        let n = l.vertices_mm.len();
        let sweep = l.arc_sweep_rad(a);
        let start = l.vertices_mm[a.first_vertex % n] - a.centre_mm;
        let a0 = start.y.atan2(start.x);
        for k in 0..4 {
            let ang = k as f64 * std::f64::consts::FRAC_PI_2;
            let mut rel = if sweep >= 0.0 { ang - a0 } else { a0 - ang };
            rel = rel.rem_euclid(std::f64::consts::TAU);
            if a.edge_count == n || rel <= sweep.abs() {
                let p = a.centre_mm + Vector2::new(ang.cos(), ang.sin()) * a.radius_mm;
                b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
            }
        }
    }
    b
}

/// Area centroid (mm) of a loop's polygon with its arcs' circular segments.
fn centroid(l: &PartLoop) -> Point2<f64> {
    // Polygon part by the shoelace moments; each arc adds the segment
    // between its chord and the exact arc (signed like the area).
    let n = l.vertices_mm.len();
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    let push = |a: &mut f64, cx: &mut f64, cy: &mut f64, p: Point2<f64>, q: Point2<f64>| {
        let c = p.x * q.y - q.x * p.y;
        *a += c / 2.0;
        *cx += (p.x + q.x) * c / 6.0;
        *cy += (p.y + q.y) * c / 6.0;
    };
    let mut covered = vec![false; n];
    for arc in &l.arcs {
        for k in 0..arc.edge_count {
            covered[(arc.first_vertex + k) % n] = true;
        }
    }
    for i in 0..n {
        if !covered[i] {
            push(&mut a, &mut cx, &mut cy, l.vertices_mm[i], l.vertices_mm[(i + 1) % n]);
        }
    }
    for arc in &l.arcs {
        let p = l.vertices_mm[arc.first_vertex % n];
        let q = l.vertices_mm[(arc.first_vertex + arc.edge_count) % n];
        if arc.edge_count < n {
            push(&mut a, &mut cx, &mut cy, p, q);
        }
        // Circular segment of sweep s: area r²(s − sin s)/2 at distance
        // 4 r sin³(s/2) / (3 (s − sin s)) from the centre along the bisector.
        let s = l.arc_sweep_rad(arc);
        let r = arc.radius_mm;
        let seg_area = r * r * (s - s.sin()) / 2.0;
        let (u, w) = (p - arc.centre_mm, q - arc.centre_mm);
        let bis_angle = u.y.atan2(u.x) + s / 2.0;
        let dist = if (s - s.sin()).abs() < 1e-15 {
            r
        } else {
            4.0 * r * (s.abs() / 2.0).sin().powi(3) / (3.0 * (s.abs() - s.abs().sin()))
        };
        let _ = w;
        let c = arc.centre_mm + Vector2::new(bis_angle.cos(), bis_angle.sin()) * dist;
        a += seg_area;
        cx += c.x * seg_area;
        cy += c.y * seg_area;
    }
    Point2::new(cx / a, cy / a)
}

/// The largest circle inside a loop (centre, radius in mm), distances to
/// arcs exact.
///
/// Behavior: a best-first search over square cells (the "polylabel" idea):
/// a cell can hold a circle no larger than its centre's distance to the
/// boundary plus its half-diagonal, so cells that cannot beat the best so
/// far are dropped. Stops when no cell can improve by more than 1e-6 of
/// the loop's size. For a full circle the answer is the circle itself.
///
/// Performance: O(V log) cells × O(V) per distance; milliseconds for
/// loops of a few thousand vertices.
pub fn largest_inscribed_circle(l: &PartLoop) -> (Point2<f64>, f64) {
    let n = l.vertices_mm.len();
    if let Some(a) = l.arcs.iter().find(|a| a.edge_count == n) {
        return (a.centre_mm, a.radius_mm);
    }
    let b = bbox(l);
    let size = (b[2] - b[0]).max(b[3] - b[1]);
    let precision = size * 1e-6;
    let inside = |p: &Point2<f64>| rfa_shared::part::point_in_loop(p, l);
    let dist = |p: &Point2<f64>| if inside(p) { l.distance_to_boundary_mm(p) } else { -l.distance_to_boundary_mm(p) };
    #[derive(PartialEq)]
    struct Cell {
        bound: f64,
        c: Point2<f64>,
        h: f64,
        d: f64,
    }
    impl Eq for Cell {}
    impl PartialOrd for Cell {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Cell {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            self.bound.total_cmp(&o.bound)
        }
    }
    let make = |c: Point2<f64>, h: f64| {
        let d = dist(&c);
        Cell { bound: d + h * std::f64::consts::SQRT_2, c, h, d }
    };
    let mut heap = std::collections::BinaryHeap::new();
    let cells = 8usize;
    let h = size / cells as f64 / 2.0;
    for i in 0..cells {
        for j in 0..cells {
            heap.push(make(Point2::new(b[0] + h * (2 * i + 1) as f64, b[1] + h * (2 * j + 1) as f64), h));
        }
    }
    let c0 = centroid(l);
    let mut best = make(c0, 0.0);
    let mut evaluated = 0usize;
    while let Some(cell) = heap.pop() {
        if cell.d > best.d {
            best = Cell { bound: cell.d, c: cell.c, h: 0.0, d: cell.d };
        }
        if cell.bound - best.d <= precision || evaluated > 200_000 {
            continue;
        }
        let h = cell.h / 2.0;
        for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            heap.push(make(Point2::new(cell.c.x + dx * h, cell.c.y + dy * h), h));
            evaluated += 1;
        }
    }
    (best.c, best.d.max(0.0))
}

fn hole_kind(l: &PartLoop) -> &'static str {
    let n = l.vertices_mm.len();
    let on_arc: usize = l.arcs.iter().map(|a| a.edge_count).sum();
    if l.arcs.iter().any(|a| a.edge_count == n) {
        "circle"
    } else if l.arcs.len() == 2
        && l.arcs.iter().all(|a| (l.arc_sweep_rad(a).abs() - std::f64::consts::PI).abs() < 1e-6)
        && n - on_arc == 2
    {
        "slot"
    } else if !l.arcs.is_empty() {
        "rounded"
    } else if n > 64 {
        "curve"
    } else {
        "polygon"
    }
}

/// The summary `rfa parts check` prints.
pub fn summarize(part: &PartModel, warnings: Vec<String>) -> PartSummary {
    let (w, h) = part.size_mm();
    let outer = part.outer().expect("a validated part has an outline");
    let ob = bbox(outer);
    let outer_area = outer.exact_signed_area_mm2().abs();
    let holes: Vec<HoleSummary> = part
        .loops
        .iter()
        .filter(|l| l.kind == LoopKind::Hole)
        .map(|l| {
            let b = bbox(l);
            let c = centroid(l);
            let (_, r) = largest_inscribed_circle(l);
            let heights = (!l.sheet_height_mm.is_empty()).then(|| {
                let lo = l.sheet_height_mm.iter().cloned().fold(f64::MAX, f64::min);
                let hi = l.sheet_height_mm.iter().cloned().fold(f64::MIN, f64::max);
                [lo, hi]
            });
            HoleSummary {
                kind: hole_kind(l).into(),
                graspable: l.graspable,
                centroid: [c.x, c.y],
                size_mm: [b[2] - b[0], b[3] - b[1]],
                area: l.exact_signed_area_mm2().abs(),
                inscribed_diameter: 2.0 * r,
                sheet_height_mm: heights,
                sheet_angle_rad: (!l.sheet_angle_rad.is_empty())
                    .then(|| l.sheet_angle_rad.iter().cloned().fold(0.0, f64::max)),
            }
        })
        .collect();
    let net_area = outer_area - holes.iter().map(|h| h.area).sum::<f64>();
    PartSummary {
        part: part.id.to_string(),
        units: "mm",
        thickness_mm: part.thickness_mm,
        size_mm: [w.max(ob[2] - ob[0]), h.max(ob[3] - ob[1])],
        outer: OuterSummary {
            bbox: ob,
            area: outer_area,
            perimeter_mm: outer.perimeter_mm(),
            graspable: outer.graspable,
        },
        holes,
        net_area,
        projection: part.projection.clone(),
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::LoopArc;

    #[test]
    fn exact_circle_area_and_inscribed_circle_of_a_square() {
        let c = Point2::new(10.0, 5.0);
        let v = crate::loops::circle_polygon(c, 3.0);
        let mut hole = PartLoop::new(LoopKind::Hole, true, v.clone());
        hole.arcs.push(LoopArc { first_vertex: 0, edge_count: v.len(), centre_mm: c, radius_mm: 3.0 });
        let exact = std::f64::consts::PI * 9.0;
        assert!((hole.exact_signed_area_mm2().abs() - exact).abs() < 1e-9 * exact);
        assert!((hole.signed_area_mm2().abs() - exact).abs() > 1e-4 * exact, "samples alone are not exact");
        let cc = centroid(&hole);
        assert!((cc - c).norm() < 1e-9, "{cc}");
        let sq = PartLoop::new(
            LoopKind::Hole,
            true,
            vec![Point2::new(0.0, 0.0), Point2::new(0.0, 4.0), Point2::new(10.0, 4.0), Point2::new(10.0, 0.0)],
        );
        let (centre, r) = largest_inscribed_circle(&sq);
        assert!((r - 2.0).abs() < 1e-5, "{r}");
        assert!((centre.y - 2.0).abs() < 1e-4);
    }

    #[test]
    fn a_slot_with_exact_ends() {
        // 20 mm straight part, 5 mm radius ends: area 20*10 + pi*25.
        let mut v = vec![Point2::new(0.0, -5.0), Point2::new(20.0, -5.0)];
        let mut arcs = Vec::new();
        for (cx, a0) in [(20.0, -std::f64::consts::FRAC_PI_2), (0.0, std::f64::consts::FRAC_PI_2)] {
            if cx == 0.0 {
                v.push(Point2::new(0.0, 5.0));
            }
            let first = v.len() - 1;
            for k in 1..=40 {
                let a = a0 + std::f64::consts::PI * k as f64 / 40.0;
                v.push(Point2::new(cx + 5.0 * a.cos(), 5.0 * a.sin()));
            }
            arcs.push(LoopArc { first_vertex: first, edge_count: 40, centre_mm: Point2::new(cx, 0.0), radius_mm: 5.0 });
        }
        v.pop();
        let mut l = PartLoop::new(LoopKind::Hole, true, v);
        l.arcs = arcs;
        let exact = 200.0 + std::f64::consts::PI * 25.0;
        assert!((l.exact_signed_area_mm2().abs() - exact).abs() < 1e-9 * exact, "{}", l.exact_signed_area_mm2());
        assert_eq!(hole_kind(&l), "slot");
        let (_, r) = largest_inscribed_circle(&l);
        assert!((r - 5.0).abs() < 1e-4, "{r}");
        let b = bbox(&l);
        assert!((b[0] + 5.0).abs() < 1e-9 && (b[2] - 25.0).abs() < 1e-9, "{b:?}");
    }
}
