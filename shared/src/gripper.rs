//! Gripper kinematics shared by the solver (which plans for it) and the
//! simulator (which moves it): how each finger travels.
//!
//! ## Entry points
//! - [`jaw_layout`]: the seed's parallel jaw for three planned fingers.
//! - [`pushes_into_contacts`]: whether a finger moving along a direction
//!   presses into every one of its planned contacts.

use crate::msg::{FingerPlan, GraspMode};
use nalgebra::{Point2, Vector2};

/// A finger must press into each of its contacts by at least this cosine
/// (at most about 70° off the contact's normal): a finger that nearly slides
/// along an edge does not wedge into a corner against friction, and must
/// start far back (its start clearance over this cosine) to clear the edge.
pub const MIN_PUSH_COS: f64 = 0.35;

/// The parallel jaw for three planned finger centres (part frame): the two
/// closest fingers share one jaw, the third is on the other; both jaws move
/// along the normal of the pair's line, apart for inside-out grasps and
/// together for outside-in. Returns each finger's approach and the pair.
///
/// Returns `None` for other than three fingers.
pub fn jaw_layout(c: &[Point2<f64>], mode: GraspMode) -> Option<(Vec<Vector2<f64>>, [usize; 2])> {
    if c.len() != 3 {
        return None;
    }
    let sides = [(0usize, 1usize, 2usize), (1, 2, 0), (0, 2, 1)];
    let (a1, a2, b) = *sides.iter().min_by(|x, y| (c[x.0] - c[x.1]).norm().total_cmp(&(c[y.0] - c[y.1]).norm()))?;
    let e = (c[a2] - c[a1]).try_normalize(1e-12)?;
    let mut m = Vector2::new(-e.y, e.x);
    if m.dot(&(c[b] - c[a1])) < 0.0 {
        m = -m;
    }
    let opening = mode.sign();
    let mut dirs = vec![Vector2::zeros(); 3];
    dirs[b] = m * opening;
    dirs[a1] = -m * opening;
    dirs[a2] = -m * opening;
    Some((dirs, [a1, a2]))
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

/// Whether a finger moving along `approach` presses into each of its
/// planned contacts (by at least [`MIN_PUSH_COS`]).
///
/// # Errors
/// [`Unreachable::SlidesPastContact`] for the first contact it slides past.
pub fn pushes_into_contacts(f: &FingerPlan, approach: &Vector2<f64>) -> Result<(), Unreachable> {
    for q in &f.contacts_mm {
        let to_contact = (q - f.centre_mm).try_normalize(1e-12).unwrap_or(Vector2::zeros());
        let push = to_contact.dot(approach);
        if push < MIN_PUSH_COS {
            return Err(Unreachable::SlidesPastContact {
                centre_mm: f.centre_mm,
                contact_mm: *q,
                approach: *approach,
                cos: push,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
