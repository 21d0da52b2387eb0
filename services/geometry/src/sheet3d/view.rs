//! Which way a bent sheet is looked at (the projection direction), the
//! projection into the 2-D model, and what the projection hides.

use super::*;

/// The direction (unit, model frame) that makes the fingers as close to
/// perpendicular, on average, to the sheet near the edges to grasp.
///
/// Behavior: maximises Σ |n̄ᵢ · d| over the mean sheet normals n̄ᵢ of the
/// graspable holes (else of every edge). For a fixed choice of
/// signs sᵢ the maximum of Σ sᵢ n̄ᵢ · d is at d ∝ Σ sᵢ n̄ᵢ, so trying every
/// sign pattern (up to 12 edges; greedy beyond) finds the exact optimum.
/// The result points from the palm into the sheet, i.e. against the top
/// side's mean normal.
pub fn choose_direction(sheet: &Sheet) -> Vector3<f64> {
    let mean = |e: &SheetEdge| {
        let s: Vector3<f64> = e.normals.iter().sum();
        s.try_normalize(1e-12).unwrap_or(Vector3::z())
    };
    let mut ns: Vec<Vector3<f64>> = sheet.edges.iter().filter(|e| e.graspable && !e.is_outline).map(mean).collect();
    if ns.is_empty() {
        ns = sheet.edges.iter().map(mean).collect();
    }
    if ns.is_empty() {
        return -Vector3::z();
    }
    let score = |d: &Vector3<f64>| ns.iter().map(|n| n.dot(d).abs()).sum::<f64>();
    let mut best = ns[0];
    if ns.len() <= 12 {
        for pattern in 0..(1u32 << (ns.len() - 1)) {
            let mut s = ns[0];
            for (i, n) in ns.iter().enumerate().skip(1) {
                s += if pattern >> (i - 1) & 1 == 1 { -n } else { *n };
            }
            if let Some(d) = s.try_normalize(1e-12) {
                if score(&d) > score(&best) + 1e-12 {
                    best = d;
                }
            }
        }
    } else {
        let mut s = Vector3::zeros();
        for n in &ns {
            s += if s.dot(n) >= 0.0 { *n } else { -n };
        }
        best = s.try_normalize(1e-12).unwrap_or(ns[0]);
    }
    let top: Vector3<f64> = ns.iter().sum();
    if best.dot(&top) > 0.0 {
        -best
    } else {
        best
    }
}

/// Below this cosine between the sheet's normal and the view the sheet is
/// taken for seen edge-on (87°): a flange along the fingers, not a face.
pub const EDGE_ON_COS: f64 = 0.05;

/// A feature whose sheet normals all lie within this of the view (rad,
/// 2°) is seen face-on: its edge sits square in the grooves.
pub const FACE_ON_RAD: f64 = 0.035;

/// A sheet edge in the projection plane, with its heights and angles.
pub struct ProjectedEdge {
    pub vertices_mm: Vec<Point2<f64>>,
    pub sheet_height_mm: Vec<f64>,
    pub sheet_angle_rad: Vec<f64>,
    /// Points of the edge left out because the sheet is seen edge-on or
    /// from behind there (on a flange along the view): 0 when the edge is
    /// seen whole. The edge then runs straight across the gap, between
    /// points whose sheet angles (87° or more) keep fingers off it.
    pub hidden_points: usize,
    /// Where the hidden part starts (mm, model frame), for messages.
    pub first_hidden_mm: Option<Point3<f64>>,
}

impl ProjectedEdge {
    /// Nothing of the edge can be seen (a hole in an edge-on flange).
    pub fn is_hidden(&self) -> bool {
        self.vertices_mm.len() < 3
    }
}

/// Projects a sheet along `direction` (unit, from the palm into the
/// sheet). The 2-D frame's z axis points back to the palm; heights are
/// measured along it from the lowest point of the sheet's edges.
///
/// Behavior: where the sheet is seen edge-on or from behind (a flange
/// along the view, cosine below [`EDGE_ON_COS`]) an edge's points are left
/// out, so such a flange bounds the outline without being grasped (the
/// gap's end points are 87° or steeper, which the solver's groove limit
/// refuses) and a hole on it is not part of this view
/// ([`ProjectedEdge::is_hidden`]).
///
/// # Errors
/// The outline seen edge-on all round, naming the direction.
pub fn project(
    sheet: &Sheet,
    direction: Vector3<f64>,
    automatic: bool,
) -> Result<(Vec<ProjectedEdge>, Projection), SheetError> {
    let d = direction
        .try_normalize(1e-12)
        .ok_or_else(|| SheetError::View("projection_direction must not be zero".into()))?;
    let w = -d;
    let seed = if w.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = (seed - w * seed.dot(&w)).normalize();
    let vv = w.cross(&u);
    let low =
        sheet.edges.iter().flat_map(|e| e.points_mm.iter()).map(|p| p.coords.dot(&w)).fold(f64::INFINITY, f64::min);
    let origin = w * low;
    let mut out = Vec::new();
    for e in &sheet.edges {
        let mut pe = ProjectedEdge {
            vertices_mm: vec![],
            sheet_height_mm: vec![],
            sheet_angle_rad: vec![],
            hidden_points: 0,
            first_hidden_mm: None,
        };
        for (p, n) in e.points_mm.iter().zip(&e.normals) {
            let cos = n.dot(&w);
            if cos < EDGE_ON_COS {
                pe.hidden_points += 1;
                pe.first_hidden_mm.get_or_insert(*p);
                continue;
            }
            let r = p.coords - origin;
            let q = Point2::new(r.dot(&u), r.dot(&vv));
            if pe.vertices_mm.last().is_some_and(|l: &Point2<f64>| (l - q).norm() < 1e-7) {
                continue;
            }
            pe.vertices_mm.push(q);
            pe.sheet_height_mm.push(r.dot(&w));
            pe.sheet_angle_rad.push(cos.min(1.0).acos());
        }
        if pe.vertices_mm.len() > 1 && (pe.vertices_mm[0] - pe.vertices_mm[pe.vertices_mm.len() - 1]).norm() < 1e-7 {
            pe.vertices_mm.pop();
            pe.sheet_height_mm.pop();
            pe.sheet_angle_rad.pop();
        }
        if e.is_outline && pe.is_hidden() {
            return Err(SheetError::View(format!(
                "{}: the part's outline is seen edge-on or from behind all round along the projection direction ({:.3}, {:.3}, {:.3}); set projection_direction in the descriptor to the normal of the face to grasp",
                e.origin, d.x, d.y, d.z
            )));
        }
        out.push(pe);
    }
    Ok((
        out,
        Projection {
            direction: [d.x, d.y, d.z],
            origin_mm: [origin.x, origin.y, origin.z],
            u_axis: [u.x, u.y, u.z],
            v_axis: [vv.x, vv.y, vv.z],
            automatic,
        },
    ))
}

/// The view the fingers take of a 3-D sheet, chosen among its faces.
#[derive(Debug, Clone)]
pub struct ViewChoice {
    /// From the palm into the sheet (unit, model frame).
    pub direction: Vector3<f64>,
    /// Why this view, and what the other faces would give, in a person's
    /// words with the `projection_direction` to set for each.
    pub notes: Vec<String>,
}

/// How well one view serves the grasp, best first when compared.
#[derive(Debug, Clone)]
struct ViewScore {
    face_on: usize,
    reachable: usize,
    hidden: usize,
    area_mm2: f64,
}

fn score_view(sheet: &Sheet, direction: Vector3<f64>) -> Option<ViewScore> {
    let (projected, _) = project(sheet, direction, true).ok()?;
    let mut s = ViewScore { face_on: 0, reachable: 0, hidden: 0, area_mm2: 0.0 };
    for (e, p) in sheet.edges.iter().zip(&projected) {
        if e.is_outline {
            let outline =
                rfa_shared::part::PartLoop::new(rfa_shared::part::LoopKind::Outer, false, p.vertices_mm.clone());
            s.area_mm2 = outline.signed_area_mm2().abs();
            continue;
        }
        if !e.graspable {
            continue;
        }
        if p.hidden_points > 0 {
            s.hidden += 1;
            continue;
        }
        let steepest = p.sheet_angle_rad.iter().fold(0.0f64, |a, b| a.max(*b));
        s.face_on += (steepest <= FACE_ON_RAD) as usize;
        s.reachable += (steepest < std::f64::consts::FRAC_PI_4) as usize;
    }
    Some(s)
}

/// The sheet's faces: clusters of the top side's normals along its edges
/// (within [`FACE_ON_RAD`]), each with the edge length that lies on it.
fn face_normals(sheet: &Sheet) -> Vec<(Vector3<f64>, f64)> {
    // Per face: the distinct normals met on it with their lengths. A flat
    // face's own normal is the one most of its length has (the points at
    // its seams carry normals averaged with the next face).
    let mut faces: Vec<(Vector3<f64>, Vec<(Vector3<f64>, f64)>)> = Vec::new();
    for e in &sheet.edges {
        let n = e.points_mm.len();
        for i in 0..n {
            let len = (e.points_mm[(i + 1) % n] - e.points_mm[i]).norm();
            let normal = e.normals[i];
            let face = match faces.iter().position(|(seed, _)| seed.angle(&normal) <= FACE_ON_RAD) {
                Some(k) => &mut faces[k].1,
                None => {
                    faces.push((normal, Vec::new()));
                    &mut faces.last_mut().unwrap().1
                }
            };
            match face.iter_mut().find(|(m, _)| m.angle(&normal) <= 1e-6) {
                Some(m) => m.1 += len,
                None => face.push((normal, len)),
            }
        }
    }
    let total: f64 = faces.iter().flat_map(|f| f.1.iter().map(|m| m.1)).sum();
    let mut out: Vec<(Vector3<f64>, f64)> = faces
        .into_iter()
        .map(|(_, members)| {
            let len = members.iter().map(|m| m.1).sum::<f64>();
            let own = members.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
            (own, len)
        })
        .filter(|f| f.1 >= 0.05 * total)
        .collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1));
    out
}

/// Chooses the view of a 3-D sheet: along the normal of one of its faces
/// (or [`choose_direction`]'s compromise when no face serves better).
///
/// Behavior: every face (a cluster of the sheet's normals along its edges
/// holding at least 5 % of their length) and the compromise direction are
/// projected ([`project`]); the view that sees the most graspable holes
/// face-on wins, then the most a 90° groove can reach (under 45°), then
/// the largest outline. Faces seen edge-on in that view (flanges along the
/// fingers) bound the outline and their holes are left out
/// ([`hidden_notes`] says which); the notes give the `projection_direction`
/// of every other face that sees a graspable hole.
/// Views are from the top side (the side that faces +z more).
///
/// Performance: one projection per face, O(faces × edge points).
pub fn choose_view(sheet: &Sheet) -> ViewChoice {
    let compromise = choose_direction(sheet);
    let mut candidates: Vec<(Vector3<f64>, bool)> = face_normals(sheet).into_iter().map(|(n, _)| (-n, false)).collect();
    if !candidates.iter().any(|(c, _)| c.angle(&compromise) <= FACE_ON_RAD) {
        candidates.push((compromise, true));
    }
    let scored: Vec<(Vector3<f64>, bool, ViewScore)> = candidates
        .iter()
        .filter_map(|&(d, is_compromise)| score_view(sheet, d).map(|s| (d, is_compromise, s)))
        .collect();
    let Some(best) = (0..scored.len()).max_by(|&a, &b| {
        let (sa, sb) = (&scored[a].2, &scored[b].2);
        (sa.face_on, sa.reachable)
            .cmp(&(sb.face_on, sb.reachable))
            .then(sa.area_mm2.total_cmp(&sb.area_mm2))
            .then(b.cmp(&a))
    }) else {
        return ViewChoice { direction: compromise, notes: Vec::new() };
    };
    let (d, is_compromise, s) = &scored[best];
    // No "-0.0000": a component that prints as zero is zero.
    let c = |x: f64| if x.abs() < 5e-5 { 0.0 } else { x };
    let fmt_d = |d: &Vector3<f64>| format!("[{:.4}, {:.4}, {:.4}]", c(d.x), c(d.y), c(d.z));
    let holes = sheet.edges.iter().filter(|e| e.graspable && !e.is_outline).count();
    let mut notes = vec![format!(
        "projected along {} (from the palm into the sheet), {}: {} of {} graspable hole(s) seen face-on, {} within a 90° groove's reach, outline {:.1} mm² in view",
        fmt_d(d),
        if *is_compromise {
            "the holes' normals averaged, as no single face sees more of them"
        } else {
            "the normal of the face that sees the most graspable holes square to the fingers"
        },
        s.face_on,
        holes,
        s.reachable,
        s.area_mm2
    )];
    for (i, (od, _, os)) in scored.iter().enumerate() {
        if i != best && os.face_on + os.reachable > 0 {
            notes.push(format!(
                "another face: projection_direction = {} sees {} graspable hole(s) face-on ({} left out); set it in the descriptor to grasp that face instead",
                fmt_d(od),
                os.face_on,
                os.hidden
            ));
        }
    }
    ViewChoice { direction: *d, notes }
}

/// What a view leaves out: flanges seen edge-on that bound the outline,
/// holes on them, one note per edge (with the point in mm).
pub fn hidden_notes(sheet: &Sheet, projected: &[ProjectedEdge]) -> Vec<String> {
    let mut notes = Vec::new();
    for (e, p) in sheet.edges.iter().zip(projected) {
        if p.hidden_points == 0 {
            continue;
        }
        let at = p.first_hidden_mm.map(|q| fmt3(&q)).unwrap_or_default();
        notes.push(if e.is_outline {
            format!(
                "{}: the sheet from {at} on is seen edge-on (a flange along the fingers); it bounds the outline there and is not grasped",
                e.origin
            )
        } else if p.is_hidden() {
            format!("{}: this hole lies on a face seen edge-on in this view and is left out of the 2-D model", e.origin)
        } else {
            format!("{}: part of this hole, from {at}, is seen edge-on; it is not grasped there", e.origin)
        });
    }
    notes
}
