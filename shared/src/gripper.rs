//! Gripper kinematics shared by the solver (which plans for it) and the
//! simulator (which moves it): how each finger travels.
//!
//! ## Entry points
//! - [`jaw_layout`]: the seed's parallel jaw for three planned fingers:
//!   which pair shares a jaw, and the jaws' axis.
//! - [`jaw_balances`]: whether the jaw's push balances at the planned
//!   contacts (the seed's step 3 for the jaw's one motion), from the part's
//!   [`balance_rays`] ([`positive_null_rays`] of its contact wrenches).
//! - [`approaches_converge`]: Section 2.4's test of the approach
//!   directions (each finger lengthens, or shortens, a side).

use crate::msg::{FingerPlan, GraspMode};
use nalgebra::{Point2, Vector2};

/// A finger must press into each of its contacts by at least this cosine
/// (at most about 70° off the contact's normal): a finger that nearly slides
/// along an edge does not wedge into a corner against friction, and must
/// start far back (its start clearance over this cosine) to clear the edge.
pub const MIN_PUSH_COS: f64 = 0.35;

/// The seed's parallel jaw for three planned fingers: which two share a
/// jaw and the axis the jaws move along.
#[derive(Debug, Clone, PartialEq)]
pub struct JawLayout {
    /// Each finger's approach (part frame): the pair's fingers along −axis,
    /// the third along +axis (inside-out; the reverse outside-in).
    pub approaches: Vec<Vector2<f64>>,
    /// The two fingers on one jaw.
    pub pair: [usize; 2],
    /// Unit axis from the pair's jaw towards the third finger's (part frame).
    pub axis: Vector2<f64>,
    /// The least cosine between a finger's approach and the direction to
    /// one of its contacts: how squarely the worst contact is pressed.
    pub least_push_cos: f64,
}

/// The parallel jaw for three planned fingers (part frame): two fingers
/// on one jaw, the third on the other, both jaws moving along one axis,
/// apart for inside-out grasps and together for outside-in (the seed's
/// Section 3 gripper).
///
/// Behavior: the pair side by side across its jaw, the axis normal to
/// their line (the seed's gripper), closest pair first: the first layout
/// that presses every finger into each of its contacts by at least
/// [`MIN_PUSH_COS`], moves the third finger away from (inside-out; towards,
/// outside-in) a finger of the pair (Section 2.4), and balances at the
/// planned contacts ([`jaw_balances`]: the jaw stops there). Oblique
/// layouts (the pair's line not square to the axis) are not tried: pressing
/// and balancing at the plan does not make the jaw converge to it, and
/// the solver has no convergent-region walk for the jaw yet.
///
/// Returns the layout, or the reason of the layout that came closest.
///
/// # Errors
/// [`Unreachable::JawCount`] for other than three fingers;
/// [`Unreachable::JawUnbalanced`] when a layout presses every contact but
/// does not balance; else the closest layout's [`Unreachable::SlidesPastContact`]
/// or [`Unreachable::NoSideChanges`].
///
/// Performance: the part's balance rays once, then three layouts.
pub fn jaw_layout(fingers: &[FingerPlan], mode: GraspMode) -> Result<JawLayout, Unreachable> {
    if fingers.len() != 3 {
        return Err(Unreachable::JawCount { fingers: fingers.len() });
    }
    let c: Vec<Point2<f64>> = fingers.iter().map(|f| f.centre_mm).collect();
    let sign = mode.sign();
    // The part's balances at the planned contacts (they do not depend on
    // the layout), and each contact's finger and direction.
    let rays = balance_rays(fingers);
    let located = located_contacts(fingers);
    let contacts: Vec<(usize, Vector2<f64>)> = located.iter().map(|(f, _, t)| (*f, *t)).collect();
    let contact_mm: Vec<Point2<f64>> = located.iter().map(|(_, q, _)| *q).collect();
    let mut pairs = [(0usize, 1usize, 2usize), (1, 2, 0), (0, 2, 1)];
    pairs.sort_by(|x, y| (c[x.0] - c[x.1]).norm().total_cmp(&(c[y.0] - c[y.1]).norm()));
    let square = pairs.iter().map(|&(a1, a2, b)| {
        let e = (c[a2] - c[a1]).try_normalize(1e-12).unwrap_or_default();
        let m = Vector2::new(-e.y, e.x);
        (a1, a2, b, if m.dot(&(c[b] - c[a1])) < 0.0 { -m } else { m })
    });
    // The layout of (a1, a2 | b) along m, or why not, with how close it came.
    let try_layout = |(a1, a2, b, m): (usize, usize, usize, Vector2<f64>)| -> Result<JawLayout, (f64, Unreachable)> {
        // The third finger moves along sign·m: away from the pair (inside-out)
        // or towards it (outside-in) when m points from the pair towards it.
        if !(m.dot(&(c[b] - c[a1])) > 1e-9 || m.dot(&(c[b] - c[a2])) > 1e-9) {
            let reason = Unreachable::NoSideChanges { centre_mm: c[b], approach: m * sign, mode };
            return Err((f64::NEG_INFINITY, reason));
        }
        let mut dirs = vec![-m * sign; 3];
        dirs[b] = m * sign;
        let (least, worst) = contacts
            .iter()
            .enumerate()
            .map(|(k, (f, t))| (t.dot(&dirs[*f]), k))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .unwrap_or((f64::NEG_INFINITY, 0));
        if least < MIN_PUSH_COS {
            let f = contacts.get(worst).map(|(f, _)| *f).unwrap_or(b);
            let contact = contact_mm.get(worst).copied().unwrap_or(c[f]);
            let reason =
                Unreachable::SlidesPastContact { centre_mm: c[f], contact_mm: contact, approach: dirs[f], cos: least };
            return Err((least, reason));
        }
        if !some_ray_loads_the_jaw(&rays, &contacts, &dirs) {
            return Err((f64::INFINITY, Unreachable::JawUnbalanced { pair: [a1, a2], axis: m }));
        }
        Ok(JawLayout { approaches: dirs, pair: [a1, a2], axis: m, least_push_cos: least })
    };
    let mut closest: Option<(f64, Unreachable)> = None;
    let mut keep_closest = |(how_close, reason): (f64, Unreachable)| {
        if closest.as_ref().is_none_or(|(c, _)| how_close > *c) {
            closest = Some((how_close, reason));
        }
    };
    for candidate in square {
        match try_layout(candidate) {
            Ok(layout) => return Ok(layout),
            Err(why) => keep_closest(why),
        }
    }
    Err(closest.map(|(_, reason)| reason).unwrap_or(Unreachable::JawCount { fingers: fingers.len() }))
}

/// Whether the jaw's push finds a balance at the planned contacts: normal
/// forces λ ≥ 0, frictionless, that hold the free part (forces and torque
/// sum to zero) and load the jaw (Σ λ (a·t) > 0 with t the direction from
/// a finger to its contact and a its approach): then opening (closing) the
/// jaw cannot move the part at first order, and the planned contacts are
/// where the jaw stops. The seed's step-3 test for one motion of the
/// rigid jaw.
///
/// Behavior: the part's balances form a cone of forces generated by its
/// extreme rays ([`balance_rays`]); the jaw is balanced when one of them
/// loads it.
pub fn jaw_balances(fingers: &[FingerPlan], approaches: &[Vector2<f64>]) -> bool {
    some_ray_loads_the_jaw(&balance_rays(fingers), &contact_directions(fingers), approaches)
}

/// Whether one of the part's balance `rays` (forces per contact of
/// `contacts`: finger, direction to the contact) loads fingers moving along
/// `approaches`: Σ λ (a·t) > 0.
fn some_ray_loads_the_jaw(rays: &[Vec<f64>], contacts: &[(usize, Vector2<f64>)], approaches: &[Vector2<f64>]) -> bool {
    rays.iter().any(|r| r.iter().zip(contacts).map(|(l, (f, t))| l * approaches[*f].dot(t)).sum::<f64>() > 1e-9)
}

/// Each planned contact's finger and unit direction from the finger's
/// centre to the contact, in the fingers' order (a contact at its centre
/// has no direction and is left out).
fn contact_directions(fingers: &[FingerPlan]) -> Vec<(usize, Vector2<f64>)> {
    located_contacts(fingers).into_iter().map(|(f, _, t)| (f, t)).collect()
}

/// [`contact_directions`] with each contact's point (mm).
fn located_contacts(fingers: &[FingerPlan]) -> Vec<(usize, Point2<f64>, Vector2<f64>)> {
    fingers
        .iter()
        .enumerate()
        .flat_map(|(i, f)| {
            f.contacts_mm.iter().filter_map(move |q| (q - f.centre_mm).try_normalize(1e-12).map(|t| (i, *q, t)))
        })
        .collect()
}

/// The extreme rays of the free part's balances at the planned contacts:
/// normal forces λ ≥ 0 (one per contact of [`contact_directions`]), not all
/// zero, whose forces and torque on the part sum to zero. Every balance is
/// a non-negative sum of them.
///
/// Behavior: an extreme ray is supported on at most four contacts (the
/// balance has three rows); every support of two to four contacts whose
/// balance is one ray, positive on all of them, is one.
///
/// Performance: at most 56 supports for six contacts, a 3 × 4 null space
/// each; once per grasp.
pub fn balance_rays(fingers: &[FingerPlan]) -> Vec<Vec<f64>> {
    let contacts: Vec<(Point2<f64>, Vector2<f64>)> =
        located_contacts(fingers).into_iter().map(|(_, q, t)| (q, t)).collect();
    let k = contacts.len();
    if k == 0 {
        return Vec::new();
    }
    let o = contacts.iter().fold(Vector2::zeros(), |s, (p, _)| s + p.coords) / k as f64;
    let size = contacts.iter().map(|(p, _)| (p.coords - o).norm()).fold(1.0, f64::max);
    // A contact's force on the part is along its t (finger to contact);
    // torques about the contacts' centroid, over their size.
    let columns: Vec<[f64; 3]> = contacts
        .iter()
        .map(|(q, t)| {
            let r = q.coords - o;
            [t.x, t.y, (r.x * t.y - r.y * t.x) / size]
        })
        .collect();
    positive_null_rays(&columns)
}

/// The extreme rays of {λ ≥ 0 : Σ λ_c w_c = 0} for columns w_c in R³ (a
/// planar wrench or motion each): every non-negative combination of the
/// columns that sums to zero is a non-negative sum of these.
///
/// Behavior: an extreme ray is supported on at most four columns (three
/// rows); every support of two to four columns whose null space is one
/// ray, positive on all of them, gives one (unit largest entry).
///
/// Performance: up to 2¹⁶ supports (more than 16 columns: none), a small
/// symmetric eigenproblem each; 56 for six columns.
pub fn positive_null_rays(columns: &[[f64; 3]]) -> Vec<Vec<f64>> {
    let k = columns.len();
    if !(2..=16).contains(&k) {
        return Vec::new();
    }
    let mut rays: Vec<Vec<f64>> = Vec::new();
    for mask in 1u32..(1 << k) {
        let n = mask.count_ones() as usize;
        if !(2..=4).contains(&n) {
            continue;
        }
        let support: Vec<usize> = (0..k).filter(|i| mask & (1 << i) != 0).collect();
        // The null space of the 3 × n block W: one ray if it has
        // dimension 1, spanned by WᵀW's eigenvector of eigenvalue 0.
        let w = nalgebra::DMatrix::from_fn(3, n, |r, j| columns[support[j]][r]);
        let eigen = nalgebra::SymmetricEigen::new(w.transpose() * &w);
        let largest = eigen.eigenvalues.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        let zero: Vec<usize> = (0..n).filter(|&e| eigen.eigenvalues[e].abs() <= 1e-12 * largest.max(1e-300)).collect();
        let [null] = zero[..] else { continue };
        let mut ray: Vec<f64> = (0..n).map(|j| eigen.eigenvectors[(j, null)]).collect();
        if ray.iter().sum::<f64>() < 0.0 {
            ray.iter_mut().for_each(|x| *x = -*x);
        }
        let scale = ray.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if ray.iter().all(|x| *x > 1e-9 * scale) {
            let mut full = vec![0.0; k];
            for (j, &c) in support.iter().enumerate() {
                full[c] = ray[j] / scale;
            }
            rays.push(full);
        }
    }
    rays
}

/// Why a finger cannot reach its planned contacts the way the gripper
/// moves it (Section 2.4 of the seed). The message names the finger and the
/// direction, in mm.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Unreachable {
    /// Moving along `approach` the finger at `centre_mm` moves away from no
    /// other finger (inside-out; towards none, outside-in).
    #[error(
        "unreachable: moving along ({:.3}, {:.3}) the finger at ({:.2}, {:.2}) mm {} no other finger (Section 2.4)",
        .approach.x, .approach.y, .centre_mm.x, .centre_mm.y,
        direction_word(.mode)
    )]
    NoSideChanges { centre_mm: Point2<f64>, approach: Vector2<f64>, mode: GraspMode },
    /// Moving along `approach` the finger at `centre_mm` slides past its
    /// contact at `contact_mm` (`cos` below [`MIN_PUSH_COS`]).
    #[error(
        "unreachable: moving along ({:.3}, {:.3}) the finger at ({:.2}, {:.2}) mm does not press into its contact at ({:.2}, {:.2}) mm (cos {:.2} < {MIN_PUSH_COS})",
        .approach.x, .approach.y, .centre_mm.x, .centre_mm.y, .contact_mm.x, .contact_mm.y, .cos
    )]
    SlidesPastContact { centre_mm: Point2<f64>, contact_mm: Point2<f64>, approach: Vector2<f64>, cos: f64 },
    /// Moving the jaws along `axis` with `pair` on one jaw presses every
    /// contact, but no contact forces balance the part there: the jaw
    /// pushes it off the planned contacts.
    #[error("unreachable: with fingers {} and {} on one jaw and the jaws along ({:.3}, {:.3}), no contact forces hold the part at the planned contacts: the jaw pushes it off them", .pair[0], .pair[1], .axis.x, .axis.y)]
    JawUnbalanced { pair: [usize; 2], axis: Vector2<f64> },
    /// The seed's parallel jaw carries three fingers.
    #[error("unreachable: a parallel jaw carries 3 fingers, not {fingers}")]
    JawCount { fingers: usize },
}

fn direction_word(mode: &GraspMode) -> &'static str {
    match mode {
        GraspMode::InsideOut => "moves away from",
        GraspMode::OutsideIn => "moves towards",
    }
}

/// Section 2.4 of the seed: moving along its approach vector, each finger
/// must move away from at least one other finger (inside-out; towards one,
/// outside-in), so that the lengths it maximises (minimises) grow (shrink)
/// as it goes.
///
/// # Errors
/// [`Unreachable::NoSideChanges`] for the first finger that does not.
pub fn approaches_converge(
    centres: &[Point2<f64>],
    approaches: &[Vector2<f64>],
    mode: GraspMode,
) -> Result<(), Unreachable> {
    let sign = mode.sign();
    for (i, (c, a)) in centres.iter().zip(approaches).enumerate() {
        let grows = centres.iter().enumerate().any(|(j, q)| j != i && sign * a.dot(&(c - q)) > 1e-9);
        if !grows {
            return Err(Unreachable::NoSideChanges { centre_mm: *c, approach: *a, mode });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finger(centre: [f64; 2], contacts: &[[f64; 2]]) -> FingerPlan {
        FingerPlan {
            centre_mm: Point2::new(centre[0], centre[1]),
            contacts_mm: contacts.iter().map(|q| Point2::new(q[0], q[1])).collect(),
            approach: Vector2::x(),
            loop_index: 0,
            height_mm: 0.0,
        }
    }

    /// Three fingers of radius 3 wedged in corners of a hexagonal cut-out
    /// (circumradius 40 mm, flat top and bottom): the two bottom corners
    /// and the top left one.
    fn wedged_in_a_hexagon() -> Vec<FingerPlan> {
        let corner = |k: usize| {
            let t = std::f64::consts::FRAC_PI_3 * (k % 6) as f64;
            Point2::new(40.0 * t.cos(), 40.0 * t.sin())
        };
        [4usize, 5, 2]
            .iter()
            .map(|&k| {
                let (p, a, b) = (corner(k), corner(k + 1), corner(k + 5));
                let (u, v): (Vector2<f64>, Vector2<f64>) = ((a - p).normalize(), (b - p).normalize());
                // The centre at distance 3 from both edges, on the bisector.
                let half: f64 = u.angle(&v) / 2.0;
                let centre = p + (u + v).normalize() * (3.0 / half.sin());
                let foot = |e: Vector2<f64>| p + e * (centre - p).dot(&e);
                let (qa, qb) = (foot(u), foot(v));
                finger([centre.x, centre.y], &[[qa.x, qa.y], [qb.x, qb.y]])
            })
            .collect()
    }

    #[test]
    fn the_jaw_layout_is_square_to_the_closest_pair_and_balances_where_every_finger_wedges() {
        let fingers = wedged_in_a_hexagon();
        let layout = jaw_layout(&fingers, GraspMode::InsideOut).unwrap();
        // The bottom two fingers are the closest pair; the jaws open along y.
        assert_eq!(layout.pair, [0, 1]);
        assert!((layout.axis - Vector2::y()).norm() < 1e-9, "{layout:?}");
        assert!(jaw_balances(&fingers, &layout.approaches));
        assert!(layout.least_push_cos >= MIN_PUSH_COS);
        // Closing instead of opening pulls every finger off its corner.
        let closing: Vec<Vector2<f64>> = layout.approaches.iter().map(|a| -a).collect();
        assert!(!jaw_balances(&fingers, &closing));
    }

    #[test]
    fn a_jaw_that_presses_every_contact_but_finds_no_balance_is_refused_with_why() {
        // A cut-out's bottom edge (y = 0) under two fingers, a slanted top
        // edge over the third: the jaw opening along y presses all three,
        // but the slanted contact's sideways force has nothing against it.
        let t = 0.3f64;
        let fingers = vec![
            finger([30.0, 3.0], &[[30.0, 0.0]]),
            finger([70.0, 3.0], &[[70.0, 0.0]]),
            finger([50.0, 57.0], &[[50.0 + 3.0 * t.sin(), 57.0 + 3.0 * t.cos()]]),
        ];
        let up = vec![-Vector2::y(), -Vector2::y(), Vector2::y()];
        assert!(!jaw_balances(&fingers, &up));
        let e = jaw_layout(&fingers, GraspMode::InsideOut).unwrap_err();
        assert!(matches!(e, Unreachable::JawUnbalanced { pair: [0, 1], .. }), "{e}");
        assert!(e.to_string().contains("no contact forces hold the part"), "{e}");
        // The top edge level: the same jaw balances (the part is free along
        // x, which the grasp's certification, not the jaw, refuses).
        let mut level = fingers.clone();
        level[2] = finger([50.0, 57.0], &[[50.0, 60.0]]);
        assert!(jaw_balances(&level, &up));
        assert!(jaw_layout(&level, GraspMode::InsideOut).is_ok());
    }

    #[test]
    fn outside_in_the_jaws_close_on_the_part_from_both_sides() {
        // Two fingers over a part's top edge (y = 60), one under its bottom
        // edge (y = 0): the pair's jaw moves down, the other up.
        let fingers = vec![
            finger([30.0, 63.0], &[[30.0, 60.0]]),
            finger([70.0, 63.0], &[[70.0, 60.0]]),
            finger([50.0, -3.0], &[[50.0, 0.0]]),
        ];
        let layout = jaw_layout(&fingers, GraspMode::OutsideIn).unwrap();
        assert_eq!(layout.pair, [0, 1]);
        assert!((layout.approaches[0] + Vector2::y()).norm() < 1e-12, "{layout:?}");
        assert!((layout.approaches[2] - Vector2::y()).norm() < 1e-12, "{layout:?}");
        assert!(approaches_converge(
            &[Point2::new(30.0, 63.0), Point2::new(70.0, 63.0), Point2::new(50.0, -3.0)],
            &layout.approaches,
            GraspMode::OutsideIn
        )
        .is_ok());
        // Inside-out the same fingers would move away from the part's edges.
        assert!(jaw_layout(&fingers, GraspMode::InsideOut).is_err());
    }

    #[test]
    fn approaches_must_move_each_finger_away_from_another() {
        let c = [Point2::new(0.0, 0.0), Point2::new(10.0, 0.0), Point2::new(5.0, 8.0)];
        // Inside-out, each finger moving away from the triangle's centre: fine.
        let g = Point2::new(5.0, 8.0 / 3.0);
        let out: Vec<Vector2<f64>> = c.iter().map(|p| (p - g).normalize()).collect();
        assert!(approaches_converge(&c, &out, GraspMode::InsideOut).is_ok());
        // The same directions close the fingers' lengths outside-in? No: they open them.
        assert!(approaches_converge(&c, &out, GraspMode::OutsideIn).is_err());
        let inward: Vec<Vector2<f64>> = out.iter().map(|a| -a).collect();
        assert!(approaches_converge(&c, &inward, GraspMode::OutsideIn).is_ok());
        // A finger moving towards both others, inside-out, is named.
        let mut bad = out.clone();
        bad[2] = Vector2::new(0.0, -1.0);
        let e = approaches_converge(&c, &bad, GraspMode::InsideOut).unwrap_err().to_string();
        assert!(e.contains("(5.00, 8.00)") && e.contains("Section 2.4"), "{e}");
    }
}
