//! Whether a grasp will locate its part within a tolerance, and, when it
//! will not, why in a person's words and what to change.
//!
//! The sequencer refuses a job up front with this diagnosis and `rfa solve`
//! prints it; both check every suggestion by solving it (the callers own
//! the solving: the sequencer over the bus, the CLI in process).
//!
//! ## Entry points
//! - [`verdict`]`(grasp, tolerance_mm)`: locates or not, from the grasp's
//!   prediction.
//! - [`explain`]`(part, grasp, request, tolerance_mm)`: why a grasp does not
//!   locate: fingers on fillets, closure at second order only, the predicted
//!   error against the tolerance, what limits it.
//! - [`alternatives`]`(part, request, grasp)`: the changes worth solving
//!   (finger radius, mode, gripper kinematics), each with the setting it
//!   changes; [`summarize_checks`] turns the checked ones into a sentence.

use crate::msg::{Grasp, GraspMode, SolveRequest};
use crate::part::{LoopPiece, PartModel};
use nalgebra::Point2;

/// What a grasp's prediction says against a tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// The predicted 99 % outline error is within the tolerance.
    Locates { error_p99_mm: f64 },
    /// It is not.
    DoesNotLocate { error_p99_mm: f64 },
    /// The grasp carries no prediction (a request without one).
    Unknown,
}

/// Judges `grasp` against `tolerance_mm` by its predicted 99 % error.
pub fn verdict(grasp: &Grasp, tolerance_mm: f64) -> Verdict {
    match &grasp.prediction {
        None => Verdict::Unknown,
        Some(p) if p.error_p99_mm <= tolerance_mm => Verdict::Locates { error_p99_mm: p.error_p99_mm },
        Some(p) => Verdict::DoesNotLocate { error_p99_mm: p.error_p99_mm },
    }
}

/// The fillet (arc piece) of loop `li` that `q` lies on, if any: its radius (mm).
fn fillet_at(part: &PartModel, li: usize, q: &Point2<f64>) -> Option<f64> {
    let lp = part.loops.get(li)?;
    lp.pieces().into_iter().find_map(|p| match p {
        LoopPiece::Arc { centre_mm, radius_mm, start_rad, sweep_rad } => {
            let w = q - centre_mm;
            let on_circle = (w.norm() - radius_mm).abs() < 1e-4;
            let d = ((w.y.atan2(w.x) - start_rad) * sweep_rad.signum()).rem_euclid(std::f64::consts::TAU);
            (on_circle && d <= sweep_rad.abs() + 1e-9).then_some(radius_mm)
        }
        LoopPiece::Line(..) => None,
    })
}

/// The largest fillet radius (mm) any finger of `grasp` rests on.
pub fn largest_fillet_touched(part: &PartModel, grasp: &Grasp) -> Option<f64> {
    grasp
        .fingers
        .iter()
        .flat_map(|f| f.contacts_mm.iter().filter_map(|q| fillet_at(part, f.loop_index, q)))
        .reduce(f64::max)
}

/// Why `grasp` does not locate `part` within `tolerance_mm`, in words.
pub fn explain(part: &PartModel, grasp: &Grasp, req: &SolveRequest, tolerance_mm: f64) -> String {
    let mut loops: Vec<usize> = grasp.fingers.iter().map(|f| f.loop_index).collect();
    loops.dedup();
    let loops = loops.iter().map(|l| l.to_string()).collect::<Vec<_>>().join(", ");
    let n = grasp.fingers.len();
    let mut s = format!(
        "part {} ({}, loop {loops}, grasp rank {}, perimeter {:.1} mm): ",
        part.id,
        match grasp.mode {
            GraspMode::InsideOut => "inside-out",
            GraspMode::OutsideIn => "outside-in",
        },
        grasp.rank,
        grasp.perimeter_mm
    );
    let Some(p) = &grasp.prediction else {
        return s + "no prediction";
    };
    let smooth: Vec<usize> = (0..n).filter(|&i| grasp.fingers[i].contacts_mm.len() < 2).collect();
    let fillets: Vec<(usize, f64)> = smooth
        .iter()
        .filter_map(|&i| {
            let f = &grasp.fingers[i];
            f.contacts_mm.iter().find_map(|q| fillet_at(part, f.loop_index, q)).map(|r| (i, r))
        })
        .collect();
    if p.wedged_fingers == n {
        s += "every finger wedges in a corner; ";
    } else if !fillets.is_empty() {
        let radii: Vec<String> = fillets.iter().map(|(i, r)| format!("finger {i} on R {r:.1} mm")).collect();
        s += &format!(
            "{} of {n} fingers wedge in a corner; the others rest on fillets ({}) larger than the {:.1} mm finger, so they cannot reach the corners' two edges; ",
            p.wedged_fingers,
            radii.join(", "),
            req.finger_radius_mm
        );
    } else {
        s += &format!("{} of {n} fingers wedge in a corner, the others rest on single edges; ", p.wedged_fingers);
    }
    if grasp.closure.second_order && !grasp.closure.first_order {
        s += "the grasp is held only at second order (by the curvature of the edges); ";
    }
    s += &format!(
        "predicted 99 % error {:.3} mm against a tolerance of {tolerance_mm} mm (planned end state in {:.0} % of grasps)",
        p.error_p99_mm,
        p.planned_probability * 100.0
    );
    if let Some(first) = p.limits.first() {
        s += &format!("; mostly: {first}");
    }
    s
}

/// A change to a request worth solving, and the setting it changes.
#[derive(Debug, Clone)]
pub struct Alternative {
    /// The setting, as a user writes it: `gripper.finger_radius_mm = 6.5`.
    pub setting: String,
    pub request: SolveRequest,
}

/// The changes worth trying for `req` when `grasp` (its best, if any)
/// does not locate: a finger larger than the fillets it rests on (so it
/// wedges in the corner's two edges), a thinner finger, the other mode,
/// the other gripper kinematics.
pub fn alternatives(part: &PartModel, req: &SolveRequest, grasp: Option<&Grasp>) -> Vec<Alternative> {
    let mut out = Vec::new();
    let radius = |r: f64, out: &mut Vec<Alternative>| {
        let r = (r * 10.0).round() / 10.0;
        if r > 0.0
            && (r - req.finger_radius_mm).abs() > 0.05
            && !out.iter().any(|a: &Alternative| a.request.finger_radius_mm == r)
        {
            let mut request = req.clone();
            request.finger_radius_mm = r;
            out.push(Alternative { setting: format!("gripper.finger_radius_mm = {r}"), request });
        }
    };
    // Every fillet of the grasped loops, not only the ones touched: a
    // finger larger than all of them wedges in every corner.
    let want = match req.mode {
        GraspMode::InsideOut => crate::part::LoopKind::Hole,
        GraspMode::OutsideIn => crate::part::LoopKind::Outer,
    };
    let largest = part
        .loops
        .iter()
        .filter(|l| l.kind == want && l.graspable)
        .flat_map(|l| l.arcs.iter().filter(|a| a.edge_count < l.vertices_mm.len()).map(|a| a.radius_mm))
        .reduce(f64::max)
        .or_else(|| grasp.and_then(|g| largest_fillet_touched(part, g)));
    if let Some(r) = largest.map(|r| r * 1.2 + 0.5).filter(|r| *r > req.finger_radius_mm) {
        radius(r, &mut out);
    }
    radius(req.finger_radius_mm / 2.0, &mut out);
    let mut other_mode = req.clone();
    other_mode.mode = match req.mode {
        GraspMode::InsideOut => GraspMode::OutsideIn,
        GraspMode::OutsideIn => GraspMode::InsideOut,
    };
    out.push(Alternative {
        setting: format!(
            "mode = \"{}\" in the job",
            match other_mode.mode {
                GraspMode::InsideOut => "inside-out",
                GraspMode::OutsideIn => "outside-in",
            }
        ),
        request: other_mode,
    });
    let mut other_gripper = req.clone();
    other_gripper.gripper = match req.gripper {
        crate::grasp_settings::GripperKinematics::Independent => crate::grasp_settings::GripperKinematics::ParallelJaw,
        crate::grasp_settings::GripperKinematics::ParallelJaw => crate::grasp_settings::GripperKinematics::Independent,
    };
    out.push(Alternative {
        setting: format!(
            "gripper.kinematics = \"{}\"",
            match other_gripper.gripper {
                crate::grasp_settings::GripperKinematics::Independent => "independent",
                crate::grasp_settings::GripperKinematics::ParallelJaw => "parallel-jaw",
            }
        ),
        request: other_gripper,
    });
    out
}

/// What solving an alternative gave: its best grasp's predicted 99 %
/// error (mm), no grasp, or the solve's error `E` (whatever the caller's
/// solve returns: the solver's own, or a request's over the bus).
#[derive(Debug, Clone, PartialEq)]
pub enum Solved<E> {
    Predicted { error_p99_mm: f64 },
    NoGrasp,
    Failed(E),
}

impl<E> Solved<E> {
    /// The outcome of a solve that returned `grasps`, best first.
    pub fn best_of(grasps: &[Grasp]) -> Self {
        match grasps.first().and_then(|g| g.prediction.as_ref()) {
            Some(p) => Solved::Predicted { error_p99_mm: p.error_p99_mm },
            None => Solved::NoGrasp,
        }
    }
}

/// One alternative, solved.
pub type Checked<E> = (Alternative, Solved<E>);

/// The checked alternatives in a sentence: which would work (predicted 99 %
/// error within `tolerance_mm`), which were tried without success (a
/// failed solve by the first clause of its error's text).
pub fn summarize_checks<E: std::fmt::Display>(checked: &[Checked<E>], tolerance_mm: f64) -> String {
    let works: Vec<String> = checked
        .iter()
        .filter_map(|(a, r)| match r {
            Solved::Predicted { error_p99_mm: e } if *e <= tolerance_mm => {
                Some(format!("{} (predicted 99 % error {e:.3} mm)", a.setting))
            }
            _ => None,
        })
        .collect();
    let fails: Vec<String> = checked
        .iter()
        .filter_map(|(a, r)| match r {
            Solved::Predicted { error_p99_mm: e } if *e <= tolerance_mm => None,
            Solved::Predicted { error_p99_mm: e } => Some(format!("{} ({e:.3} mm)", a.setting)),
            Solved::NoGrasp => Some(format!("{} (no grasp)", a.setting)),
            Solved::Failed(why) => {
                let why = why.to_string();
                Some(format!("{} (no grasp: {})", a.setting, why.split(';').next().unwrap_or(&why)))
            }
        })
        .collect();
    let mut s = if works.is_empty() {
        "no change tried locates it".to_string()
    } else {
        format!("would locate it (checked by solving): {}", works.join("; "))
    };
    if !fails.is_empty() {
        s += &format!("; tried without success: {}", fails.join("; "));
    }
    s
}
