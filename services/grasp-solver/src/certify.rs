//! Certification of a grasp: does it hold the part, and how well?
//!
//! Planar, first order. Each contact of a finger on the part's edge pushes
//! the part along the unit direction from the finger centre to the contact
//! point; its wrench is `w = [f; (p − o) × f / L]` (o the centroid of the
//! finger centres, L a characteristic length). The grasp is first-order form
//! closed when the wrenches span the plane's three twists (rank 3) and a
//! strictly positive combination of them sums to zero: the LP
//!
//! ```text
//! max s   s.t.  W c = 0,  1ᵀ c = 1,  c_i ≥ s
//! ```
//! has `s* > 0` (solved with clarabel). Then no small rigid motion of the
//! part leaves every finger in free space.
//!
//! Quality:
//! - `lp_margin`: `s*` (0 when not closed; larger is more robust);
//! - `sensitivity_mm_per_mm`: how far any outline point of the part moves
//!   per mm of error of one finger's position (least-squares pose from the
//!   contact gaps), the worst finger and direction;
//! - `min_singular_ratio`: σ_min / σ_max of W (conditioning).
//!
//! - `epsilon`: the Ferrari-Canny ε of the planar unit wrenches.
//!
//! In 3-D ([`certify_vgroove`]) each planar contact is two contacts of the
//! sheet's edge corners (z = ±t/2) on the groove's flanks, their normals
//! tilted out of the plane by 90° − β (β half the included angle); the
//! 6-D unit wrenches must have rank 6 and a strictly positive balance (the
//! same LP in six rows). Three V-groove fingers on smooth edges would need
//! a second-order (curvature) test; polygonal parts make fingers wedge in
//! corners, where the first order suffices, and that test is not done.

use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use rfa_shared::msg::{Closure, FingerPlan, GraspQuality};
use rfa_shared::part::PartModel;

/// Smallest LP margin that counts as closed (numerical noise below).
pub const MIN_MARGIN: f64 = 1e-6;
/// Smallest σ_min/σ_max of W that counts as a grasp. Below it the part is
/// held only by facets meeting at almost flat angles (a polygon standing
/// for a circle, say): mathematically closed, physically free to turn. The
/// value admits corners up to about 175°.
pub const MIN_SINGULAR_RATIO: f64 = 0.02;

fn cross2(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Every contact of the fingers with the part: the point and the unit
/// force the finger applies there. A finger touches each edge of its loop
/// that lies at its radius; the force points from the finger centre to the
/// contact, or, for point fingers (radius 0), along the edge's normal into
/// the material.
pub fn contact_forces(part: &PartModel, fingers: &[FingerPlan], radius_mm: f64) -> Vec<(Point2<f64>, Vector2<f64>)> {
    let mut out: Vec<(Point2<f64>, Vector2<f64>)> = Vec::new();
    for f in fingers {
        for (q, force) in contacts_at(part, f.loop_index, f.centre_mm, radius_mm) {
            if !out.iter().any(|(p, n)| (p - q).norm() < 1e-9 && (n - force).norm() < 1e-9) {
                out.push((q, force));
            }
        }
    }
    out
}

/// The contacts of one finger centred at `c` with the edges of loop
/// `loop_index`: each edge at distance `radius_mm` gives its closest point
/// and the unit force there (see [`contact_forces`]).
pub fn contacts_at(
    part: &PartModel,
    loop_index: usize,
    c: Point2<f64>,
    radius_mm: f64,
) -> Vec<(Point2<f64>, Vector2<f64>)> {
    let Some(lp) = part.loops.get(loop_index) else { return Vec::new() };
    let mut out = Vec::new();
    for (a, b) in lp.edges() {
        let ab = b - a;
        let t = ((c - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        let q = a + ab * t;
        let d = (q - c).norm();
        if (d - radius_mm).abs() > 1e-6 {
            continue;
        }
        // Material is on the left of a loop's direction.
        let force = if radius_mm > 1e-9 { (q - c) / d } else { Vector2::new(-ab.y, ab.x).normalize() };
        out.push((q, force));
    }
    out
}

/// The unit wrenches of the contacts, about `o`.
pub fn wrenches(
    contacts: &[(Point2<f64>, Vector2<f64>)],
    o: Vector2<f64>,
    characteristic_length_mm: f64,
) -> Vec<Vector3<f64>> {
    contacts
        .iter()
        .map(|(c, force)| Vector3::new(force.x, force.y, cross2(c.coords - o, *force) / characteristic_length_mm))
        .collect()
}

/// The LP margin `s*` of the module doc (clarabel); 0 when infeasible.
fn closure_margin(w: &[Vector3<f64>]) -> f64 {
    let rows: Vec<Vec<f64>> = w.iter().map(|v| v.iter().copied().collect()).collect();
    closure_margin_n(&rows)
}

/// [`closure_margin`] for wrenches of any dimension.
fn closure_margin_n(w: &[Vec<f64>]) -> f64 {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let m = w.len();
    if m == 0 {
        return 0.0;
    }
    let dim = w[0].len();
    // Variables x = [c_1..c_m, s]; minimise -s.
    let n = m + 1;
    let pm = CscMatrix::<f64>::zeros((n, n));
    let mut q = vec![0.0; n];
    q[m] = -1.0;
    let (mut ri, mut ci, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    // Equalities: W c = 0 (dim rows), 1ᵀc = 1.
    for row in 0..dim {
        for (j, wj) in w.iter().enumerate() {
            ri.push(row);
            ci.push(j);
            v.push(wj[row]);
        }
        b.push(0.0);
    }
    for j in 0..m {
        ri.push(dim);
        ci.push(j);
        v.push(1.0);
    }
    b.push(1.0);
    // Inequalities: s - c_i <= 0.
    for j in 0..m {
        ri.push(dim + 1 + j);
        ci.push(j);
        v.push(-1.0);
        ri.push(dim + 1 + j);
        ci.push(m);
        v.push(1.0);
        b.push(0.0);
    }
    // Bound s <= 1 keeps the LP bounded when W is degenerate.
    ri.push(dim + 1 + m);
    ci.push(m);
    v.push(1.0);
    b.push(1.0);
    let a = CscMatrix::new_from_triplets(dim + 2 + m, n, ri, ci, v);
    let cones = [SupportedConeT::ZeroConeT(dim + 1), SupportedConeT::NonnegativeConeT(m + 1)];
    let settings = DefaultSettingsBuilder::default().verbose(false).build().unwrap();
    let Ok(mut solver) = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings) else { return 0.0 };
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => solver.solution.x[m].max(0.0),
        _ => 0.0,
    }
}

/// Certifies `fingers` on `part`.
///
/// Returns the closure verdict and the quality numbers of the module doc.
/// Performance: one LP with (contacts + 1) variables and a 3×3 eigen-solve.
pub fn certify(part: &PartModel, fingers: &[FingerPlan], radius_mm: f64) -> (Closure, GraspQuality) {
    let (w_mm, h_mm) = part.size_mm();
    let length = (w_mm.max(h_mm) / 2.0).max(1.0);
    let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / fingers.len().max(1) as f64;
    let contacts = contact_forces(part, fingers, radius_mm);
    let w = wrenches(&contacts, o, length);
    let mut gram = Matrix3::zeros();
    for wi in &w {
        gram += wi * wi.transpose();
    }
    let eig = gram.symmetric_eigenvalues();
    let (mn, mx) = (eig.min().max(0.0).sqrt(), eig.max().max(0.0).sqrt());
    let ratio = if mx > 0.0 { mn / mx } else { 0.0 };
    let rank = eig.iter().filter(|e| e.max(0.0).sqrt() > 1e-9 * mx.max(1e-300)).count();
    let margin = if rank == 3 { closure_margin(&w) } else { 0.0 };
    let first_order = rank == 3 && margin > MIN_MARGIN && ratio > MIN_SINGULAR_RATIO;
    let sensitivity = if rank == 3 { sensitivity(part, fingers, &contacts, &gram, o, length) } else { f64::INFINITY };
    let reason = if first_order {
        None
    } else if rank == 3 && margin > MIN_MARGIN {
        Some(format!(
            "not closed: the part is held only by nearly flat corners (conditioning {ratio:.4} < {MIN_SINGULAR_RATIO})"
        ))
    } else if rank < 3 {
        Some(format!("not closed: the {} contact forces leave {} free motion(s) of the part", w.len(), 3 - rank))
    } else {
        Some(format!("not closed: no strictly positive balance of the {} contact forces", w.len()))
    };
    let epsilon = if first_order { ferrari_canny(&w) } else { 0.0 };
    (
        Closure { first_order, rank, contacts: w.len(), reason, first_order_3d: false, rank_3d: 0 },
        GraspQuality {
            lp_margin: margin,
            sensitivity_mm_per_mm: sensitivity,
            min_singular_ratio: ratio,
            epsilon,
            score: 0.0,
        },
    )
}

/// Ferrari-Canny ε of unit wrenches: the distance from the origin to the
/// nearest facet of their convex hull, 0 when the origin is not inside.
///
/// Performance: brute force over triples, O(m⁴) for m contacts (m ≤ 12 here).
pub fn ferrari_canny(w: &[Vector3<f64>]) -> f64 {
    let m = w.len();
    let mut eps = f64::INFINITY;
    let mut facets = 0;
    for i in 0..m {
        for j in i + 1..m {
            for k in j + 1..m {
                let n = (w[j] - w[i]).cross(&(w[k] - w[i]));
                let len = n.norm();
                if len < 1e-12 {
                    continue;
                }
                let n = n / len;
                let d = n.dot(&w[i]);
                let side: Vec<f64> = w.iter().map(|x| n.dot(x) - d).collect();
                let (above, below) = (side.iter().any(|s| *s > 1e-9), side.iter().any(|s| *s < -1e-9));
                if above && below {
                    continue;
                }
                facets += 1;
                // Hull on the side n·x ≤ d after orienting; origin inside iff d > 0.
                let d = if above { -d } else { d };
                if d <= 1e-12 {
                    return 0.0;
                }
                eps = eps.min(d);
            }
        }
    }
    if facets == 0 {
        0.0
    } else {
        eps
    }
}

/// 3-D first-order closure of V-groove fingers (see the module doc):
/// `(closed, rank)`. `thickness_mm` is the sheet's, `included_angle_rad`
/// the groove's.
pub fn certify_vgroove(
    part: &PartModel,
    fingers: &[FingerPlan],
    radius_mm: f64,
    included_angle_rad: f64,
) -> (bool, usize) {
    let (w_mm, h_mm) = part.size_mm();
    let length = (w_mm.max(h_mm) / 2.0).max(1.0);
    let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / fingers.len().max(1) as f64;
    let beta = included_angle_rad / 2.0;
    let half_t = part.thickness_mm / 2.0;
    let mut w: Vec<Vec<f64>> = Vec::new();
    for (p, f) in contact_forces(part, fingers, radius_mm) {
        for side in [1.0, -1.0] {
            // The top corner meets the upper flank, which pushes it down.
            let n = nalgebra::Vector3::new(f.x * beta.sin(), f.y * beta.sin(), -side * beta.cos());
            let r = nalgebra::Vector3::new(p.x - o.x, p.y - o.y, side * half_t);
            let m = r.cross(&n) / length;
            w.push(vec![n.x, n.y, n.z, m.x, m.y, m.z]);
        }
    }
    if w.is_empty() {
        return (false, 0);
    }
    let mat = nalgebra::DMatrix::from_fn(6, w.len(), |r, c| w[c][r]);
    let sv = mat.singular_values();
    let mx = sv.max();
    let rank = sv.iter().filter(|s| **s > 1e-9 * mx.max(1e-300)).count();
    let closed = rank == 6 && closure_margin_n(&w) > MIN_MARGIN;
    (closed, rank)
}

/// Worst outline displacement per unit finger error (see the module doc).
fn sensitivity(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    gram: &Matrix3<f64>,
    o: Vector2<f64>,
    length: f64,
) -> f64 {
    let Some(inv) = gram.try_inverse() else { return f64::INFINITY };
    let outline: Vec<Point2<f64>> = part.outer().map(|l| l.vertices_mm.clone()).unwrap_or_default();
    let mut worst: f64 = 0.0;
    for f in fingers {
        for dir in [Vector2::x(), Vector2::y()] {
            // The finger moves by `dir`: the gaps of its own contacts change by
            // that motion along their forces; the part twist that closes the
            // gaps best is the least-squares solution.
            let mut rhs = Vector3::zeros();
            for (c, force) in contacts {
                let own = (c - f.centre_mm).norm()
                    <= fingers.iter().map(|g| (c - g.centre_mm).norm()).fold(f64::INFINITY, f64::min) + 1e-9;
                let gap = if own { force.dot(&dir) } else { 0.0 };
                rhs += Vector3::new(force.x, force.y, cross2(c.coords - o, *force) / length) * gap;
            }
            let twist = inv * rhs;
            let (t, theta) = (Vector2::new(twist.x, twist.y), twist.z / length);
            for v in &outline {
                let r = v.coords - o;
                worst = worst.max((t + Vector2::new(-r.y, r.x) * theta).norm());
            }
        }
    }
    worst
}
