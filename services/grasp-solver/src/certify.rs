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
//! has `s* > 0` (over W's null space: directly, on its vertices, by an
//! active set, or by clarabel; see `closure_margin_n`). Then no small
//! rigid motion of the part leaves every finger in free space.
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
//! same LP in six rows). [`certify_grasp`] takes both from the
//! plane (`vgroove_from_plane`): paired top and bottom, the V-groove W
//! is block diagonal, its margin half the planar one.
//!
//! Second order ([`certify`]): three fingers on smooth edges (fillets, round
//! holes) have three contacts whose normals meet in one point; first order
//! leaves the rotation about it free. Rimon and Burdick's test decides: the
//! gaps' second derivatives along that motion, weighted by the balancing
//! forces, must sum to a negative number. Gaps are measured to the exact
//! arcs. In 3-D such a grasp then needs rank 5 (the flanks hold the three
//! motions out of the plane).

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
/// Contacts of one finger closer than this (mm), pushing within this
/// (rad) of one direction, are one contact.
const SAME_CONTACT_MM: f64 = 1e-3;
/// Singular values of the planar wrench matrix below this times the largest
/// count as zero (its rank).
const PLANAR_RANK_TOL: f64 = 1e-7;
/// The same for the 6-D V-groove wrenches.
const VGROOVE_RANK_TOL: f64 = 1e-9;

fn cross2(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Every contact of the fingers with the part: the point and the unit
/// force the finger applies there. A finger touches each edge of its loop
/// that lies at its radius; the force points from the finger centre to the
/// contact, or, for point fingers (radius 0), along the edge's normal into
/// the material.
pub fn contact_forces(part: &PartModel, fingers: &[FingerPlan], radius_mm: f64) -> Vec<(Point2<f64>, Vector2<f64>)> {
    merged_contacts(fingers.iter().map(|f| contacts_at(part, f.loop_index, f.centre_mm, radius_mm)))
}

/// [`contact_forces`] from each finger's [`contacts_at`], found already:
/// one contact where two fingers' coincide (see [`drop_repeats`]).
pub(crate) fn merged_contacts(
    per_finger: impl IntoIterator<Item = Vec<(Point2<f64>, Vector2<f64>)>>,
) -> Vec<(Point2<f64>, Vector2<f64>)> {
    let mut out: Vec<(Point2<f64>, Vector2<f64>)> = Vec::new();
    for own in per_finger {
        let from = out.len();
        out.extend(own);
        drop_repeats(&mut out, from);
    }
    out
}

/// Removes the contacts `out[from..]` (one finger's) that another finger's,
/// `out[..from]`, already has (point and force within 10⁻⁹). A finger's
/// own contacts are never that close to each other: [`push_contacts_on`]
/// made those within [`SAME_CONTACT_MM`] one.
fn drop_repeats(out: &mut Vec<(Point2<f64>, Vector2<f64>)>, from: usize) {
    let mut k = from;
    while k < out.len() {
        let (q, force) = out[k];
        if out[..from].iter().any(|(p, n)| (p - q).norm() < 1e-9 && (n - force).norm() < 1e-9) {
            out.remove(k);
        } else {
            k += 1;
        }
    }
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
    contacts_on(&crate::curve::elements_of(lp), c, radius_mm)
}

/// [`contact_forces`] of fingers given as (their loop's curve elements,
/// centre): [`merged_contacts`] of their [`contacts_on`], into `out`
/// (cleared first; `gaps` is scratch), vectors a search reuses (its
/// closure tests run this hundreds of times a solve).
pub(crate) fn contact_forces_on<'a>(
    fingers: impl IntoIterator<Item = (&'a [crate::curve::Element], Point2<f64>)>,
    radius_mm: f64,
    out: &mut Vec<(Point2<f64>, Vector2<f64>)>,
    gaps: &mut Vec<f64>,
) {
    out.clear();
    for (elements, c) in fingers {
        let from = out.len();
        push_contacts_on(elements, c, radius_mm, out, gaps);
        drop_repeats(out, from);
    }
}

/// The contact of a finger centred at `c` with element `e`, if `e` lies at
/// `radius_mm` from it: (point, force, gap) as [`contacts_at`] finds it.
fn contact_with(e: &crate::curve::Element, c: Point2<f64>, radius_mm: f64) -> Option<(Point2<f64>, Vector2<f64>, f64)> {
    if surely_apart(e, c, radius_mm) {
        return None;
    }
    let (s, q) = e.closest(&c);
    let d = (q - c).norm();
    let gap = (d - radius_mm).abs();
    if gap > 1e-6 {
        return None;
    }
    // Material is on the left of a loop's direction.
    let t = e.tangent(s);
    let force = if radius_mm > 1e-9 { (q - c) / d } else { Vector2::new(-t.y, t.x) };
    Some((q, force, gap))
}

/// Whether every point of `e` lies more than `radius_mm` + 2·10⁻⁶ mm from
/// `c`, so that [`contact_with`] finds no contact there, told from the
/// line or circle `e` lies on without finding its closest point (most of
/// a loop's elements are far from a finger). The factors 1 ± 10⁻⁹ cover
/// rounding, so an element it calls apart is one whose gap is surely over
/// the contact tolerance.
fn surely_apart(e: &crate::curve::Element, c: Point2<f64>, radius_mm: f64) -> bool {
    let reach = radius_mm + 2e-6;
    match *e {
        crate::curve::Element::Line { a, b } => {
            // |ab × ac| / |ab| is the distance to the line through a and b.
            let (ab, ac) = (b - a, c - a);
            let cross = ab.x * ac.y - ab.y * ac.x;
            cross * cross > reach * reach * ab.norm_squared() * (1.0 + 1e-9)
        }
        crate::curve::Element::Arc { centre, radius, .. } => {
            let (d2, beyond, within) = ((c - centre).norm_squared(), radius + reach, radius - reach);
            d2 > beyond * beyond * (1.0 + 1e-9) || (within > 0.0 && d2 < within * within * (1.0 - 1e-9))
        }
    }
}

/// [`contacts_at`] on the loop's pieces as curve elements, found already
/// (a search that certifies many grasps on one part finds them once).
pub(crate) fn contacts_on(
    elements: &[crate::curve::Element],
    c: Point2<f64>,
    radius_mm: f64,
) -> Vec<(Point2<f64>, Vector2<f64>)> {
    let mut out = Vec::with_capacity(2);
    push_contacts_on(elements, c, radius_mm, &mut out, &mut Vec::with_capacity(2));
    out
}

/// Appends [`contacts_on`] to `out`; `gaps` (cleared here) holds the gaps
/// of the contacts appended, which decide between near-duplicates.
fn push_contacts_on(
    elements: &[crate::curve::Element],
    c: Point2<f64>,
    radius_mm: f64,
    out: &mut Vec<(Point2<f64>, Vector2<f64>)>,
    gaps: &mut Vec<f64>,
) {
    let from = out.len();
    gaps.clear();
    for e in elements {
        let Some((q, force, gap)) = contact_with(e, c, radius_mm) else { continue };
        // Next to a smooth junction of two pieces the finger is within the
        // tolerance of both: one contact, the nearer (a vertex, where both
        // pieces end at one point and push alike, is one contact too; a
        // point finger in a corner has two, pushing differently).
        match out[from..]
            .iter()
            .position(|(p, f)| (p - q).norm() < SAME_CONTACT_MM && (f - force).norm() < SAME_CONTACT_MM)
        {
            Some(k) if gap < gaps[k] => {
                out[from + k] = (q, force);
                gaps[k] = gap;
            }
            Some(_) => {}
            None => {
                out.push((q, force));
                gaps.push(gap);
            }
        }
    }
}

/// The unit wrenches of the contacts, about `o`.
pub fn wrenches(
    contacts: &[(Point2<f64>, Vector2<f64>)],
    o: Vector2<f64>,
    characteristic_length_mm: f64,
) -> Vec<Vector3<f64>> {
    contacts.iter().map(|(c, force)| unit_wrench(*c, *force, o, characteristic_length_mm)).collect()
}

/// One contact's unit wrench about `o` ([`wrenches`]).
fn unit_wrench(c: Point2<f64>, force: Vector2<f64>, o: Vector2<f64>, characteristic_length_mm: f64) -> Vector3<f64> {
    Vector3::new(force.x, force.y, cross2(c.coords - o, force) / characteristic_length_mm)
}

/// The LP margin `s*` of the module doc and the balancing weights `c`;
/// `(0, [])` when infeasible.
///
/// Without `with_weights` the weights may come back empty (see
/// [`closure_margin_ranked`]).
fn closure_margin(w: &[Vector3<f64>], with_weights: bool) -> (f64, Vec<f64>) {
    closure_margin_n(w, PLANAR_RANK_TOL, with_weights)
}

/// A wrench's entries: planar wrenches as they are made (`Vector3`), any
/// dimension as a `Vec`.
trait Wrench: std::ops::Index<usize, Output = f64> {
    fn dim(&self) -> usize;
}

impl Wrench for Vector3<f64> {
    fn dim(&self) -> usize {
        3
    }
}

impl Wrench for Vec<f64> {
    fn dim(&self) -> usize {
        self.len()
    }
}

/// [`closure_margin`] for wrenches of any dimension.
///
/// Behavior: independent wrenches (W's null space is {0}) have no balance;
/// when the wrenches have one balancing combination up to scale
/// (W's null space is a line: three smooth contacts in the plane, their six
/// V-groove contacts in 3-D), the LP's feasible set is that one point and
/// is computed directly; otherwise the LP over W's null space: its value
/// alone by [`active_set_margin`] without `with_weights`, else on its
/// vertices where its optimum is one point ([`unique_vertex_margin`]),
/// else by clarabel.
///
/// `rank_tol`: singular values of W below it times the largest count as
/// zero (the caller's rank threshold).
fn closure_margin_n<W: Wrench>(w: &[W], rank_tol: f64, with_weights: bool) -> (f64, Vec<f64>) {
    let (margin, weights, _) = closure_margin_ranked(w, rank_tol, 0, with_weights);
    (margin, weights)
}

/// [`closure_margin_n`] and the rank of W (from [`rank_and_null_space`],
/// which also gives the null space the margin is sought in); the margin
/// is only sought (and 0 otherwise) when the rank is at least `min_rank`.
/// Without `with_weights` the weights may come back empty (the margin by
/// [`active_set_margin`], the LP's optimal value).
fn closure_margin_ranked<W: Wrench>(
    w: &[W],
    rank_tol: f64,
    min_rank: usize,
    with_weights: bool,
) -> (f64, Vec<f64>, usize) {
    let m = w.len();
    if m == 0 {
        return (0.0, Vec::new(), 0);
    }
    let dim = w[0].dim();
    let Some((rank, null_basis)) = rank_and_null_space(w, dim, rank_tol) else {
        let (margin, weights) = closure_margin_lp(w, m, dim);
        return (margin, weights, 0);
    };
    if rank < min_rank {
        return (0.0, Vec::new(), rank);
    }
    if null_basis.ncols() == 0 {
        // Independent wrenches: only c = 0 balances them.
        return (0.0, Vec::new(), rank);
    }
    if null_basis.ncols() == 1 {
        let v = null_basis.column(0);
        let total: f64 = v.iter().sum();
        if total.abs() < 1e-12 {
            return (0.0, Vec::new(), rank);
        }
        let c: Vec<f64> = v.iter().map(|x| x / total).collect();
        let margin = c.iter().copied().fold(f64::INFINITY, f64::min);
        return if margin > 0.0 { (margin.min(1.0), c, rank) } else { (0.0, Vec::new(), rank) };
    }
    if !with_weights {
        if let Some(margin) = active_set_margin(&null_basis) {
            return (margin, Vec::new(), rank);
        }
    }
    let (margin, weights) = unique_vertex_margin(&null_basis).unwrap_or_else(|| closure_margin_lp(w, m, dim));
    (margin, weights, rank)
}

/// W's rank and null space (m × (m − rank), orthonormal columns; W is
/// dim × m, its columns the wrenches), a singular value counting as zero
/// below `rank_tol` times the largest.
///
/// Behavior: with more wrenches than dimensions and W of full row rank
/// (every grasp that holds), the null space from the Householder QR of Wᵀ
/// (the last m − dim columns of its full Q), the rank from R's condition
/// where it is clearly full, else from W's singular values; otherwise the
/// right singular vectors of W padded with zero rows to m × m (the Gram
/// matrix WᵀW would square away the precision the threshold needs).
/// `None` when the SVD gives no vectors.
///
/// Performance: an m × dim QR and a dim × dim triangular inverse for a
/// well-conditioned W (a dim × m SVD without vectors added when not),
/// against the padded m × m SVD with vectors (12 × 12 for three fingers
/// wedged in V grooves).
fn rank_and_null_space<W: Wrench>(w: &[W], dim: usize, rank_tol: f64) -> Option<(usize, nalgebra::DMatrix<f64>)> {
    use nalgebra::DMatrix;
    let m = w.len();
    // The planar cases met most (four to six contacts: fingers in corners)
    // on the stack; the same QR and test as below, which decides where
    // the rank is not clearly full.
    macro_rules! clearly_full_null_space {
        ($d:literal, $m:literal) => {{
            let wt = nalgebra::SMatrix::<f64, $m, $d>::from_fn(|r, c| w[r][c]);
            let qr = wt.qr();
            let r = qr.r();
            let clearly_full = rank_tol <= 1e-6
                && r.solve_upper_triangular(&nalgebra::SMatrix::<f64, $d, $d>::identity())
                    .is_some_and(|inv| inv.iter().all(|v| v.is_finite()) && r.norm() * inv.norm() <= CLEAR_CONDITION);
            if clearly_full {
                let mut q_t = nalgebra::SMatrix::<f64, $m, $m>::identity();
                qr.q_tr_mul(&mut q_t);
                return Some(($d, DMatrix::from_fn($m, $m - $d, |r, c| q_t[($d + c, r)])));
            }
        }};
    }
    match (dim, m) {
        (3, 4) => clearly_full_null_space!(3, 4),
        (3, 5) => clearly_full_null_space!(3, 5),
        (3, 6) => clearly_full_null_space!(3, 6),
        _ => {}
    }
    if m > dim {
        let wm = DMatrix::from_fn(dim, m, |r, c| w[c][r]);
        let qr = wm.transpose().qr();
        // Wᵀ = Q R: W's singular values are R's. σ_max(R) ≤ ‖R‖_F and
        // σ_min(R) ≥ 1 / ‖R⁻¹‖_F, so a Frobenius condition number below
        // 10⁵ puts σ_min / σ_max above 10⁻⁵ (the bound overstates the true
        // ratio by at most `dim`), far above any rank threshold used here:
        // full rank without the SVD, as nearly every grasp that holds is.
        let r = qr.r();
        let clearly_full = rank_tol <= 1e-6
            && r.clone()
                .solve_upper_triangular(&DMatrix::identity(dim, dim))
                .is_some_and(|inv| inv.iter().all(|v| v.is_finite()) && r.norm() * inv.norm() <= CLEAR_CONDITION);
        let rank = if clearly_full {
            dim
        } else {
            let values = wm.singular_values();
            let top = values.max();
            values.iter().filter(|v| **v > rank_tol * top.max(1e-300)).count()
        };
        if rank == dim {
            let mut q_t = DMatrix::identity(m, m);
            qr.q_tr_mul(&mut q_t);
            return Some((rank, DMatrix::from_fn(m, m - dim, |r, c| q_t[(dim + c, r)])));
        }
    }
    // Six V-groove contacts' square W on the stack: the same SVD without
    // the heap. (Not three planar ones: nalgebra's 3 x 3 SVD is another
    // algorithm, from AᵀA's eigenvectors, the squaring this avoids.)
    macro_rules! null_space_of {
        ($svd:expr) => {{
            let svd = $svd;
            let top = svd.singular_values.max();
            let null: Vec<usize> = (0..m).filter(|&k| svd.singular_values[k] <= rank_tol * top.max(1e-300)).collect();
            let v_t = svd.v_t?;
            Some((m - null.len(), DMatrix::from_fn(m, null.len(), |r, c| v_t[(null[c], r)])))
        }};
    }
    match (dim, m) {
        (6, 6) => null_space_of!(nalgebra::Matrix6::from_fn(|r, c| w[c][r]).svd(false, true)),
        _ => {
            let rows = dim.max(m);
            null_space_of!(DMatrix::from_fn(rows, m, |r, c| if r < dim { w[c][r] } else { 0.0 }).svd(false, true))
        }
    }
}

/// Frobenius condition number ‖R‖ ‖R⁻¹‖ of the R of Wᵀ = Q R at or below
/// which W's rank is full at any threshold used here (σ_min / σ_max ≥
/// 10⁻⁵; see [`rank_and_null_space`]).
const CLEAR_CONDITION: f64 = 1e5;

/// λ_min / λ_max of a Gram matrix W Wᵀ at or above which W's rank is
/// full at any threshold used here (σ_min / σ_max ≥ 10⁻⁵, where the
/// eigen-solver's error ε λ_max cannot reach).
const GRAM_CLEAR_RATIO: f64 = 1e-10;

/// What a symmetric positive semi-definite 3 × 3 matrix's invariants tell
/// of its eigenvalues 0 ≤ a ≤ b ≤ c without solving for them, with
/// tr = a + b + c, e₂ = ab + ac + bc and det = abc:
/// - from below: bc ≤ e₂ and c ≤ tr, so a ≥ det / e₂ and a / c ≥ det / (e₂ tr);
/// - from above: bc ≥ e₂ / 3 gives a ≤ a₀ = 3 det / e₂, then bc = e₂ −
///   a (b + c) ≥ e₂ − a₀ tr gives a ≤ a₁ = det / (e₂ − a₀ tr), and
///   c ≥ max(tr / 3, (tr − a₁) / 2): close to a / c itself when b ≈ c.
///
/// Trusted only where det clears its rounding error (about ε tr³) by far.
struct GramBounds {
    tr: f64,
    e2: f64,
    det: f64,
    trusted: bool,
}

impl GramBounds {
    fn of(g: &Matrix3<f64>) -> GramBounds {
        let tr = g.trace();
        let e2 = g[(0, 0)] * g[(1, 1)] + g[(0, 0)] * g[(2, 2)] + g[(1, 1)] * g[(2, 2)]
            - g[(0, 1)] * g[(1, 0)]
            - g[(0, 2)] * g[(2, 0)]
            - g[(1, 2)] * g[(2, 1)];
        let det = g.determinant();
        GramBounds { tr, e2, det, trusted: tr > 0.0 && e2 > 0.0 && det > 1e-12 * tr * tr * tr }
    }
    /// a / c is surely at least `ratio`.
    fn ratio_at_least(&self, ratio: f64) -> bool {
        self.trusted && self.det >= ratio * self.e2 * self.tr
    }
    /// a / c is surely at most `ratio`.
    fn ratio_at_most(&self, ratio: f64) -> bool {
        if !self.trusted {
            return false;
        }
        let a0 = 3.0 * self.det / self.e2;
        let rest = self.e2 - a0 * self.tr;
        let a1 = if rest > 0.0 { (self.det / rest).min(a0) } else { a0 };
        let c = (self.tr / 3.0).max((self.tr - a1) / 2.0);
        a1 <= ratio * c
    }
    /// a is surely at least `value`.
    fn min_at_least(&self, value: f64) -> bool {
        self.trusted && self.det >= value * self.e2
    }
}

/// Whether the planar test can never hold for a Gram matrix with these
/// bounds and `contacts` wrenches: rank 3 for certain (λ_min / λ_max ≥
/// 10⁻¹², against the rank threshold's 10⁻¹⁴), which rules out the second
/// order, and either three contacts (W square and invertible: only c = 0
/// balances) or a conditioning surely below [`MIN_SINGULAR_RATIO`] (the
/// squared ratio 2 % inside it). The eigen-solve decides every other case.
fn surely_never(b: &GramBounds, contacts: usize) -> bool {
    let limit = MIN_SINGULAR_RATIO * MIN_SINGULAR_RATIO;
    b.ratio_at_least(1e-12) && (contacts == 3 || b.ratio_at_most(0.98 * limit))
}

/// Subsets of vertices [`unique_vertex_margin`] tries at most; beyond
/// them the LP is left to clarabel.
const MAX_VERTEX_SUBSETS: usize = 400;

/// The closure margin's LP restricted to W's null space: c = c0 + D t
/// (every c with W c = 0 and sum 1, t free), maximise s subject to
/// `a (t, s) ≤ b` row by row, the first m rows saying s ≤ c_i, the last
/// s ≤ 1.
struct NullSpaceLp {
    c0: nalgebra::DVector<f64>,
    d: nalgebra::DMatrix<f64>,
    /// (m + 1) × k: row i < m is (−D_i, 1), row m is (0, …, 0, 1).
    a: nalgebra::DMatrix<f64>,
    /// m + 1: c0 then 1.
    b: nalgebra::DVector<f64>,
}

impl NullSpaceLp {
    /// From W's null space (m × k orthonormal columns, k ≥ 1); `None` when
    /// every balance sums to zero (no c with sum 1).
    fn new(null_basis: &nalgebra::DMatrix<f64>) -> Option<NullSpaceLp> {
        use nalgebra::{DMatrix, DVector};
        let (m, k) = null_basis.shape();
        // u = Nᵀ1: the sum of c per unit of y (c = N y).
        let u = null_basis.row_sum().transpose();
        let u_norm = u.norm();
        if u_norm < 1e-12 {
            return None;
        }
        let y0 = &u / (u_norm * u_norm);
        // B: an orthonormal basis of u's complement, the last k − 1 columns
        // of the Householder reflection that maps e₁ to ∓u/|u| (v = û ±
        // e₁, the sign of û₁ so that |v|² = 2 (1 + |û₁|) ≥ 2).
        let mut v = &u / u_norm;
        v[0] += if v[0] >= 0.0 { 1.0 } else { -1.0 };
        let scale = 2.0 / v.norm_squared();
        let b_basis = DMatrix::from_fn(k, k - 1, |r, c| f64::from(r == c + 1) - scale * v[r] * v[c + 1]);
        let c0 = null_basis * &y0;
        let d = null_basis * &b_basis;
        let a = DMatrix::from_fn(m + 1, k, |r, c| match (r < m, c + 1 == k) {
            (_, true) => 1.0,
            (true, false) => -d[(r, c)],
            (false, false) => 0.0,
        });
        let b = DVector::from_fn(m + 1, |r, _| if r < m { c0[r] } else { 1.0 });
        Some(NullSpaceLp { c0, d, a, b })
    }
}

/// The margin alone (the LP's optimal value, unique even where its
/// optimum is not one point) by an active-set method over (t, s), from
/// t = 0: move along the objective projected off the tight constraints
/// until another becomes tight; where it projects to nothing, stop if
/// every tight constraint's multiplier is non-negative, else free the most
/// negative. For [`vgroove_closed`], which needs only whether the margin
/// clears [`MIN_MARGIN`].
///
/// Returns: the margin (at least 0); `None` after [`ACTIVE_SET_ITERATIONS`]
/// (degenerate cycling), or for an LP larger than [`ACTIVE_SET_MAX_ROWS`]
/// by [`ACTIVE_SET_MAX_COLUMNS`], for clarabel to answer.
///
/// Performance: a few k × k solves per iteration, a handful of iterations,
/// on the stack (the closure tests of a search make thousands).
fn active_set_margin(null_basis: &nalgebra::DMatrix<f64>) -> Option<f64> {
    let (m, k) = null_basis.shape();
    // Small problems (every grasp of three fingers) on the stack; larger
    // ones are left to clarabel, as cycling ones are.
    if m + 1 > ACTIVE_SET_MAX_ROWS || k > ACTIVE_SET_MAX_COLUMNS {
        return None;
    }
    // Sums in index order, from zero (`dot`, as nalgebra's dot products
    // and norms) or from the first term (`product`, as its products of
    // matrices this small): the margins are those of the heap-allocated
    // method this replaced, to the bit.
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + x * y);
    let product = |a: &[f64], b: &[f64]| {
        let mut terms = a.iter().zip(b).map(|(x, y)| x * y);
        let first = terms.next().unwrap_or(0.0);
        terms.fold(first, |acc, t| t + acc)
    };
    // NullSpaceLp's LP, made here on the stack: its rows (m + 1 of them,
    // k entries each) and bounds.
    // Column j of the basis (nalgebra stores the columns one after another).
    let basis = |j: usize| &null_basis.as_slice()[j * m..(j + 1) * m];
    let u: [f64; ACTIVE_SET_MAX_COLUMNS] =
        std::array::from_fn(|j| if j < k { basis(j).iter().fold(0.0, |a, b| a + b) } else { 0.0 });
    let u_norm = dot(&u[..k], &u[..k]).sqrt();
    if u_norm < 1e-12 {
        return Some(0.0);
    }
    let y0: [f64; ACTIVE_SET_MAX_COLUMNS] = std::array::from_fn(|j| u[j] / (u_norm * u_norm));
    let mut v: [f64; ACTIVE_SET_MAX_COLUMNS] = std::array::from_fn(|j| u[j] / u_norm);
    v[0] += if v[0] >= 0.0 { 1.0 } else { -1.0 };
    let reflect = 2.0 / dot(&v[..k], &v[..k]);
    let spanning = |r: usize, c: usize| f64::from(r == c + 1) - reflect * v[r] * v[c + 1];
    let through = |i: usize, weight: &dyn Fn(usize) -> f64| {
        (1..k).fold(basis(0)[i] * weight(0), |acc, j| basis(j)[i] * weight(j) + acc)
    };
    let mut rows = [[0.0; ACTIVE_SET_MAX_COLUMNS]; ACTIVE_SET_MAX_ROWS];
    let mut bounds = [0.0; ACTIVE_SET_MAX_ROWS];
    for i in 0..m {
        for c in 0..k - 1 {
            rows[i][c] = -through(i, &|j| spanning(j, c));
        }
        rows[i][k - 1] = 1.0;
        bounds[i] = through(i, &|j| y0[j]);
    }
    (rows[m][k - 1], bounds[m]) = (1.0, 1.0);
    let c0 = &bounds[..m];
    let scale = c0.iter().skip(1).fold(c0[0].abs(), |a, b| a.max(b.abs())).max(1.0);
    let tol = 1e-12 * scale;
    let mut z = [0.0; ACTIVE_SET_MAX_COLUMNS];
    z[k - 1] = c0.iter().skip(1).fold(c0[0], |a, b| a.min(*b)).min(1.0);
    let mut active = [0usize; ACTIVE_SET_MAX_COLUMNS];
    let mut na = 0;
    if let Some(i) = (0..=m).find(|&i| (dot(&rows[i][..k], &z[..k]) - bounds[i]).abs() <= tol) {
        active[0] = i;
        na = 1;
    }
    let mut g = [0.0; ACTIVE_SET_MAX_COLUMNS];
    g[k - 1] = 1.0;
    for _ in 0..ACTIVE_SET_ITERATIONS {
        // g = Aᵀλ + d, d off the active rows: λ by least squares (the
        // Cholesky factor of A Aᵀ, in place in its lower triangle).
        let mut lambda = [0.0; ACTIVE_SET_MAX_COLUMNS];
        if na > 0 {
            let mut l = [[0.0; ACTIVE_SET_MAX_COLUMNS]; ACTIVE_SET_MAX_COLUMNS];
            for r in 0..na {
                for c in 0..na {
                    l[r][c] = product(&rows[active[r]][..k], &rows[active[c]][..k]);
                }
                lambda[r] = product(&rows[active[r]][..k], &g[..k]);
            }
            for j in 0..na {
                for c in 0..j {
                    let factor = -l[j][c];
                    for r in j..na {
                        l[r][j] = factor * l[r][c] + l[r][j];
                    }
                }
                let diag = l[j][j];
                if diag == 0.0 || !(diag >= 0.0) {
                    return None;
                }
                let denom = diag.sqrt();
                l[j][j] = denom;
                for r in j + 1..na {
                    l[r][j] /= denom;
                }
            }
            for i in 0..na {
                let coeff = lambda[i] / l[i][i];
                lambda[i] = coeff;
                for r in i + 1..na {
                    lambda[r] = -coeff * l[r][i] + lambda[r];
                }
            }
            for i in (0..na).rev() {
                let below = (i + 1..na).fold(0.0, |acc, r| acc + l[r][i] * lambda[r]);
                lambda[i] = (lambda[i] - below) / l[i][i];
            }
        }
        let dir: [f64; ACTIVE_SET_MAX_COLUMNS] = std::array::from_fn(|c| {
            if c >= k {
                return 0.0;
            }
            let pulled = if na == 0 {
                0.0
            } else {
                (1..na).fold(rows[active[0]][c] * lambda[0], |acc, r| rows[active[r]][c] * lambda[r] + acc)
            };
            g[c] - pulled
        });
        if dot(&dir[..k], &dir[..k]).sqrt() > 1e-12 {
            // The first constraint the move meets.
            let mut step = f64::INFINITY;
            let mut blocking = None;
            for i in 0..=m {
                if active[..na].contains(&i) {
                    continue;
                }
                let rate = product(&rows[i][..k], &dir[..k]);
                if rate > 1e-14 {
                    let room = (bounds[i] - product(&rows[i][..k], &z[..k])).max(0.0) / rate;
                    if room < step {
                        step = room;
                        blocking = Some(i);
                    }
                }
            }
            for c in 0..k {
                z[c] += dir[c] * step;
            }
            if na == ACTIVE_SET_MAX_COLUMNS {
                return None;
            }
            active[na] = blocking?;
            na += 1;
            continue;
        }
        match lambda[..na].iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1)) {
            Some((at, l)) if *l < -1e-12 => {
                active.copy_within(at + 1..na, at);
                na -= 1;
            }
            _ => return Some(z[k - 1].max(0.0)),
        }
    }
    None
}

/// The largest LP [`active_set_margin`] solves on the stack: constraints
/// (contacts and the margin's cap) and unknowns (W's null space and the
/// margin): up to 16 contacts (three fingers in V-grooved corners make 12).
const ACTIVE_SET_MAX_ROWS: usize = 17;
const ACTIVE_SET_MAX_COLUMNS: usize = 8;

/// Iterations [`active_set_margin`] takes at most.
const ACTIVE_SET_ITERATIONS: usize = 60;

/// The LP of [`closure_margin_n`] over W's null space (`null_basis`, m × k
/// orthonormal columns, k ≥ 2), solved on its vertices, where its optimum
/// is one point.
///
/// Behavior: with c = N y, 1ᵀc = 1 leaves y = y₀ + B t (B spanning the
/// directions that keep the sum), so the LP is max s over (t, s) in k
/// dimensions subject to c_i(t) ≥ s and s ≤ 1. Every choice of k of those
/// m + 1 constraints made tight is a candidate vertex; the best feasible
/// one is the optimum. It is returned only when it is the unique optimum:
/// exactly k constraints tight there and every one of their multipliers
/// positive. Otherwise (a degenerate vertex, an optimal edge or face,
/// whose interior point clarabel would return) `None`.
///
/// Returns: the margin (s*, at least 0) and c, as [`closure_margin_lp`];
/// `(0, [])` when no c balances with sum 1.
///
/// Performance: C(m + 1, k) solves of k × k systems, at most
/// [`MAX_VERTEX_SUBSETS`]; microseconds for the few contacts of a grasp,
/// against a clarabel setup and solve.
fn unique_vertex_margin(null_basis: &nalgebra::DMatrix<f64>) -> Option<(f64, Vec<f64>)> {
    use nalgebra::DVector;
    let (m, k) = null_basis.shape();
    if k < 2 || rfa_shared::stats::binomial(m + 1, k) > MAX_VERTEX_SUBSETS as f64 {
        return None;
    }
    let Some(lp) = NullSpaceLp::new(null_basis) else {
        // Every balance sums to zero: none with sum 1, as the LP finds.
        return Some((0.0, Vec::new()));
    };
    let (c0, d, rows, bounds) = (&lp.c0, &lp.d, &lp.a, &lp.b);
    let scale = c0.amax().max(1.0);
    let tol = 1e-10 * scale;
    let feasible = |x: &DVector<f64>| (rows * x - bounds).iter().all(|excess| *excess <= tol);
    let mut best: Option<(f64, DVector<f64>, Vec<usize>)> = None;
    let mut subset: Vec<usize> = (0..k).collect();
    loop {
        let a = rows.select_rows(subset.iter());
        let rhs = bounds.select_rows(subset.iter());
        if let Some(x) = a.lu().solve(&rhs) {
            let feasible = feasible(&x);
            let s = x[k - 1];
            if feasible && x.iter().all(|v| v.is_finite()) && best.as_ref().is_none_or(|(bs, _, _)| s > *bs + tol) {
                best = Some((s, x, subset.clone()));
            } else if feasible
                && best.as_ref().is_some_and(|(bs, bx, _)| (s - bs).abs() <= tol && (&x - bx).amax() > 1e-8 * scale)
            {
                // Another optimal vertex: an optimal edge, not one point.
                return None;
            }
        }
        if !next_subset(&mut subset, m + 1) {
            break;
        }
    }
    let (s, x, basis) = best?;
    // Exactly k constraints tight, ...
    let tight = (rows * &x - bounds).iter().filter(|excess| excess.abs() <= tol).count();
    if tight != k {
        return None;
    }
    // ... each with a positive multiplier: (0, …, 0, 1) = Σ λ_i a_i.
    let at = rows.select_rows(basis.iter()).transpose();
    let mut objective = DVector::zeros(k);
    objective[k - 1] = 1.0;
    let lambda = at.lu().solve(&objective)?;
    if lambda.iter().any(|l| *l <= 1e-9) {
        return None;
    }
    let t = x.rows(0, k - 1).into_owned();
    let c = c0 + d * t;
    Some((s.max(0.0), c.iter().copied().collect()))
}

/// The next r-subset of 0..n in lexicographic order; false after the last.
fn next_subset(subset: &mut [usize], n: usize) -> bool {
    let r = subset.len();
    let mut i = r;
    while i > 0 {
        i -= 1;
        if subset[i] < n - r + i {
            subset[i] += 1;
            for j in i + 1..r {
                subset[j] = subset[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

/// The LP of [`closure_margin_n`] by clarabel.
fn closure_margin_lp<W: Wrench>(w: &[W], m: usize, dim: usize) -> (f64, Vec<f64>) {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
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
    let Ok(mut solver) = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings) else { return (0.0, Vec::new()) };
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            (solver.solution.x[m].max(0.0), solver.solution.x[..m].to_vec())
        }
        _ => (0.0, Vec::new()),
    }
}

/// Smallest negative curvature form (1/mm) that counts as closed at second
/// order; a circle's constant distances give 0 up to noise far below it.
pub const MIN_CURVATURE_FORM_PER_MM: f64 = 1e-4;
/// The finger error (mm) at which a second-order grasp's sensitivity is
/// quoted: its pose error grows as the square root of the finger's error.
pub const SECOND_ORDER_QUOTE_MM: f64 = 0.1;

/// Certifies `fingers` on `part`.
///
/// Behavior: first-order closure by the LP of the module doc; when first
/// order leaves exactly one free motion and the contact forces balance
/// strictly (rank 2, s* > 0), the second-order test of Rimon and Burdick:
/// the gaps' second derivatives along that motion, weighted by the
/// balancing forces, must sum to a negative number (the motion makes the
/// fingers penetrate). Gaps are measured to the exact loops (arcs exact).
///
/// Returns the closure verdict and the quality numbers of the module doc.
/// Performance: one LP with (contacts + 1) variables, a 3×3 eigen-solve,
/// and for the second order 3 gap evaluations per finger.
pub fn certify(part: &PartModel, fingers: &[FingerPlan], radius_mm: f64) -> (Closure, GraspQuality) {
    let contacts = contact_forces(part, fingers, radius_mm);
    let (closure, quality, _) =
        certify_contacts(part, fingers, &contacts, radius_mm, moment_length_mm(part), true, true);
    (closure, quality)
}

/// The length (mm) that turns a wrench's moment into a force's units, so
/// that the wrench's three entries are alike in size: half the part's
/// larger extent, at least 1 mm. (A search finds it once for its many
/// closure tests.)
pub(crate) fn moment_length_mm(part: &PartModel) -> f64 {
    let (w_mm, h_mm) = part.size_mm();
    (w_mm.max(h_mm) / 2.0).max(1.0)
}

/// [`certify`] for the fingers' [`contact_forces`], found already, the
/// quality's sensitivity and ε only `with_quality` (a search that only
/// asks whether the part is held skips them); also the eigenvalues of the
/// planar wrenches' Gram matrix Σ w wᵀ (the squared singular values of W).
///
/// Without `explain` (a search's closure test, which keeps only grasps
/// that hold) a grasp that does not hold gets no reason, and two that
/// cannot hold skip the margin's LP: rank 3 with three contacts (W square
/// and, above the conditioning limit, invertible: only c = 0 balances)
/// and rank 3 below the conditioning limit; where the Gram matrix's
/// invariants show either ([`surely_never`]) the eigen-solve is skipped
/// too. The verdict is the same.
#[allow(clippy::type_complexity)]
fn certify_contacts(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    radius_mm: f64,
    length: f64,
    with_quality: bool,
    explain: bool,
) -> (Closure, GraspQuality, Vector3<f64>) {
    let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / fingers.len().max(1) as f64;
    // On the stack for the few contacts of a grasp (a search makes
    // hundreds of these tests).
    let mut on_stack = [Vector3::zeros(); 16];
    let on_heap;
    let w: &[Vector3<f64>] = if contacts.len() <= on_stack.len() {
        for (slot, (c, force)) in on_stack.iter_mut().zip(contacts) {
            *slot = unit_wrench(*c, *force, o, length);
        }
        &on_stack[..contacts.len()]
    } else {
        on_heap = wrenches(contacts, o, length);
        &on_heap
    };
    let mut gram = Matrix3::zeros();
    for wi in w {
        gram += wi * wi.transpose();
    }
    // A search's test (no reason wanted) of a grasp the bounds show can
    // never hold skips the eigen-solve: the verdict is the one it gives.
    if !explain && surely_never(&GramBounds::of(&gram), w.len()) {
        let closure = Closure { rank: 3, contacts: w.len(), ..Closure::default() };
        return (closure, GraspQuality::default(), Vector3::zeros());
    }
    // The eigenvectors serve only the second-order test (the free twist):
    // found there, by the same iteration, whose eigenvalues are these.
    let values = gram.symmetric_eigenvalues();
    let (mn, mx) = (values.min().max(0.0).sqrt(), values.max().max(0.0).sqrt());
    let ratio = if mx > 0.0 { mn / mx } else { 0.0 };
    let rank = values.iter().filter(|e| e.max(0.0).sqrt() > PLANAR_RANK_TOL * mx.max(1e-300)).count();
    // Never held (see the doc): rank 3 rules out the second order, and the
    // first needs the conditioning and, with three contacts, a null space
    // that a W conditioned that well does not have.
    let never = rank == 3 && (ratio <= MIN_SINGULAR_RATIO || w.len() == 3);
    // The weights serve only the second-order test (rank 2).
    let (margin, weights) =
        if rank >= 2 && (explain || !never) { closure_margin(w, rank == 2) } else { (0.0, Vec::new()) };
    let first_order = rank == 3 && margin > MIN_MARGIN && ratio > MIN_SINGULAR_RATIO;
    let mut curvature_form = 0.0;
    let mut free_twist = None;
    if !first_order && rank == 2 && margin > MIN_MARGIN {
        let eig = gram.symmetric_eigen();
        let imin = eig.eigenvalues.imin();
        let xi: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
        curvature_form = curvature_form_along(part, fingers, contacts, &weights, xi, o, length, radius_mm);
        free_twist = Some(xi);
    }
    let second_order = !first_order && free_twist.is_some() && curvature_form < -MIN_CURVATURE_FORM_PER_MM;
    let sensitivity = if !with_quality {
        // Not computed: 0, as the other quality numbers left out (a
        // number JSON carries, should the grasp be sent).
        0.0
    } else if first_order {
        sensitivity(part, fingers, contacts, &gram, o, length)
    } else if second_order {
        second_order_sensitivity(part, fingers, free_twist.unwrap_or_default(), o, length, curvature_form)
    } else {
        f64::INFINITY
    };
    let reason = if first_order || second_order || !explain {
        None
    } else if rank == 3 && margin > MIN_MARGIN {
        Some(format!(
            "not closed: the part is held only by nearly flat corners (conditioning {ratio:.4} < {MIN_SINGULAR_RATIO})"
        ))
    } else if rank == 2 && margin > MIN_MARGIN {
        Some(format!(
            "not closed: the {} contact forces leave one free motion and the curvature does not stop it (curvature form {curvature_form:.2e} /mm, needs < -{MIN_CURVATURE_FORM_PER_MM:e}; constant distances, as in a circular hole)",
            w.len()
        ))
    } else if rank < 3 {
        Some(format!("not closed: the {} contact forces leave {} free motion(s) of the part", w.len(), 3 - rank))
    } else {
        Some(format!("not closed: no strictly positive balance of the {} contact forces", w.len()))
    };
    let epsilon = if first_order && with_quality { ferrari_canny(w) } else { 0.0 };
    (
        Closure {
            first_order,
            rank,
            contacts: w.len(),
            reason,
            first_order_3d: false,
            rank_3d: 0,
            second_order,
            curvature_form_per_mm: if first_order { 0.0 } else { curvature_form },
        },
        GraspQuality {
            lp_margin: if first_order || second_order { margin } else { 0.0 },
            sensitivity_mm_per_mm: sensitivity,
            min_singular_ratio: ratio,
            epsilon,
            score: 0.0,
            convergent_region_mm: 0.0,
            convergent_region_z_mm: 0.0,
        },
        values,
    )
}

/// The part's motion for twist `xi` = (v_x, v_y, ω·L) about `o`, scaled so
/// that the fastest finger centre moves 1 mm per unit: the exponential
/// (a rotation about the instantaneous centre, or a translation), applied
/// inversely to the fingers: where finger centre `c` sits in the moved
/// part's frame after `t`.
fn finger_in_moved_part(
    xi: Vector3<f64>,
    o: Vector2<f64>,
    length: f64,
    fingers: &[FingerPlan],
) -> impl Fn(Point2<f64>, f64) -> Point2<f64> {
    let (v, omega) = (Vector2::new(xi.x, xi.y), xi.z / length);
    let speed = |c: &Point2<f64>| {
        let r = c.coords - o;
        (v + Vector2::new(-r.y, r.x) * omega).norm()
    };
    let fastest = fingers.iter().map(|f| speed(&f.centre_mm)).fold(0.0, f64::max).max(1e-300);
    let (v, omega) = (v / fastest, omega / fastest);
    move |c: Point2<f64>, t: f64| {
        if omega.abs() < 1e-12 {
            return c - v * t;
        }
        // Centre p0 where v + ω × (p0 − o) = 0.
        let p0 = Point2::from(o + Vector2::new(-v.y, v.x) / omega);
        let rot = nalgebra::Rotation2::new(-omega * t);
        p0 + rot * (c - p0)
    }
}

/// Rimon-Burdick's second-order form along the free twist `xi`: the
/// fingers' gap second derivatives (1/mm, per mm of the fastest finger's
/// motion), weighted by the balancing contact forces `weights`.
#[allow(clippy::too_many_arguments)]
fn curvature_form_along(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    weights: &[f64],
    xi: Vector3<f64>,
    o: Vector2<f64>,
    length: f64,
    radius_mm: f64,
) -> f64 {
    let moved = finger_in_moved_part(xi, o, length, fingers);
    let h = 0.01;
    let gap = |f: &FingerPlan, c: Point2<f64>| {
        part.loops.get(f.loop_index).map_or(f64::INFINITY, |l| l.distance_to_boundary_mm(&c)) - radius_mm
    };
    let (mut form, mut total) = (0.0, 0.0);
    for (k, (q, _)) in contacts.iter().enumerate() {
        // The contact belongs to the finger whose centre is nearest.
        let Some(f) = fingers.iter().min_by(|a, b| (q - a.centre_mm).norm().total_cmp(&(q - b.centre_mm).norm()))
        else {
            continue;
        };
        let lambda = weights.get(k).copied().unwrap_or(0.0).max(0.0);
        let g0 = gap(f, f.centre_mm);
        let second = (gap(f, moved(f.centre_mm, h)) + gap(f, moved(f.centre_mm, -h)) - 2.0 * g0) / (h * h);
        form += lambda * second;
        total += lambda;
    }
    if total > 0.0 {
        form / total
    } else {
        0.0
    }
}

/// A second-order grasp's outline displacement per mm of finger error,
/// quoted at [`SECOND_ORDER_QUOTE_MM`]: a finger that falls short by δ
/// frees the part along the free motion by about √(2δ/|form|).
fn second_order_sensitivity(
    part: &PartModel,
    fingers: &[FingerPlan],
    xi: Vector3<f64>,
    o: Vector2<f64>,
    length: f64,
    form: f64,
) -> f64 {
    let amplitude = (2.0 * SECOND_ORDER_QUOTE_MM / form.abs().max(1e-300)).sqrt();
    let moved = finger_in_moved_part(xi, o, length, fingers);
    let outline: Vec<Point2<f64>> = part.outer().map(|l| l.vertices_mm.clone()).unwrap_or_default();
    // The outline moves as the fingers do, relative to the part.
    let worst = outline.iter().map(|p| (moved(*p, amplitude) - p).norm()).fold(0.0, f64::max);
    worst / SECOND_ORDER_QUOTE_MM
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

/// 3-D closure of V-groove fingers (see the module doc): `(closed, rank)`.
/// `included_angle_rad` is the groove's. With `planar_second_order` (the
/// planar test found the part held by curvature) rank 5 suffices: the
/// flanks hold the three motions out of the plane at first order, and the
/// in-plane free motion is the planar one, held at second order.
pub fn certify_vgroove(
    part: &PartModel,
    fingers: &[FingerPlan],
    radius_mm: f64,
    included_angle_rad: f64,
    planar_second_order: bool,
) -> (bool, usize) {
    let contacts = contact_forces(part, fingers, radius_mm);
    vgroove_closed(part, fingers, &contacts, included_angle_rad, planar_second_order)
}

/// [`certify_vgroove`] for the planar contacts already found.
fn vgroove_closed(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    included_angle_rad: f64,
    planar_second_order: bool,
) -> (bool, usize) {
    let w = vgroove_wrenches(part, fingers, contacts, included_angle_rad);
    if w.is_empty() {
        return (false, 0);
    }
    // Rank 6, or 5 when the plane holds at second order.
    let min_rank = if planar_second_order { 5 } else { 6 };
    let (margin, _, rank) = closure_margin_ranked(&w, VGROOVE_RANK_TOL, min_rank, false);
    (rank >= min_rank && margin > MIN_MARGIN, rank)
}

/// The 6-D unit wrenches of the V-groove contacts of the planar
/// `contacts` (two each: top, then bottom), about the fingers' centroid.
fn vgroove_wrenches(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    included_angle_rad: f64,
) -> Vec<Vec<f64>> {
    let length = moment_length_mm(part);
    let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / fingers.len().max(1) as f64;
    let beta = included_angle_rad / 2.0;
    let half_t = part.thickness_mm / 2.0;
    let mut w: Vec<Vec<f64>> = Vec::new();
    for &(p, f) in contacts {
        for side in [1.0, -1.0] {
            // The top corner meets the upper flank, which pushes it down.
            let n = nalgebra::Vector3::new(f.x * beta.sin(), f.y * beta.sin(), -side * beta.cos());
            let r = nalgebra::Vector3::new(p.x - o.x, p.y - o.y, side * half_t);
            let m = r.cross(&n) / length;
            w.push(vec![n.x, n.y, n.z, m.x, m.y, m.z]);
        }
    }
    w
}

/// [`vgroove_closed`] from the planar result, without the 6-D LP.
///
/// Behavior: each planar contact (p, f) gives two V-groove contacts, top
/// and bottom, whose wrenches share their in-plane rows (f sin β, the
/// moment about z: sin β times the planar wrench) and have opposite
/// out-of-plane rows o (the force along z and the moments about x and
/// y). Pairing each top weight with its bottom one by the orthogonal
/// (c_top ± c_bot) / √2, W is √2 times blockdiag(P, O) (P = sin β times
/// the planar W, O the o's as columns), so
/// - W's singular values are √2 times P's and O's together: the rank is
///   theirs, counted against the largest of all;
/// - with σ = c_top + c_bot and δ = c_top − c_bot, the LP asks P σ = 0,
///   O δ = 0, Σσ = 1 and σ_i − |δ_i| ≥ 2s; δ = 0 is always allowed and
///   never worse, so the 6-D margin is half the planar margin
///   (`planar_margin`), which [`certify_contacts`] has found.
///
/// Returns `None` (the caller solves the 6-D LP) when P's rank at the
/// V-groove threshold is not the planar one (`planar_rank`, at
/// [`PLANAR_RANK_TOL`]): the planar margin was then sought in another
/// null space.
///
/// Performance: two 3 × 3 symmetric eigen-solves (a 3 × m SVD for a
/// block they leave undecided), against a 6 × 2m QR, its 2m × 2m Q and
/// an LP in 2m − 5 variables.
#[allow(clippy::too_many_arguments)]
fn vgroove_from_plane(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    included_angle_rad: f64,
    planar_second_order: bool,
    planar_rank: usize,
    planar_margin: f64,
    planar_gram: &Vector3<f64>,
    length: f64,
) -> Option<(bool, usize)> {
    if contacts.is_empty() {
        return Some((false, 0));
    }
    let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / fingers.len().max(1) as f64;
    let (sin, cos) = (included_angle_rad / 2.0).sin_cos();
    let half_t = part.thickness_mm / 2.0;
    let in_plane =
        |(p, f): &(Point2<f64>, Vector2<f64>)| Vector3::new(f.x, f.y, cross2(p.coords - o, *f) / length) * sin;
    // The top contact's out-of-plane rows (the bottom's are their negatives).
    let out_of_plane = |(p, f): &(Point2<f64>, Vector2<f64>)| {
        let n = Vector3::new(f.x * sin, f.y * sin, -cos);
        let r = Vector3::new(p.x - o.x, p.y - o.y, half_t);
        let m = r.cross(&n) / length;
        Vector3::new(n.z, m.x, m.y)
    };
    // Each block's squared singular values are its 3 × 3 Gram matrix's
    // eigenvalues, exact to ε λ_max: enough to see that all three clear the
    // threshold by far (σ / σ_max ≥ 10⁻⁵, against 10⁻⁹); the block's SVD
    // counts them where not (its columns made only then).
    let out_matrix = contacts.iter().map(out_of_plane).fold(Matrix3::zeros(), |g, c| g + c * c.transpose());
    // P is sin β times the planar W: its Gram matrix sin² β times W's.
    let in_gram = planar_gram * (sin * sin);
    // Both blocks clear by the bounds alone (the largest squared singular
    // value at most the larger of P's and the out-of-plane trace; twice
    // the threshold): ranks 3 and 3, as the eigenvalues below would find.
    let top_bound = in_gram.max().max(out_matrix.trace()).max(1e-300);
    let rank = if in_gram.min() >= GRAM_CLEAR_RATIO * top_bound
        && GramBounds::of(&out_matrix).min_at_least(2.0 * GRAM_CLEAR_RATIO * top_bound)
    {
        if planar_rank != 3 {
            return None;
        }
        6
    } else {
        let out_gram = out_matrix.symmetric_eigenvalues();
        let top_squared = in_gram.max().max(out_gram.max()).max(1e-300);
        let top = top_squared.sqrt();
        let rank_of = |column: &dyn Fn(&(Point2<f64>, Vector2<f64>)) -> Vector3<f64>, gram: &Vector3<f64>| {
            if gram.min() >= GRAM_CLEAR_RATIO * top_squared {
                3
            } else {
                let cols: Vec<Vector3<f64>> = contacts.iter().map(column).collect();
                let values = nalgebra::Matrix3xX::from_columns(&cols).singular_values();
                values.iter().filter(|x| **x > VGROOVE_RANK_TOL * top).count()
            }
        };
        let in_rank = rank_of(&in_plane, &in_gram);
        if in_rank != planar_rank {
            return None;
        }
        in_rank + rank_of(&out_of_plane, &out_gram)
    };
    let min_rank = if planar_second_order { 5 } else { 6 };
    Some((rank >= min_rank && planar_margin / 2.0 > MIN_MARGIN, rank))
}

/// The whole certification of a planned grasp: [`certify`] in the plane,
/// then, if the plane holds, [`certify_vgroove`] for the V-groove contacts
/// (`closure.first_order_3d`, `closure.rank_3d`; false and 0 when the plane
/// already fails).
pub fn certify_grasp(
    part: &PartModel,
    fingers: &[FingerPlan],
    radius_mm: f64,
    included_angle_rad: f64,
) -> (Closure, GraspQuality) {
    certify_grasp_with(part, fingers, radius_mm, included_angle_rad, true)
}

/// Whether [`certify_grasp`] finds the part held in the plane and in 3-D,
/// without the quality numbers.
pub fn holds(part: &PartModel, fingers: &[FingerPlan], radius_mm: f64, included_angle_rad: f64) -> bool {
    let closure = certify_grasp_with(part, fingers, radius_mm, included_angle_rad, false).0;
    closure.holds() && closure.first_order_3d
}

/// [`certify_grasp`], the quality numbers (sensitivity, Ferrari-Canny ε)
/// only `with_quality` (else 0).
pub fn certify_grasp_with(
    part: &PartModel,
    fingers: &[FingerPlan],
    radius_mm: f64,
    included_angle_rad: f64,
    with_quality: bool,
) -> (Closure, GraspQuality) {
    let contacts = contact_forces(part, fingers, radius_mm);
    let length_mm = moment_length_mm(part);
    certify_grasp_given(part, fingers, &contacts, radius_mm, included_angle_rad, length_mm, with_quality, true)
}

/// [`certify_grasp_with`] for the fingers' [`contact_forces`], found
/// already (see [`merged_contacts`]), `length_mm` the part's
/// [`moment_length_mm`]; without `explain` a grasp that does not hold gets
/// no reason (see `certify_contacts`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn certify_grasp_given(
    part: &PartModel,
    fingers: &[FingerPlan],
    contacts: &[(Point2<f64>, Vector2<f64>)],
    radius_mm: f64,
    included_angle_rad: f64,
    length_mm: f64,
    with_quality: bool,
    explain: bool,
) -> (Closure, GraspQuality) {
    let (mut closure, quality, planar_gram) =
        certify_contacts(part, fingers, contacts, radius_mm, length_mm, with_quality, explain);
    if closure.holds() {
        let (closed, rank) = vgroove_from_plane(
            part,
            fingers,
            contacts,
            included_angle_rad,
            closure.second_order,
            closure.rank,
            quality.lp_margin,
            &planar_gram,
            length_mm,
        )
        .unwrap_or_else(|| vgroove_closed(part, fingers, contacts, included_angle_rad, closure.second_order));
        closure.first_order_3d = closed;
        closure.rank_3d = rank;
    }
    (closure, quality)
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn an_element_surely_apart_from_a_finger_has_no_contact_with_it() {
        // The shortcut may only skip elements whose gap is over the contact
        // tolerance; centres are drawn near the tolerance's edge (a finger
        // radius away, give or take a few micrometres) as well as anywhere.
        use crate::curve::Element;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let (mut apart, mut near_edge_apart, mut kept) = (0, 0, 0);
        for n in 0..200_000 {
            let a = Point2::new(rng.gen_range(-100.0..100.0), rng.gen_range(-100.0..100.0));
            let e = if n % 2 == 0 {
                Element::Line { a, b: a + Vector2::new(rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0)) }
            } else {
                Element::Arc {
                    centre: a,
                    radius: rng.gen_range(0.5..40.0),
                    start_rad: rng.gen_range(-3.2..3.2),
                    sweep_rad: rng.gen_range(-6.2..6.2),
                }
            };
            let r = [0.0, 1.0, 3.0, rng.gen_range(0.0..10.0)][n % 4];
            let (s, q) = e.closest(&Point2::new(rng.gen_range(-150.0..150.0), rng.gen_range(-150.0..150.0)));
            // A centre at about `r` from the element's closest point, along
            // the element's normal there, or anywhere.
            let normal = {
                let t = e.tangent(s);
                Vector2::new(-t.y, t.x) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 }
            };
            let off = r + [0.0, 1e-6, -1e-6, 2e-6, 3e-6, 1e-5][rng.gen_range(0..6)] * rng.gen_range(0.5..1.5);
            let c = if n % 3 == 0 {
                Point2::new(rng.gen_range(-150.0..150.0), rng.gen_range(-150.0..150.0))
            } else {
                q + normal * off
            };
            let gap = {
                let (_, q) = e.closest(&c);
                ((q - c).norm() - r).abs()
            };
            if surely_apart(&e, c, r) {
                apart += 1;
                near_edge_apart += usize::from(gap < 1e-5);
                assert!(gap > 1e-6, "{e:?}, centre {c:?}, radius {r}: called apart at a gap of {gap:e} mm");
            } else {
                kept += 1;
            }
        }
        assert!(
            apart > 50_000 && near_edge_apart > 1_000 && kept > 50_000,
            "{apart} apart ({near_edge_apart} near the edge), {kept} kept"
        );
    }

    /// `m` random wrenches of `dim` entries (the last one closing a
    /// positive sum of the others when `balanced`) and W's null space (m ×
    /// its dimension, orthonormal columns), as `closure_margin_ranked` finds
    /// it ([`rank_and_null_space`]).
    fn random_wrenches(
        rng: &mut rand_chacha::ChaCha8Rng,
        dim: usize,
        m: usize,
        balanced: bool,
    ) -> (Vec<Vec<f64>>, nalgebra::DMatrix<f64>) {
        let mut w: Vec<Vec<f64>> = (0..m).map(|_| (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect()).collect();
        if balanced {
            let c: Vec<f64> = (0..m).map(|_| rng.gen_range(0.1..1.0)).collect();
            for row in 0..dim {
                let sum: f64 = (0..m - 1).map(|k| c[k] * w[k][row]).sum();
                w[m - 1][row] = -sum / c[m - 1];
            }
        }
        let (_, basis) = rank_and_null_space(&w, dim, 1e-9).unwrap();
        (w, basis)
    }

    /// Random planar contact sets that hold in the plane (balanced with
    /// positive weights; some of three contacts whose normals meet in one
    /// point, rank 2), at random groove angles and at the flat limit
    /// (included angle π, where the flanks cannot hold the part out of the
    /// plane): the V-groove verdict and rank from the plane equal the 6-D
    /// LP's, both verdicts occur, and the shortcut answers nearly always.
    #[test]
    fn the_vgroove_verdict_from_the_plane_is_the_6d_lps() {
        let part = PartModel::from_loops(
            "square",
            1.5,
            vec![rfa_shared::part::PartLoop::new(
                rfa_shared::part::LoopKind::Outer,
                false,
                vec![Point2::new(0.0, 0.0), Point2::new(100.0, 0.0), Point2::new(100.0, 80.0), Point2::new(0.0, 80.0)],
            )],
        )
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let (mut compared, mut closed, mut open, mut second_order, mut tried, mut unanswered) = (0, 0, 0, 0, 0, 0);
        while compared < 300 && tried < 20_000 {
            tried += 1;
            let concurrent = tried % 3 == 0;
            let m = if concurrent { 3 } else { rng.gen_range(3..=6) };
            let centre = Point2::new(rng.gen_range(30.0..70.0), rng.gen_range(25.0..55.0));
            let contacts: Vec<(Point2<f64>, Vector2<f64>)> = (0..m)
                .map(|_| {
                    let p = Point2::new(rng.gen_range(0.0..100.0), rng.gen_range(0.0..80.0));
                    // Concurrent: every force along the line to one point.
                    let f = if concurrent {
                        (centre - p).normalize() * if rng.gen_bool(0.5) { 1.0 } else { -1.0 }
                    } else {
                        let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
                        Vector2::new(a.cos(), a.sin())
                    };
                    (p, f)
                })
                .collect();
            let fingers: Vec<FingerPlan> = contacts
                .iter()
                .map(|(p, _)| FingerPlan {
                    centre_mm: *p,
                    contacts_mm: Vec::new(),
                    approach: Vector2::zeros(),
                    loop_index: 0,
                    height_mm: 0.0,
                })
                .collect();
            let length = moment_length_mm(&part);
            let o = fingers.iter().map(|f| f.centre_mm.coords).sum::<Vector2<f64>>() / m as f64;
            let planar = wrenches(&contacts, o, length);
            let (margin, _, rank) = closure_margin_ranked(&planar, PLANAR_RANK_TOL, 0, false);
            let gram = planar.iter().fold(Matrix3::zeros(), |g, w| g + w * w.transpose()).symmetric_eigenvalues();
            if rank < 2 || margin <= MIN_MARGIN {
                continue;
            }
            let angle = if compared % 4 == 0 { std::f64::consts::PI } else { rng.gen_range(0.3..2.5) };
            let planar_second_order = rank == 2;
            let Some(from_plane) =
                vgroove_from_plane(&part, &fingers, &contacts, angle, planar_second_order, rank, margin, &gram, length)
            else {
                unanswered += 1;
                continue;
            };
            let by_lp = vgroove_closed(&part, &fingers, &contacts, angle, planar_second_order);
            assert_eq!(from_plane, by_lp, "contacts {contacts:?}, angle {angle}, planar rank {rank}, margin {margin}");
            // The shortcut's margin: the 6-D LP's is half the planar one.
            let (margin_3d, _, _) =
                closure_margin_ranked(&vgroove_wrenches(&part, &fingers, &contacts, angle), VGROOVE_RANK_TOL, 0, false);
            assert!(
                (margin_3d - margin / 2.0).abs() < 1e-9,
                "6-D margin {margin_3d} against half the planar {margin}: contacts {contacts:?}, angle {angle}"
            );
            compared += 1;
            second_order += planar_second_order as usize;
            if by_lp.0 {
                closed += 1;
            } else {
                open += 1;
            }
        }
        assert!(
            compared == 300 && closed > 50 && open > 20 && second_order > 20 && unanswered * 20 < compared,
            "{compared} compared of {tried}: {closed} closed, {open} not, {second_order} at second order, {unanswered} unanswered"
        );
    }

    /// Random planar wrench sets of 3 to 8 contacts, many nearly
    /// degenerate (one or two directions scaled down by up to 10⁻⁹): the
    /// Gram bounds hold against the eigenvalues, and where the bounds call
    /// a set never held the eigenvalues say the same (rank 3, and three
    /// contacts or a conditioning at most the limit); they decide three
    /// quarters of the sets of rank 3 and more than three contacts whose
    /// conditioning is below half the limit (the rest have two small
    /// eigenvalues, where the determinant is not trusted).
    #[test]
    fn the_gram_bounds_hold_and_agree_with_the_eigenvalues() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
        let (mut decided, mut ill) = (0, 0);
        for trial in 0..20_000 {
            let m = rng.gen_range(3..=8);
            let squash: [f64; 3] = std::array::from_fn(|k| {
                if trial % 3 != 0 && k < 1 + trial % 2 {
                    10f64.powf(-rng.gen_range(0.0..9.0))
                } else {
                    1.0
                }
            });
            let turn = nalgebra::Rotation3::from_euler_angles(rng.gen(), rng.gen(), rng.gen());
            let w: Vec<Vector3<f64>> = (0..m)
                .map(|_| {
                    let v = Vector3::from_fn(|k, _| rng.gen_range(-1.0..1.0) * squash[k]);
                    turn * v * 10f64.powf(rng.gen_range(-3.0..3.0))
                })
                .collect();
            let gram = w.iter().fold(Matrix3::zeros(), |g, wi| g + wi * wi.transpose());
            let values = gram.symmetric_eigenvalues();
            let (a, c) = (values.min().max(0.0), values.max());
            let bounds = GramBounds::of(&gram);
            for ratio in [1e-12, 1e-6, 1e-4, 4e-4, 1e-2, 0.5] {
                if bounds.ratio_at_least(ratio) {
                    assert!(a >= ratio * c * (1.0 - 1e-9), "{gram}: a / c = {} < {ratio}", a / c);
                }
                if bounds.ratio_at_most(ratio) {
                    assert!(a <= ratio * c * (1.0 + 1e-9) + 1e-15 * c, "{gram}: a / c = {} > {ratio}", a / c);
                }
                if bounds.min_at_least(ratio * c) {
                    assert!(a >= ratio * c * (1.0 - 1e-9), "{gram}: a = {a} < {}", ratio * c);
                }
            }
            let sigma_ratio = (a / c).sqrt();
            let rank = values.iter().filter(|e| e.max(0.0).sqrt() > PLANAR_RANK_TOL * c.sqrt()).count();
            let never = rank == 3 && (sigma_ratio <= MIN_SINGULAR_RATIO || m == 3);
            let called = surely_never(&bounds, m);
            if called {
                assert!(never, "{gram}: called never held, rank {rank}, ratio {sigma_ratio}, {m} contacts");
            }
            if rank == 3 && m > 3 && sigma_ratio < MIN_SINGULAR_RATIO / 2.0 && sigma_ratio > 1e-5 {
                ill += 1;
                decided += called as usize;
            }
        }
        assert!(ill > 1000 && decided * 4 > ill * 3, "{decided} decided of {ill} clearly ill-conditioned of rank 3");
    }

    /// Random wrench sets with null spaces of two to four dimensions (some
    /// balancing with positive weights): where the vertex LP answers, its
    /// margin equals clarabel's and its weights balance; it answers most.
    #[test]
    fn the_vertex_lp_answers_as_clarabel_where_its_optimum_is_one_point() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut answered, mut positive, mut total) = (0, 0, 0);
        for trial in 0..400 {
            let dim = if trial % 2 == 0 { 3 } else { 6 };
            let extra = 2 + trial % 3;
            let m = dim + extra;
            let (w, basis) = random_wrenches(&mut rng, dim, m, trial % 4 < 2);
            assert_eq!(basis.ncols(), extra, "trial {trial}");
            total += 1;
            let Some((margin, weights)) = unique_vertex_margin(&basis) else { continue };
            answered += 1;
            let (lp, lp_weights) = closure_margin_lp(&w, m, dim);
            assert!((margin - lp).abs() < 1e-6, "trial {trial}: vertices {margin} vs clarabel {lp}");
            if margin > 0.0 {
                positive += 1;
                // The optimum is one point: clarabel's too.
                let apart = weights.iter().zip(&lp_weights).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                assert!(apart < 1e-5, "trial {trial}: weights {weights:?} vs clarabel's {lp_weights:?}");
                let sum: f64 = weights.iter().sum();
                assert!((sum - 1.0).abs() < 1e-9, "trial {trial}: weights sum to {sum}");
                for row in 0..dim {
                    let r: f64 = w.iter().zip(&weights).map(|(wi, c)| wi[row] * c).sum();
                    assert!(r.abs() < 1e-9, "trial {trial}: the weights leave {r} in row {row}");
                }
            }
        }
        assert!(answered * 10 > total * 8 && positive > 100, "{answered} of {total} answered, {positive} positive");
    }

    /// Random wrench sets with null spaces of two to six dimensions: the
    /// active-set margin equals clarabel's wherever it answers, and it
    /// answers nearly all.
    #[test]
    fn the_active_set_margin_is_clarabels() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let (mut answered, mut positive) = (0, 0);
        let trials = 400;
        for trial in 0..trials {
            let dim = if trial % 2 == 0 { 3 } else { 6 };
            let m = dim + 2 + trial % 5;
            let (w, basis) = random_wrenches(&mut rng, dim, m, trial % 4 < 2);
            let Some(margin) = active_set_margin(&basis) else { continue };
            answered += 1;
            let (lp, _) = closure_margin_lp(&w, m, dim);
            assert!((margin - lp).abs() < 1e-6, "trial {trial}: active set {margin} vs clarabel {lp}");
            positive += (margin > MIN_MARGIN) as usize;
        }
        assert!(
            answered * 100 >= trials * 98 && positive > 100,
            "{answered} of {trials} answered, {positive} positive"
        );
    }

    /// The active-set method as it was first written, on heap matrices
    /// (nalgebra's products and Cholesky): the reference the stack version
    /// must reproduce.
    fn heap_active_set_margin(null_basis: &nalgebra::DMatrix<f64>) -> Option<f64> {
        use nalgebra::DVector;
        let (m, k) = null_basis.shape();
        let Some(lp) = NullSpaceLp::new(null_basis) else { return Some(0.0) };
        let (rows, bounds) = (&lp.a, &lp.b);
        let scale = lp.c0.amax().max(1.0);
        let tol = 1e-12 * scale;
        let mut z = DVector::zeros(k);
        z[k - 1] = lp.c0.min().min(1.0);
        let mut active: Vec<usize> =
            (0..=m).filter(|&i| (rows.row(i).dot(&z.transpose()) - bounds[i]).abs() <= tol).take(1).collect();
        let mut g = DVector::zeros(k);
        g[k - 1] = 1.0;
        for _ in 0..ACTIVE_SET_ITERATIONS {
            let a = rows.select_rows(active.iter());
            // g = Aᵀλ + d, d off the active rows: λ by least squares.
            let gram = &a * a.transpose();
            let lambda =
                if active.is_empty() { DVector::zeros(0) } else { gram.cholesky().map(|ch| ch.solve(&(&a * &g)))? };
            let dir = &g - a.transpose() * &lambda;
            if dir.norm() > 1e-12 {
                // The first constraint the move meets.
                let (rates, at) = (rows * &dir, rows * &z);
                let mut step = f64::INFINITY;
                let mut blocking = None;
                for i in 0..=m {
                    if active.contains(&i) {
                        continue;
                    }
                    let rate = rates[i];
                    if rate > 1e-14 {
                        let room = (bounds[i] - at[i]).max(0.0) / rate;
                        if room < step {
                            step = room;
                            blocking = Some(i);
                        }
                    }
                }
                z += &dir * step;
                active.push(blocking?);
                continue;
            }
            match lambda.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1)) {
                Some((at, l)) if *l < -1e-12 => {
                    active.remove(at);
                }
                _ => return Some(z[k - 1].max(0.0)),
            }
        }
        None
    }

    /// Random wrench sets with null spaces of two to five dimensions, many
    /// nearly degenerate: the stack version's margin is the heap version's
    /// to the bit (nalgebra's products of matrices this small sum in index
    /// order, as it does).
    #[test]
    fn the_active_set_margin_on_the_stack_is_the_heaps_to_the_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let mut compared = 0;
        for trial in 0..2000 {
            let dim = if trial % 2 == 0 { 3 } else { 6 };
            let m = dim + 2 + trial % 4;
            let (_, basis) = random_wrenches(&mut rng, dim, m, trial % 4 < 2);
            let (stack, heap) = (active_set_margin(&basis), heap_active_set_margin(&basis));
            assert_eq!(stack.map(f64::to_bits), heap.map(f64::to_bits), "trial {trial}: {stack:?} vs {heap:?}");
            compared += stack.is_some() as usize;
        }
        assert!(compared > 1900, "{compared} compared");
    }

    /// Random wrench sets with a one-dimensional null space: the direct
    /// margin and weights equal the LP's (clarabel to its tolerance).
    #[test]
    fn a_single_balance_is_computed_as_the_lp_would() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut feasible, mut infeasible) = (0, 0);
        for trial in 0..400 {
            let dim = if trial % 2 == 0 { 3 } else { 6 };
            // dim + 1 wrenches in general position have one balance up to
            // scale; every other pair of trials builds one that balances
            // with positive weights (the last wrench closes a positive sum).
            let mut w: Vec<Vec<f64>> =
                (0..=dim).map(|_| (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect()).collect();
            if trial % 4 < 2 {
                let c: Vec<f64> = (0..=dim).map(|_| rng.gen_range(0.1..1.0)).collect();
                for row in 0..dim {
                    let sum: f64 = (0..dim).map(|k| c[k] * w[k][row]).sum();
                    w[dim][row] = -sum / c[dim];
                }
            }
            let (direct, weights) = closure_margin_n(&w, 1e-9, true);
            let (lp, _) = closure_margin_lp(&w, w.len(), dim);
            assert!((direct - lp).abs() < 1e-6, "trial {trial}: direct {direct} vs LP {lp}");
            if direct > 0.0 {
                feasible += 1;
                for row in 0..dim {
                    let sum: f64 = w.iter().zip(&weights).map(|(wi, c)| wi[row] * c).sum();
                    assert!(sum.abs() < 1e-9, "trial {trial}: the weights leave {sum} in row {row}");
                }
            } else {
                infeasible += 1;
            }
        }
        assert!(feasible > 100 && infeasible > 100, "{feasible} feasible, {infeasible} not");
    }
}
