//! 3-D sheet parts: meshes of bent parts (STL, OBJ) and flat patterns
//! folded along their bends, projected into the 2-D model the solvers use
//! (Section 2.2.2 of the seed).
//!
//! ## Entry points
//! - [`load_mesh`]: an STL or OBJ file into a welded triangle mesh (mm).
//! - [`analyse_mesh`]: the mesh's sheet: thickness, and every edge of the
//!   sheet (outline and holes) as a closed curve on its mid-surface with the
//!   sheet's normal there ([`Sheet`]).
//! - [`fold`]: a flat pattern and its [`Bend`]s into the same [`Sheet`].
//! - [`choose_view`]: the projection direction when the descriptor gives
//!   none: the normal of the face that sees the most graspable holes
//!   square to the fingers (or [`choose_direction`]'s average of the holes'
//!   normals), with notes saying why and what the other faces would give.
//! - [`project`]: the 2-D loops with each vertex's sheet height and sheet
//!   angle; flanges seen edge-on bound the outline and are not grasped.
//!
//! ## How a mesh is read
//! A sheet of thickness t is a closed solid whose faces are of two kinds:
//! sheet faces (top and bottom, bends included), from which a ray cast
//! into the material meets the opposite face after t, and edge walls (the
//! outline and the holes' walls), from which it travels through the sheet's
//! plane. t is the area-weighted median of those ray lengths. The two
//! largest connected sets of sheet faces are the two sides; each connected
//! set of wall faces is one edge of the sheet, and its rim on the top side,
//! moved t/2 into the sheet, is that edge on the mid-surface.

use nalgebra::{Point2, Point3, Unit, UnitQuaternion, Vector2, Vector3};
use rfa_shared::part::Projection;
use std::collections::HashMap;
use std::path::Path;

/// A triangle mesh in mm, vertices welded.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
}

/// One edge of a sheet (its outline or a hole) on the sheet's mid-surface.
#[derive(Debug, Clone)]
pub struct SheetEdge {
    pub points_mm: Vec<Point3<f64>>,
    /// Unit normal of the sheet's top side at each point.
    pub normals: Vec<Vector3<f64>>,
    /// May fingers be placed on it (flat pattern: from the 2-D loop).
    pub graspable: bool,
    /// The part's outline (else a hole); for a mesh, the longest edge.
    pub is_outline: bool,
    /// For messages: where it came from.
    pub origin: String,
}

/// A sheet-metal part in 3-D, ready to project.
#[derive(Debug, Clone)]
pub struct Sheet {
    pub thickness_mm: f64,
    pub edges: Vec<SheetEdge>,
}

/// A bend of a flat pattern.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bend {
    /// Two points (mm, flat-pattern frame) on the bend's centre line.
    pub line_mm: [[f64; 2]; 2],
    /// Bend angle (rad): positive folds the far side towards +z.
    pub angle_rad: f64,
    pub inner_radius_mm: f64,
    /// Position of the neutral fibre across the thickness (0: inner face,
    /// 0.5: mid-surface); the flat length of the bend is
    /// angle × (inner_radius + k_factor × thickness).
    #[serde(default = "default_k")]
    pub k_factor: f64,
}

fn default_k() -> f64 {
    0.44
}

/// Reads an STL (binary or ASCII) or OBJ mesh; `scale` turns file units into mm.
pub fn load_mesh(path: &Path, scale: f64) -> Result<Mesh, String> {
    let file = path.display().to_string();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    let (raw_v, raw_t): (Vec<Point3<f64>>, Vec<[u32; 3]>) = match ext.as_str() {
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
            let m = stl_io::read_stl(&mut f).map_err(|e| format!("{file}: not a readable STL file: {e}"))?;
            (
                m.vertices.iter().map(|v| Point3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64) * scale).collect(),
                m.faces.iter().map(|f| [f.vertices[0] as u32, f.vertices[1] as u32, f.vertices[2] as u32]).collect(),
            )
        }
        "obj" => {
            let opts = tobj::LoadOptions { triangulate: true, single_index: false, ..Default::default() };
            let (models, _) =
                tobj::load_obj(path, &opts).map_err(|e| format!("{file}: not a readable OBJ file: {e}"))?;
            let (mut v, mut t) = (Vec::new(), Vec::new());
            for m in models {
                let base = v.len() as u32;
                v.extend(
                    m.mesh.positions.chunks(3).map(|c| Point3::new(c[0] as f64, c[1] as f64, c[2] as f64) * scale),
                );
                t.extend(m.mesh.indices.chunks(3).map(|c| [base + c[0], base + c[1], base + c[2]]));
            }
            (v, t)
        }
        _ => return Err(format!("{file}: meshes are read from .stl or .obj files")),
    };
    if raw_t.is_empty() {
        return Err(format!("{file}: the mesh has no triangles"));
    }
    // Weld: files repeat each vertex per triangle (STL) or per object.
    let q = |x: f64| (x * 1e4).round() as i64;
    let mut index: HashMap<(i64, i64, i64), u32> = HashMap::new();
    let mut vertices = Vec::new();
    let remap: Vec<u32> = raw_v
        .iter()
        .map(|p| {
            *index.entry((q(p.x), q(p.y), q(p.z))).or_insert_with(|| {
                vertices.push(*p);
                vertices.len() as u32 - 1
            })
        })
        .collect();
    let triangles: Vec<[u32; 3]> = raw_t
        .iter()
        .map(|t| [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    Ok(Mesh { vertices, triangles })
}

fn fmt3(p: &Point3<f64>) -> String {
    format!("({:.3}, {:.3}, {:.3}) mm", p.x, p.y, p.z)
}

/// Finds the sheet in a closed mesh (see the module doc).
///
/// # Errors
/// The mesh is not closed (an edge with other than two faces), its faces
/// are inconsistently oriented, it is not one sheet of uniform thickness,
/// or the measured thickness differs from `thickness_mm` by more than 5%.
pub fn analyse_mesh(mesh: &Mesh, thickness_mm: Option<f64>, file: &str) -> Result<Sheet, String> {
    use parry3d_f64::query::{Ray, RayCast};
    let v = &mesh.vertices;
    let mut tris = mesh.triangles.clone();
    // Edges and their faces.
    let mut edge_faces: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, t) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edge_faces.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    if let Some(((a, b), faces)) = edge_faces.iter().find(|(_, f)| f.len() != 2) {
        let bad = edge_faces.values().filter(|f| f.len() != 2).count();
        return Err(format!(
            "{file}: the mesh is not a closed solid: the edge from {} to {} has {} face(s) ({bad} such edges); export the part as a watertight solid",
            fmt3(&v[*a as usize]),
            fmt3(&v[*b as usize]),
            faces.len()
        ));
    }
    let volume: f64 = tris
        .iter()
        .map(|t| v[t[0] as usize].coords.dot(&v[t[1] as usize].coords.cross(&v[t[2] as usize].coords)) / 6.0)
        .sum();
    if volume < 0.0 {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    for ((a, b), faces) in &edge_faces {
        let dir = |f: usize| {
            let t = tris[f];
            (0..3).any(|k| t[k] == *a && t[(k + 1) % 3] == *b)
        };
        if dir(faces[0]) == dir(faces[1]) {
            return Err(format!(
                "{file}: faces meeting at the edge from {} to {} are oriented inconsistently; repair the mesh (its normals)",
                fmt3(&v[*a as usize]),
                fmt3(&v[*b as usize])
            ));
        }
    }
    let normal = |t: &[u32; 3]| {
        let (p, q, r) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
        (q - p).cross(&(r - p))
    };
    let areas: Vec<f64> = tris.iter().map(|t| normal(t).norm() / 2.0).collect();
    let normals: Vec<Vector3<f64>> = tris.iter().map(|t| normal(t).normalize()).collect();
    let trimesh = parry3d_f64::shape::TriMesh::new(v.clone(), tris.clone());
    // Ray length into the material from each face.
    let depth: Vec<Option<f64>> = tris
        .iter()
        .enumerate()
        .map(|(f, t)| {
            let c = Point3::from((v[t[0] as usize].coords + v[t[1] as usize].coords + v[t[2] as usize].coords) / 3.0);
            let eps = 1e-5;
            let ray = Ray::new(c - normals[f] * eps, -normals[f]);
            trimesh.cast_local_ray(&ray, 1e6, false).map(|toi| toi + eps)
        })
        .collect();
    let mut by_depth: Vec<(f64, f64)> = depth.iter().zip(&areas).filter_map(|(d, a)| d.map(|d| (d, *a))).collect();
    by_depth.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = by_depth.iter().map(|x| x.1).sum();
    let mut acc = 0.0;
    let t = by_depth
        .iter()
        .find(|x| {
            acc += x.1;
            acc >= total / 2.0
        })
        .map(|x| x.0)
        .ok_or_else(|| format!("{file}: no face of the mesh has material behind it; is it a closed solid?"))?;
    if let Some(given) = thickness_mm {
        if (given - t).abs() > 0.05 * given {
            return Err(format!(
                "{file}: thickness_mm = {given} in the descriptor, but the mesh's sheet is {t:.4} mm thick; fix thickness_mm or the mesh's units"
            ));
        }
    }
    let is_sheet: Vec<bool> = depth.iter().map(|d| d.is_some_and(|d| (d - t).abs() <= 0.2 * t)).collect();
    // Connected sets of faces of one kind (through edges shared by two of them).
    let components = |member: &dyn Fn(usize) -> bool| -> Vec<Vec<usize>> {
        let mut comp = vec![usize::MAX; tris.len()];
        let mut out = Vec::new();
        let mut face_edges: Vec<[(u32, u32); 3]> = Vec::with_capacity(tris.len());
        for t in &tris {
            face_edges.push([0, 1, 2].map(|k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                (a.min(b), a.max(b))
            }));
        }
        for s in 0..tris.len() {
            if !member(s) || comp[s] != usize::MAX {
                continue;
            }
            let id = out.len();
            let mut stack = vec![s];
            comp[s] = id;
            let mut faces = Vec::new();
            while let Some(f) = stack.pop() {
                faces.push(f);
                for e in &face_edges[f] {
                    for &g in &edge_faces[e] {
                        if member(g) && comp[g] == usize::MAX {
                            comp[g] = id;
                            stack.push(g);
                        }
                    }
                }
            }
            out.push(faces);
        }
        out
    };
    let mut sides = components(&|f| is_sheet[f]);
    sides.sort_by(|a, b| {
        let area = |c: &Vec<usize>| c.iter().map(|&f| areas[f]).sum::<f64>();
        area(b).total_cmp(&area(a))
    });
    if sides.len() < 2 {
        return Err(format!(
            "{file}: the mesh is not a sheet of uniform thickness: found {} side(s) at {t:.4} mm apart; grasping needs a sheet part",
            sides.len()
        ));
    }
    // The top side is the one that faces +z more (deterministic, arbitrary).
    let up = |c: &Vec<usize>| c.iter().map(|&f| areas[f] * normals[f].z).sum::<f64>();
    let (top, bottom) = if up(&sides[0]) >= up(&sides[1]) { (0, 1) } else { (1, 0) };
    let mut side_of = vec![u8::MAX; tris.len()];
    for &f in &sides[top] {
        side_of[f] = 0;
    }
    for &f in &sides[bottom] {
        side_of[f] = 1;
    }
    let walls = components(&|f| side_of[f] == u8::MAX);
    // Top normal at each vertex, area-weighted.
    let mut vnormal = vec![Vector3::zeros(); v.len()];
    for &f in &sides[top] {
        for &i in &tris[f] {
            vnormal[i as usize] += normals[f] * areas[f];
        }
    }
    let mut edges = Vec::new();
    for (wi, wall) in walls.iter().enumerate() {
        let in_wall: std::collections::HashSet<usize> = wall.iter().copied().collect();
        // Rim: directed edges of top faces whose other face is in this wall.
        let mut next: HashMap<u32, u32> = HashMap::new();
        for &f in &sides[top] {
            let tr = tris[f];
            for k in 0..3 {
                let (a, b) = (tr[k], tr[(k + 1) % 3]);
                if edge_faces[&(a.min(b), a.max(b))].iter().any(|g| in_wall.contains(g)) {
                    if next.insert(a, b).is_some() {
                        return Err(format!(
                            "{file}: the sheet's edge passes twice through {}; the part touches itself there",
                            fmt3(&v[a as usize])
                        ));
                    }
                }
            }
        }
        if next.is_empty() {
            continue;
        }
        let start = *next.keys().min().unwrap();
        let mut ring = vec![start];
        let mut cur = start;
        loop {
            let Some(&n) = next.get(&cur) else {
                return Err(format!(
                    "{file}: the edge of the sheet stops at {}; repair the mesh",
                    fmt3(&v[cur as usize])
                ));
            };
            if n == start {
                break;
            }
            ring.push(n);
            cur = n;
            if ring.len() > next.len() {
                break;
            }
        }
        if ring.len() != next.len() {
            return Err(format!(
                "{file}: the wall through {} meets the top side in {} separate curves; each hole must go through the sheet",
                fmt3(&v[start as usize]),
                1 + (next.len() > ring.len()) as usize
            ));
        }
        let normals_here: Vec<Vector3<f64>> = ring.iter().map(|&i| vnormal[i as usize].normalize()).collect();
        let points: Vec<Point3<f64>> =
            ring.iter().zip(&normals_here).map(|(&i, n)| v[i as usize] - n * (t / 2.0)).collect();
        edges.push(SheetEdge {
            points_mm: points,
            normals: normals_here,
            graspable: true,
            is_outline: false,
            origin: format!("{file}: sheet edge {wi} through {}", fmt3(&v[start as usize])),
        });
    }
    let length = |e: &SheetEdge| {
        (0..e.points_mm.len()).map(|i| (e.points_mm[(i + 1) % e.points_mm.len()] - e.points_mm[i]).norm()).sum::<f64>()
    };
    if let Some(outline) = (0..edges.len()).max_by(|&a, &b| length(&edges[a]).total_cmp(&length(&edges[b]))) {
        edges[outline].is_outline = true;
    }
    Ok(Sheet { thickness_mm: t, edges })
}

/// Folds a flat pattern (its loops, mm) along `bends` into a [`Sheet`]:
/// the neutral surface of the sheet, the side of the pattern that holds
/// the outline's centroid staying in place.
///
/// # Errors
/// A bend line that does not cross the outline, a bend with a negative
/// radius or a zero angle, bends that cross each other inside the part, or
/// a fixed side that lies in a bend zone.
pub fn fold(
    loops: &[rfa_shared::part::PartLoop],
    bends: &[Bend],
    thickness_mm: f64,
    file: &str,
) -> Result<Sheet, String> {
    use rfa_shared::part::LoopKind;
    let outer =
        loops.iter().find(|l| l.kind == LoopKind::Outer).ok_or_else(|| format!("{file}: no outline to fold"))?;
    // The outline's area centroid stays in place.
    let (a, m) = outer.polygon_moments();
    let base = Point2::from(m / a);
    struct B {
        b: Point2<f64>,
        e: Vector2<f64>,
        m: Vector2<f64>,
        theta: f64,
        rho: f64,
        ba: f64,
        dist: f64,
    }
    let mut bs = Vec::new();
    for (i, bend) in bends.iter().enumerate() {
        let (p0, p1) =
            (Point2::new(bend.line_mm[0][0], bend.line_mm[0][1]), Point2::new(bend.line_mm[1][0], bend.line_mm[1][1]));
        let where_ = format!("{file}: bends[{i}] ({:.3}, {:.3})-({:.3}, {:.3}) mm", p0.x, p0.y, p1.x, p1.y);
        if (p1 - p0).norm() < 1e-6 {
            return Err(format!("{where_}: line_mm needs two distinct points"));
        }
        if !(bend.inner_radius_mm >= 0.0) || bend.angle_rad.abs() < 1e-9 || bend.angle_rad.abs() > std::f64::consts::PI
        {
            return Err(format!("{where_}: inner_radius_mm must be ≥ 0 and 0 < |angle_rad| ≤ π"));
        }
        if !(0.0..=1.0).contains(&bend.k_factor) {
            return Err(format!("{where_}: k_factor = {} must lie in [0, 1]", bend.k_factor));
        }
        let e = (p1 - p0).normalize();
        let mut m = Vector2::new(-e.y, e.x);
        let s_base = (base - p0).dot(&m);
        if s_base > 0.0 {
            m = -m;
        }
        let rho = bend.inner_radius_mm + bend.k_factor * thickness_mm;
        let ba = bend.angle_rad.abs() * rho;
        if s_base.abs() <= ba / 2.0 {
            return Err(format!(
                "{where_}: the outline's centroid lies in this bend's zone; the fixed side must be flat"
            ));
        }
        // The line must cross the outline: outline vertices on both sides.
        let sides: Vec<f64> = outer.vertices_mm.iter().map(|v| (v - p0).dot(&m)).collect();
        if !(sides.iter().any(|s| *s > ba / 2.0) && sides.iter().any(|s| *s < -ba / 2.0)) {
            return Err(format!("{where_}: the bend line does not cross the outline; check line_mm"));
        }
        bs.push(B { b: p0, e, m, theta: bend.angle_rad, rho, ba, dist: s_base.abs() });
    }
    for i in 0..bs.len() {
        for j in i + 1..bs.len() {
            let (bi, bj) = (&bs[i], &bs[j]);
            let det = bi.e.x * bj.e.y - bi.e.y * bj.e.x;
            if det.abs() > 1e-9 {
                let d = bj.b - bi.b;
                let s = (d.x * bj.e.y - d.y * bj.e.x) / det;
                let x = bi.b + bi.e * s;
                if rfa_shared::part::point_in_loop(&x, outer) {
                    return Err(format!(
                        "{file}: bends[{i}] and bends[{j}] cross inside the part at ({:.3}, {:.3}) mm; folding needs bends that do not cross",
                        x.x, x.y
                    ));
                }
            }
        }
    }
    // Nearest bend first: it carries every farther one.
    let mut order: Vec<usize> = (0..bs.len()).collect();
    order.sort_by(|&i, &j| bs[i].dist.total_cmp(&bs[j].dist));
    let z = Vector3::z();
    let to3 = |v: Vector2<f64>| Vector3::new(v.x, v.y, 0.0);
    let map = |p: Point2<f64>| -> (Point3<f64>, Vector3<f64>) {
        let mut pos = Point3::new(p.x, p.y, 0.0);
        let mut n = z;
        // Farthest first, each in the frame of the nearer bends' flat side.
        for &k in order.iter().rev() {
            let bk = &bs[k];
            let s = (p - bk.b).dot(&bk.m);
            if s <= -bk.ba / 2.0 {
                continue;
            }
            let (m3, e3) = (to3(bk.m), to3(bk.e));
            let sign = bk.theta.signum();
            // Turning about m × z by a positive angle takes m towards +z.
            let axis = Unit::new_normalize(m3.cross(&z));
            let zone_start = Point3::new(bk.b.x, bk.b.y, 0.0) - m3 * (bk.ba / 2.0);
            let along = e3 * (p - bk.b).dot(&bk.e);
            if s < bk.ba / 2.0 {
                let phi = (s + bk.ba / 2.0) / bk.rho;
                pos = zone_start + along + m3 * (bk.rho * phi.sin()) + z * sign * (bk.rho * (1.0 - phi.cos()));
                n = UnitQuaternion::from_axis_angle(&axis, phi * sign) * z;
            } else {
                let q = UnitQuaternion::from_axis_angle(&axis, bk.theta);
                let th = bk.theta.abs();
                let zone_end_flat = Point3::new(bk.b.x, bk.b.y, 0.0) + m3 * (bk.ba / 2.0);
                let zone_end_3d = zone_start + m3 * (bk.rho * th.sin()) + z * sign * (bk.rho * (1.0 - th.cos()));
                pos = zone_end_3d + q * (pos - zone_end_flat);
                n = q * n;
            }
        }
        (pos, n)
    };
    let mut edges = Vec::new();
    for (li, l) in loops.iter().enumerate() {
        // Densify edges so that bend zones are followed closely.
        let mut pts2 = Vec::new();
        for (p, q) in l.edges() {
            let len = (q - p).norm();
            // Only edges that reach into a bend zone are densified.
            let crosses = bs.iter().any(|b| {
                let (sp, sq) = ((p - b.b).dot(&b.m), (q - b.b).dot(&b.m));
                sp.min(sq) < b.ba / 2.0 && sp.max(sq) > -b.ba / 2.0
            });
            let pieces = if crosses {
                let step = bs.iter().map(|b| (b.ba / 16.0).max(0.05)).fold(0.5, f64::min);
                (len / step).ceil().max(1.0) as usize
            } else {
                1
            };
            for k in 0..pieces {
                pts2.push(p + (q - p) * (k as f64 / pieces as f64));
            }
        }
        let (points_mm, normals): (Vec<_>, Vec<_>) = pts2.into_iter().map(map).unzip();
        edges.push(SheetEdge {
            points_mm,
            normals,
            graspable: l.graspable,
            is_outline: l.kind == LoopKind::Outer,
            origin: format!("{file}: loop {li}"),
        });
    }
    Ok(Sheet { thickness_mm, edges })
}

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
) -> Result<(Vec<ProjectedEdge>, Projection), String> {
    let d = direction.try_normalize(1e-12).ok_or("projection_direction must not be zero")?;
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
            return Err(format!(
                "{}: the part's outline is seen edge-on or from behind all round along the projection direction ({:.3}, {:.3}, {:.3}); set projection_direction in the descriptor to the normal of the face to grasp",
                e.origin, d.x, d.y, d.z
            ));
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
