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
//! ## Layout
//! This module: the types, mesh loading and analysis, folding; `view`: the
//! projection direction, the projection, and the notes about what it hides.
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

mod view;
pub use view::{
    choose_direction, choose_view, hidden_notes, project, ProjectedEdge, ViewChoice, EDGE_ON_COS, FACE_ON_RAD,
};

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

/// Why a mesh, or a flat pattern's bends, do not make a sheet: each
/// message names the file and, where it can, the faces or points (mm).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SheetError {
    /// The mesh file cannot be read ([`load_mesh`]): missing, not STL or
    /// OBJ, damaged, or with no triangles left once welded.
    #[error("{0}")]
    Mesh(String),
    /// The mesh is not one sheet of even thickness ([`analyse_mesh`]).
    #[error("{0}")]
    NotASheet(String),
    /// A bend the flat pattern cannot take ([`fold`]).
    #[error("{0}")]
    Bend(String),
    /// The sheet cannot be seen along the projection direction ([`project`]).
    #[error("{0}")]
    View(String),
}

/// Reads an STL (binary or ASCII) or OBJ mesh; `scale` turns file units into mm.
///
/// # Errors
/// [`SheetError::Mesh`]: the file unreadable, not STL or OBJ, or without
/// triangles.
pub fn load_mesh(path: &Path, scale: f64) -> Result<Mesh, SheetError> {
    let file = path.display().to_string();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    let (raw_v, raw_t): (Vec<Point3<f64>>, Vec<[u32; 3]>) = match ext.as_str() {
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| SheetError::Mesh(format!("{file}: cannot read: {e}")))?;
            let m = stl_io::read_stl(&mut f)
                .map_err(|e| SheetError::Mesh(format!("{file}: not a readable STL file: {e}")))?;
            (
                m.vertices.iter().map(|v| Point3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64) * scale).collect(),
                m.faces.iter().map(|f| [f.vertices[0] as u32, f.vertices[1] as u32, f.vertices[2] as u32]).collect(),
            )
        }
        "obj" => {
            let opts = tobj::LoadOptions { triangulate: true, single_index: false, ..Default::default() };
            let (models, _) = tobj::load_obj(path, &opts)
                .map_err(|e| SheetError::Mesh(format!("{file}: not a readable OBJ file: {e}")))?;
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
        _ => return Err(SheetError::Mesh(format!("{file}: meshes are read from .stl or .obj files"))),
    };
    if raw_t.is_empty() {
        return Err(SheetError::Mesh(format!("{file}: the mesh has no triangles")));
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
    if triangles.is_empty() {
        return Err(SheetError::Mesh(format!(
            "{file}: every one of the mesh's {} triangles has two corners closer than 0.0001 mm: no surface left",
            raw_t.len()
        )));
    }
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
pub fn analyse_mesh(mesh: &Mesh, thickness_mm: Option<f64>, file: &str) -> Result<Sheet, SheetError> {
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
        return Err(SheetError::NotASheet(format!(
            "{file}: the mesh is not a closed solid: the edge from {} to {} has {} face(s) ({bad} such edges); export the part as a watertight solid",
            fmt3(&v[*a as usize]),
            fmt3(&v[*b as usize]),
            faces.len()
        )));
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
            return Err(SheetError::NotASheet(format!(
                "{file}: faces meeting at the edge from {} to {} are oriented inconsistently; repair the mesh (its normals)",
                fmt3(&v[*a as usize]),
                fmt3(&v[*b as usize])
            )));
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
        .ok_or_else(|| {
            SheetError::NotASheet(format!("{file}: no face of the mesh has material behind it; is it a closed solid?"))
        })?;
    if let Some(given) = thickness_mm {
        if (given - t).abs() > 0.05 * given {
            return Err(SheetError::NotASheet(format!(
                "{file}: thickness_mm = {given} in the descriptor, but the mesh's sheet is {t:.4} mm thick; fix thickness_mm or the mesh's units"
            )));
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
        return Err(SheetError::NotASheet(format!(
            "{file}: the mesh is not a sheet of uniform thickness: found {} side(s) at {t:.4} mm apart; grasping needs a sheet part",
            sides.len()
        )));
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
                        return Err(SheetError::NotASheet(format!(
                            "{file}: the sheet's edge passes twice through {}; the part touches itself there",
                            fmt3(&v[a as usize])
                        )));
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
                return Err(SheetError::NotASheet(format!(
                    "{file}: the edge of the sheet stops at {}; repair the mesh",
                    fmt3(&v[cur as usize])
                )));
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
            return Err(SheetError::NotASheet(format!(
                "{file}: the wall through {} meets the top side in {} separate curves; each hole must go through the sheet",
                fmt3(&v[start as usize]),
                1 + (next.len() > ring.len()) as usize
            )));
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
) -> Result<Sheet, SheetError> {
    use rfa_shared::part::LoopKind;
    let outer = loops
        .iter()
        .find(|l| l.kind == LoopKind::Outer)
        .ok_or_else(|| SheetError::Bend(format!("{file}: no outline to fold")))?;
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
            return Err(SheetError::Bend(format!("{where_}: line_mm needs two distinct points")));
        }
        if !(bend.inner_radius_mm >= 0.0) || bend.angle_rad.abs() < 1e-9 || bend.angle_rad.abs() > std::f64::consts::PI
        {
            return Err(SheetError::Bend(format!("{where_}: inner_radius_mm must be ≥ 0 and 0 < |angle_rad| ≤ π")));
        }
        if !(0.0..=1.0).contains(&bend.k_factor) {
            return Err(SheetError::Bend(format!("{where_}: k_factor = {} must lie in [0, 1]", bend.k_factor)));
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
            return Err(SheetError::Bend(format!(
                "{where_}: the outline's centroid lies in this bend's zone; the fixed side must be flat"
            )));
        }
        // The line must cross the outline: outline vertices on both sides.
        let sides: Vec<f64> = outer.vertices_mm.iter().map(|v| (v - p0).dot(&m)).collect();
        if !(sides.iter().any(|s| *s > ba / 2.0) && sides.iter().any(|s| *s < -ba / 2.0)) {
            return Err(SheetError::Bend(format!("{where_}: the bend line does not cross the outline; check line_mm")));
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
                    return Err(SheetError::Bend(format!(
                        "{file}: bends[{i}] and bends[{j}] cross inside the part at ({:.3}, {:.3}) mm; folding needs bends that do not cross",
                        x.x, x.y
                    )));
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
