//! The pipeline both solvers share: what they may be asked
//! ([`SolveError`]), which loops they grasp ([`grasped_curves`]), the
//! candidate filter of Algorithm 1's step 4 ([`CandidateFilter`]), and the
//! steps after the search ([`finish`]): certification, convergent region,
//! prediction and ranking.
//!
//! ## Entry points
//! - [`grasped_curves`]`(part, request)`: the centre curves of the loops a
//!   request grasps. Errors: a loop too tight for the finger, nothing
//!   graspable.
//! - [`CandidateFilter`]: step 4 (steep sheets, colliding or collinear
//!   fingers), fed tuple by tuple by a search.
//! - [`finish`]`(part, request, curves, search)`: ranked, certified grasps
//!   from a search's candidates. Cost: one certification per candidate
//!   until `max_results` hold, one convergent-region walk per grasp kept.

use crate::curve::{CentreCurve, OffsetError};
use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector2, Vector3};
use rfa_shared::config::GripperKinematics;
use rfa_shared::msg::{
    Closure, FingerPlan, Grasp, GraspMode, GraspOrder, GraspQuality, Metrics, RejectedGrasp, Searched, SolveRequest,
};
use rfa_shared::part::{LoopKind, PartModel};
use std::time::Instant;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    #[error("fingers = {0}: the exact solver handles 3 fingers, Algorithm 1 3 to 6 (algorithm = \"brute\", rfa solve --algorithm brute)")]
    FingerCount(usize),
    #[error("spacing_mm = {0} must be positive and at least 0.01 mm")]
    Spacing(f64),
    #[error("finger_radius_mm = {0} must be >= 0")]
    Radius(f64),
    #[error("part {part} has no graspable {what}; mark one graspable = true in its descriptor")]
    NothingToGrasp { part: String, what: &'static str },
    #[error("{samples} samples at spacing {spacing_mm} mm exceed the brute-force limit of {limit}; raise spacing_mm")]
    TooManySamples { samples: usize, spacing_mm: f64, limit: usize },
    #[error("the exact solver: {features} corners and curve elements exceed its limit of {limit}; simplify the graspable loops (exact arcs instead of many short edges), mark fewer loops graspable, or use algorithm = \"brute\" with a coarser spacing_mm")]
    TooManyFeatures { features: usize, limit: usize },
    #[error(transparent)]
    Offset(#[from] OffsetError),
    #[error("no {mode} grasp found for part {part}: no triple satisfies Algorithm 1 (try another criterion or loop)")]
    NoSolution { part: String, mode: String },
    #[error("{0}")]
    Unsupported(String),
    /// Every certified candidate was rejected; `why` gives the best
    /// candidate's reason and how many others failed each way.
    #[error("part {part}: none of the {candidates} best candidates (the best of perimeter {best_perimeter_mm:.3} mm) is a grasp: {why}; mark other loops graspable, use another criterion, or, with algorithm = \"brute\" on smooth edges, use the exact solver (samples never sit exactly where the contact normals meet)")]
    NoneClosed { part: String, candidates: usize, best_perimeter_mm: f64, why: String },
    #[error("part {part}: every held grasp has a convergent region below min_convergent_region_mm = {required_mm} mm (the largest is {largest_mm:.3} mm); lower it, reduce the positioning error, or mark other loops graspable")]
    NoneConvergent { part: String, largest_mm: f64, required_mm: f64 },
    #[error("part {part}: the sheet ({thickness_mm} mm) is not thinner than the fingers' grooves (groove_height_mm = {groove_height_mm}); use fingers with higher grooves (gripper.groove_height_mm)")]
    SheetTooThick { part: String, thickness_mm: f64, groove_height_mm: f64 },
    /// An error source the prediction cannot use: not finite, negative, or
    /// beyond any grasp's scale.
    #[error("errors.{field} = {value}: {why} (the request's error sources come from cell.toml's [gripper] and [sim], or the job's)")]
    ErrorSource { field: String, value: f64, why: &'static str },
}

/// The largest spread (mm, or mrad for angles) an error source may have: a
/// metre is beyond any sheet part and its gripper; far above it the
/// prediction's squares overflow.
pub const MAX_ERROR_SPREAD: f64 = 1000.0;

/// Checks that `e`'s spreads, friction, force and stiffness are numbers the
/// prediction can use.
///
/// # Errors
/// [`SolveError::ErrorSource`] naming the first spread not in [0,
/// [`MAX_ERROR_SPREAD`]] (NaN included), or a force or stiffness not a
/// finite number above 0.
pub fn check_error_sources(e: &rfa_shared::grasp_settings::ErrorSources) -> Result<(), SolveError> {
    let spread = "must be a number from 0 to 1000 (mm or mrad): a metre is beyond any grasp's scale";
    if let Some((axis, value)) = e.start_std.first_outside(MAX_ERROR_SPREAD) {
        return Err(SolveError::ErrorSource { field: format!("start_std.{axis}"), value, why: spread });
    }
    let spreads = [
        ("start_clearance_mm", e.start_clearance_mm),
        ("finger_position_std_mm", e.finger_position_std_mm),
        ("lock_repeatability_mm", e.lock_repeatability_mm),
        ("finger_height_std_mm", e.finger_height_std_mm),
        ("finger_tilt_std_mrad", e.finger_tilt_std_mrad),
        ("jaw_play_std_mm", e.jaw_play_std_mm),
        ("edge_squareness_std_mm", e.edge_squareness_std_mm),
        ("edge_offset_std_mm", e.edge_offset_std_mm),
        ("edge_waviness_mm", e.edge_waviness_mm),
        ("edge_waviness_wavelength_mm", e.edge_waviness_wavelength_mm),
        ("friction_coefficient", e.friction_coefficient),
    ];
    // As `PoseErrorStd::first_outside`: NaN fails both comparisons.
    if let Some((field, value)) = spreads.into_iter().find(|(_, v)| !(*v >= 0.0 && *v <= MAX_ERROR_SPREAD)) {
        return Err(SolveError::ErrorSource { field: field.to_string(), value, why: spread });
    }
    for (field, value) in [("lock_force_n", e.lock_force_n), ("finger_stiffness_n_per_mm", e.finger_stiffness_n_per_mm)]
    {
        if !(value.is_finite() && value > 0.0) {
            return Err(SolveError::ErrorSource {
                field: field.to_string(),
                value,
                why: "must be a finite number above 0",
            });
        }
    }
    Ok(())
}

#[derive(Debug, Clone)]
pub struct SolveStats {
    /// What the search ran over (samples, or corners and curve elements).
    pub searched: Searched,
    pub solutions_found: usize,
    pub compute_time_s: f64,
    /// Largest-perimeter candidates discarded by step 4, with reasons.
    pub rejected: Vec<RejectedGrasp>,
}

impl SolveStats {
    /// The wire reply of a solve of `part`: its grasps and these stats.
    pub fn into_reply(self, part: &PartModel, grasps: Vec<rfa_shared::msg::Grasp>) -> rfa_shared::msg::SolveReply {
        rfa_shared::msg::SolveReply {
            part: part.id.clone(),
            part_version: part.version,
            grasps,
            rejected: self.rejected,
            searched: self.searched,
            solutions_found: self.solutions_found,
            compute_time_s: self.compute_time_s,
        }
    }
}

/// Resolution (mm) of the convergent region's walk along the curves.
pub const CONVERGENCE_STEP_MM: f64 = 0.05;

/// How many rejected candidates are kept for display.
pub const REJECTED_KEPT: usize = 10;

/// Why a candidate on a too steep sheet is rejected.
const UNREACHABLE_STEEP: &str =
    "unreachable: the sheet meets the fingers there at half the groove's included angle or more";

/// How many candidates (best perimeter first) are certified at most.
pub const MAX_CERTIFIED: usize = 5000;

/// The curves of finger centres of the loops `req` grasps: the holes
/// inside-out, the outline outside-in, those marked graspable (shared by
/// both solvers and their certification's convergent region).
///
/// Errors: a loop too tight for the finger; nothing graspable.
pub fn grasped_curves(part: &PartModel, req: &SolveRequest) -> Result<Vec<CentreCurve>, SolveError> {
    let want = match req.mode {
        GraspMode::InsideOut => LoopKind::Hole,
        GraspMode::OutsideIn => LoopKind::Outer,
    };
    let mut curves = Vec::new();
    for (li, lp) in part.loops.iter().enumerate() {
        if lp.kind == want && lp.graspable {
            curves.push(CentreCurve::build(lp, li, req.finger_radius_mm)?);
        }
    }
    if curves.is_empty() {
        let what = match req.mode {
            GraspMode::InsideOut => "hole",
            GraspMode::OutsideIn => "outline",
        };
        return Err(SolveError::NothingToGrasp { part: part.id.to_string(), what });
    }
    Ok(curves)
}

/// The sheet must fit the grooves (both solvers).
pub(crate) fn check_sheet(part: &PartModel, req: &SolveRequest) -> Result<(), SolveError> {
    if req.groove_height_mm > 0.0 && part.thickness_mm >= req.groove_height_mm {
        return Err(SolveError::SheetTooThick {
            part: part.id.to_string(),
            thickness_mm: part.thickness_mm,
            groove_height_mm: req.groove_height_mm,
        });
    }
    Ok(())
}

/// Step 4 shared by the solvers: a triple that passed step 3 is kept, or
/// rejected with its reason (unreachable on a steep sheet, fingers that
/// collide, collinear fingers).
pub(crate) struct CandidateFilter<'a> {
    part: &'a PartModel,
    min_sep: f64,
    min_height: f64,
    steep_limit_rad: f64,
    found: Vec<(f64, Vec<usize>)>,
    rejected: Vec<(f64, Vec<usize>, &'static str)>,
}

impl<'a> CandidateFilter<'a> {
    pub(crate) fn new(part: &'a PartModel, req: &SolveRequest) -> Self {
        CandidateFilter {
            part,
            min_sep: 2.0 * req.finger_radius_mm,
            min_height: part.thickness_mm.max(1.0),
            // The V grooves hold an edge whose sheet meets the fingers at
            // less than half the included angle (bent parts).
            steep_limit_rad: req.groove_included_angle_rad / 2.0,
            found: Vec::new(),
            rejected: Vec::new(),
        }
    }

    /// Considers the tuple `idx` of `points` (centre, loop index), in the
    /// order of its polygon.
    pub(crate) fn consider(&mut self, perimeter: f64, idx: &[usize], points: &[(Point2<f64>, usize)]) {
        let c: Vec<Point2<f64>> = idx.iter().map(|&i| points[i].0).collect();
        let steep = idx.iter().any(|&i| {
            self.part.loops.get(points[i].1).is_some_and(|l| l.sheet_angle_near(&points[i].0) >= self.steep_limit_rad)
        });
        let mut closest = f64::INFINITY;
        let mut farthest = (0.0, 0, 0);
        for a in 0..c.len() {
            for b in (a + 1)..c.len() {
                let d = (c[a] - c[b]).norm();
                closest = closest.min(d);
                if d > farthest.0 {
                    farthest = (d, a, b);
                }
            }
        }
        // Collinear: every finger within min_height of the line through the
        // two farthest apart (the part could turn about it).
        let (len, a, b) = farthest;
        let height = c
            .iter()
            .map(|p| {
                let (u, v) = (c[b] - c[a], p - c[a]);
                (u.x * v.y - u.y * v.x).abs() / len.max(1e-300)
            })
            .fold(0.0, f64::max);
        let reason = if steep {
            Some(UNREACHABLE_STEEP)
        } else if closest <= self.min_sep {
            Some("fingers-collide")
        } else if height < self.min_height {
            Some("collinear")
        } else {
            None
        };
        let idx = idx.to_vec();
        match reason {
            None => self.found.push((perimeter, idx)),
            Some(reason) => {
                self.rejected.push((perimeter, idx, reason));
                if self.rejected.len() > 4 * REJECTED_KEPT {
                    self.rejected.sort_by(|a, b| b.0.total_cmp(&a.0));
                    self.rejected.truncate(REJECTED_KEPT);
                }
            }
        }
    }

    pub(crate) fn into_parts(self) -> (Vec<(f64, Vec<usize>)>, Vec<(f64, Vec<usize>, &'static str)>) {
        (self.found, self.rejected)
    }
}

/// What a search hands to [`finish`].
pub(crate) struct Search<'a> {
    pub started: Instant,
    /// Samples (Algorithm 1) or corners and curve elements (exact) searched.
    pub searched: Searched,
    /// Finger centres and their loops; the tuples below index into it.
    pub points: &'a [(Point2<f64>, usize)],
    /// Candidate tuples with their perimeters (mm).
    pub found: Vec<(f64, Vec<usize>)>,
    /// Tuples step 4 rejected, with the reason.
    pub rejected: Vec<(f64, Vec<usize>, &'static str)>,
    /// Found tuples the search certified already, without the quality
    /// numbers (its closure tests are [`crate::certify::certify_grasp`]'s on
    /// the same fingers and contacts): taken as they are where a solve
    /// needs no quality numbers ([`Metrics::Ranking`]), not certified twice.
    pub certified: std::collections::HashMap<Vec<usize>, (Closure, GraspQuality)>,
    /// Where a found tuple's perimeter is only an upper bound (the exact
    /// solver's walks not yet bisected): the tuple itself, made when
    /// [`finish`] reaches it; `None` for every other tuple.
    pub resolve: Option<&'a mut dyn FnMut(&[usize]) -> Option<Resolved>>,
    /// Every loop's pieces as curve elements, where the search made them
    /// already for its own closure tests; `finish` makes them otherwise.
    pub elements: Option<&'a [Vec<crate::curve::Element>]>,
}

/// A found tuple made what it stood for ([`Search::resolve`]): its
/// perimeter (mm, at most the one it was found with), its finger centres
/// and loops (in the tuple's order), and its certification if the search
/// made it.
pub(crate) type Resolved = (f64, [(Point2<f64>, usize); 3], Option<(Closure, GraspQuality)>);

/// Which of a kept grasp's measures a solve computes ([`Metrics`]).
struct Needs {
    /// The sensitivity and Ferrari-Canny ε of the certification.
    quality: bool,
    convergent_region: bool,
    prediction: bool,
}

impl Needs {
    fn of(req: &SolveRequest) -> Needs {
        let all = req.metrics == Metrics::All;
        let by_prediction = req.order == GraspOrder::Prediction;
        let w = &req.ranking;
        Needs {
            quality: all || w.sensitivity != 0.0 || w.epsilon != 0.0,
            convergent_region: all || by_prediction || w.convergent_region != 0.0 || req.min_convergent_region_mm > 0.0,
            prediction: all || by_prediction,
        }
    }
}

/// Steps 5-6 shared by the solvers: rank the candidates of `search` by
/// perimeter, certify them best first, keep the closed ones within the
/// perimeter fraction, and measure their convergent regions on `curves`.
/// A candidate standing for another ([`Search::resolve`]) is made when
/// reached and ranked again by its own perimeter.
pub(crate) fn finish(
    part: &PartModel,
    req: &SolveRequest,
    curves: &[CentreCurve],
    search: Search,
) -> Result<(Vec<Grasp>, SolveStats), SolveError> {
    let Search { started, searched, points, mut found, mut rejected, mut certified, mut resolve, elements } = search;
    let mut points = std::borrow::Cow::Borrowed(points);
    let needs = Needs::of(req);
    rejected.sort_by(|a, b| b.0.total_cmp(&a.0));
    rejected.truncate(REJECTED_KEPT);
    let rejected: Vec<RejectedGrasp> = rejected
        .into_iter()
        .map(|(perimeter_mm, idx, reason)| RejectedGrasp {
            centres_mm: idx.iter().map(|&i| points[i].0).collect(),
            perimeter_mm,
            reason: reason.into(),
        })
        .collect();
    let solutions_found = found.len();
    if found.is_empty() {
        return Err(SolveError::NoSolution { part: part.id.to_string(), mode: format!("{:?}", req.mode) });
    }
    found.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    // Step 6 (ours): certify each candidate, best perimeter first; keep the
    // closed ones whose perimeter is within the fraction of the best closed.
    let mut grasps: Vec<Grasp> = Vec::new();
    let mut not_closed: Vec<RejectedGrasp> = Vec::new();
    let mut best_closed: Option<f64> = None;
    let length_mm = crate::certify::moment_length_mm(part);
    // Every loop's pieces as curve elements, once for all the grasps made.
    let made;
    let elements: &[Vec<crate::curve::Element>] = match elements {
        Some(elements) => elements,
        None => {
            made = crate::curve::loop_elements(part);
            &made
        }
    };
    let mut next = 0;
    while next < found.len() {
        let tried = next;
        if grasps.len() >= req.max_results || tried >= MAX_CERTIFIED {
            break;
        }
        if let Some(best) = best_closed {
            if found[tried].0 < req.min_perimeter_fraction * best - 1e-9 {
                break;
            }
        }
        // A tuple standing for another, not yet made: made now, and looked
        // at again where its own perimeter places it (tuples of the same
        // perimeter keep the order of their indices).
        if let Some((own, centres, known)) = resolve.as_mut().and_then(|r| r(&found[tried].1)) {
            let (_, idx) = found.remove(tried);
            for (&k, c) in idx.iter().zip(centres) {
                points.to_mut()[k] = c;
            }
            if let Some(known) = known {
                certified.insert(idx.clone(), known);
            }
            let after = found[tried..].partition_point(|(p, q)| p.total_cmp(&own).then(idx.cmp(q)).is_gt());
            found.insert(tried + after, (own, idx));
            continue;
        }
        next += 1;
        let (perimeter, idx) = (&found[tried].0, &found[tried].1);
        let pts: Vec<(Point2<f64>, usize)> = idx.iter().map(|&i| points[i]).collect();
        let (mut g, contacts) = make_grasp(part, req, grasps.len() + 1, *perimeter, &pts, elements);
        // The seed's V grooves hold an edge whose sheet meets the fingers at
        // less than half the included angle (bent parts).
        let limit = req.groove_included_angle_rad / 2.0;
        let steep = g.fingers.iter().find_map(|f| {
            let l = part.loops.get(f.loop_index)?;
            f.contacts_mm.iter().map(|q| (q, l.sheet_angle_near(q))).find(|(_, a)| *a >= limit)
        });
        if let Some((q, angle)) = steep {
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!(
                        "unreachable: the sheet at ({:.2}, {:.2}) mm meets the fingers at {angle:.3} rad, not less than half the groove's angle ({limit:.3} rad)",
                        q.x, q.y
                    ),
                });
            }
            continue;
        }
        if req.gripper == GripperKinematics::ParallelJaw {
            // The jaws set the approach directions: which pair shares a jaw
            // and the axis are searched, every finger pressing its contacts.
            match rfa_shared::gripper::jaw_layout(&g.fingers, req.mode) {
                Ok(layout) => {
                    for (f, a) in g.fingers.iter_mut().zip(layout.approaches) {
                        f.approach = a;
                    }
                }
                Err(reason) => {
                    if not_closed.len() < REJECTED_KEPT {
                        let centres = g.fingers.iter().map(|f| f.centre_mm).collect();
                        not_closed.push(RejectedGrasp {
                            centres_mm: centres,
                            perimeter_mm: *perimeter,
                            reason: reason.to_string(),
                        });
                    }
                    continue;
                }
            }
        }
        // Section 2.4: each finger's approach must lengthen (inside-out) or
        // shorten (outside-in) one of its sides.
        let centres: Vec<Point2<f64>> = g.fingers.iter().map(|f| f.centre_mm).collect();
        let approaches: Vec<Vector2<f64>> = g.fingers.iter().map(|f| f.approach).collect();
        if let Err(unreachable) = rfa_shared::gripper::approaches_converge(&centres, &approaches, req.mode) {
            if not_closed.len() < REJECTED_KEPT {
                let reason = unreachable.to_string();
                not_closed.push(RejectedGrasp { centres_mm: centres, perimeter_mm: *perimeter, reason });
            }
            continue;
        }
        let (closure, quality) = match certified.get(idx).filter(|_| !needs.quality) {
            Some(known) => known.clone(),
            None => crate::certify::certify_grasp_given(
                part,
                &g.fingers,
                &contacts,
                req.finger_radius_mm,
                req.groove_included_angle_rad,
                length_mm,
                needs.quality,
                true,
            ),
        };
        if !closure.holds() {
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!("not-closed: {}", closure.reason.clone().unwrap_or_default()),
                });
            }
            continue;
        }
        if !closure.first_order_3d {
            let rank_3d = closure.rank_3d;
            if not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: *perimeter,
                    reason: format!("not-closed-3d: the V-groove contact wrenches have rank {rank_3d} of 6 or no strictly positive balance"),
                });
            }
            continue;
        }
        best_closed.get_or_insert(*perimeter);
        g.closure = closure;
        g.quality = quality;
        grasps.push(g);
    }
    // How far each finger may start off and still be driven home.
    let sign = req.mode.sign();
    for g in grasps.iter_mut().filter(|_| needs.convergent_region) {
        let own: Option<Vec<&CentreCurve>> =
            g.fingers.iter().map(|f| curves.iter().find(|c| c.loop_index == f.loop_index)).collect();
        if let Some(own) = own {
            let centres: Vec<Point2<f64>> = g.fingers.iter().map(|f| f.centre_mm).collect();
            g.quality.convergent_region_mm = match req.gripper {
                // The jaw's fingers cannot walk their curves one by one:
                // the part moves under the jaw's one motion, each finger
                // along the approach its layout gave it above.
                GripperKinematics::ParallelJaw => {
                    let approaches: Vec<Vector2<f64>> = g.fingers.iter().map(|f| f.approach).collect();
                    let half_curve = own.iter().map(|c| c.length_mm() / 2.0).fold(f64::INFINITY, f64::min);
                    crate::curve::jaw_convergent_region_mm(&own, &centres, &approaches, CONVERGENCE_STEP_MM, half_curve)
                }
                GripperKinematics::Independent => {
                    crate::curve::convergent_region_mm(&own, &centres, sign, CONVERGENCE_STEP_MM)
                }
            };
        }
    }
    // Out of the plane the grooves' height less the sheet is the region.
    if req.groove_height_mm > 0.0 {
        for g in &mut grasps {
            g.quality.convergent_region_z_mm = req.groove_height_mm - part.thickness_mm;
        }
    }
    // Section 2.4: the convergent region must exceed the initial error, in
    // the plane and across it.
    let mut largest_region: Option<f64> = None;
    if req.min_convergent_region_mm > 0.0 {
        grasps.retain(|g| {
            let region = if req.groove_height_mm > 0.0 {
                g.quality.convergent_region_mm.min(g.quality.convergent_region_z_mm)
            } else {
                g.quality.convergent_region_mm
            };
            largest_region = Some(largest_region.unwrap_or(0.0).max(region));
            let keep = region >= req.min_convergent_region_mm;
            if !keep && not_closed.len() < REJECTED_KEPT {
                not_closed.push(RejectedGrasp {
                    centres_mm: g.fingers.iter().map(|f| f.centre_mm).collect(),
                    perimeter_mm: g.perimeter_mm,
                    reason: format!(
                        "convergent-region: {:.3} mm in the plane, {:.3} mm across it, less than min_convergent_region_mm = {:.3} (a finger started that far off is not driven back)",
                        g.quality.convergent_region_mm, g.quality.convergent_region_z_mm, req.min_convergent_region_mm
                    ),
                });
            }
            keep
        });
    }
    let best_closed = grasps.iter().map(|g| g.perimeter_mm).reduce(f64::max);
    // Rank by the configured score (the default: perimeter alone).
    if let Some(best) = best_closed {
        let w = req.ranking;
        for g in &mut grasps {
            let q = &g.quality;
            let sens = if q.sensitivity_mm_per_mm.is_finite() { q.sensitivity_mm_per_mm } else { 1e6 };
            g.quality.score = w.perimeter * g.perimeter_mm / best + w.lp_margin * q.lp_margin + w.epsilon * q.epsilon
                - w.sensitivity * sens
                + w.convergent_region * q.convergent_region_mm;
        }
        grasps.sort_by(|a, b| b.quality.score.total_cmp(&a.quality.score));
        if needs.prediction {
            for g in &mut grasps {
                g.prediction = Some(crate::predict::predict(part, g, req));
            }
        }
        if req.order == GraspOrder::Prediction {
            // Stable: grasps the prediction cannot tell apart, converging
            // from equally far, keep the score's order.
            grasps.sort_by(|a, b| {
                prediction_order(a, req.gripper)
                    .total_cmp(&prediction_order(b, req.gripper))
                    .then(b.quality.convergent_region_mm.total_cmp(&a.quality.convergent_region_mm))
            });
        }
        for (i, g) in grasps.iter_mut().enumerate() {
            g.rank = i + 1;
        }
    }
    let mut rejected = rejected;
    rejected.extend(not_closed);
    rejected.sort_by(|a, b| b.perimeter_mm.total_cmp(&a.perimeter_mm));
    rejected.truncate(REJECTED_KEPT);
    if let (true, Some(largest_mm)) = (grasps.is_empty(), largest_region) {
        return Err(SolveError::NoneConvergent {
            part: part.id.to_string(),
            largest_mm,
            required_mm: req.min_convergent_region_mm,
        });
    }
    if grasps.is_empty() {
        return Err(SolveError::NoneClosed {
            part: part.id.to_string(),
            candidates: found.len().min(MAX_CERTIFIED),
            best_perimeter_mm: found[0].0,
            why: rejection_summary(&rejected),
        });
    }
    let stats = SolveStats { searched, solutions_found, compute_time_s: started.elapsed().as_secs_f64(), rejected };
    Ok((grasps, stats))
}

/// The best rejected candidate's reason, then how many candidates were
/// rejected for each kind of reason (the words before the first colon:
/// "not-closed", "unreachable", ...), for an error that says why none is a
/// grasp.
fn rejection_summary(rejected: &[RejectedGrasp]) -> String {
    let Some(best) = rejected.first() else {
        return "form closure fails".into();
    };
    let kind = |r: &RejectedGrasp| r.reason.split(':').next().unwrap_or_default().trim().to_string();
    let mut kinds: Vec<(String, usize)> = Vec::new();
    for r in rejected {
        match kinds.iter_mut().find(|(k, _)| *k == kind(r)) {
            Some((_, n)) => *n += 1,
            None => kinds.push((kind(r), 1)),
        }
    }
    let counts: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
    format!(
        "the best ({:.3} mm) {}; of the {} listed: {}",
        best.perimeter_mm,
        best.reason,
        rejected.len(),
        counts.join(", ")
    )
}

/// The resolution of the predicted 99 % error, as a ratio: it is about the
/// sixth largest of 600 samples, whose count above it is 6 ± 2.4, so it is
/// known to about ±5 %.
const P99_RESOLUTION: f64 = 1.05;

/// The key of [`GraspOrder::Prediction`], smallest first: the planned end
/// state's probability in whole percent (higher first), then the predicted
/// 99 % outline error in steps of [`P99_RESOLUTION`]. Grasps within one
/// step are ranked by their convergent region (larger first): when the
/// prediction cannot tell them apart, the one that converges from further
/// away has the margin against what the model leaves out.
///
/// With the parallel jaw the 99 % error alone: a rigid jaw on six planned
/// contacts closes four, so its "planned" state (every contact within
/// 0.01 mm) is not what decides success (the others open by micrometres),
/// while the 99 % error counts every end state, "not held" included.
fn prediction_order(g: &Grasp, gripper: GripperKinematics) -> f64 {
    match &g.prediction {
        Some(p) => {
            let step = (p.error_p99_mm.max(1e-6).ln() / P99_RESOLUTION.ln()).floor().clamp(-1e6, 1e6);
            match gripper {
                GripperKinematics::ParallelJaw => step,
                GripperKinematics::Independent => -(p.planned_probability * 100.0).round() * 1e9 + step,
            }
        }
        None => f64::MAX,
    }
}

/// Contact points of a finger of radius r: the closest points of the loop's
/// edges that lie at distance r (two in a wedge corner), from its
/// [`crate::certify::contacts_at`].
fn contact_points(found: &[(Point2<f64>, Vector2<f64>)]) -> Vec<Point2<f64>> {
    let mut out: Vec<Point2<f64>> = Vec::new();
    for (q, _) in found {
        if out.iter().all(|o| (o - q).norm() > 1e-6) {
            out.push(*q);
        }
    }
    out
}

/// The grasp of finger centres `pts` (a candidate of rank `rank`), and its
/// contacts with their forces for the certification
/// ([`crate::certify::contact_forces`], found once for both).
fn make_grasp(
    part: &PartModel,
    req: &SolveRequest,
    rank: usize,
    perimeter: f64,
    pts: &[(Point2<f64>, usize)],
    elements: &[Vec<crate::curve::Element>],
) -> (Grasp, Vec<(Point2<f64>, Vector2<f64>)>) {
    let n = pts.len();
    let mut forces = Vec::with_capacity(n);
    let centroid = Point2::from(pts.iter().map(|p| p.0.coords).sum::<Vector2<f64>>() / n as f64);
    let sign = req.mode.sign();
    let fingers = (0..n)
        .map(|i| {
            let (c, li) = pts[i];
            // Approach: the direction that lengthens both of this finger's
            // sides (its neighbours on the polygon) the most (inside-out),
            // or shortens them (outside-in).
            let mut a = Vector2::zeros();
            for j in [(i + n - 1) % n, (i + 1) % n] {
                a += (c - pts[j].0).normalize();
            }
            let approach = if a.norm() > 1e-12 { a.normalize() * sign } else { (c - centroid).normalize() * sign };
            let found =
                elements.get(li).map_or_else(Vec::new, |e| crate::certify::contacts_on(e, c, req.finger_radius_mm));
            let contacts_mm = contact_points(&found);
            forces.push(found);
            let height_mm = match (part.loops.get(li), contacts_mm.first()) {
                (Some(l), Some(q)) => l.sheet_height_near(q),
                _ => 0.0,
            };
            FingerPlan { centre_mm: c, contacts_mm, approach, loop_index: li, height_mm }
        })
        .collect();
    let x = pts[0].0 - centroid;
    let gripper_in_part = Isometry3::from_parts(
        Translation3::new(centroid.x, centroid.y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), x.y.atan2(x.x)),
    );
    let grasp = Grasp {
        rank,
        mode: req.mode,
        fingers,
        perimeter_mm: perimeter,
        finger_radius_mm: req.finger_radius_mm,
        closure: Default::default(),
        quality: Default::default(),
        gripper_in_part,
        prediction: None,
    };
    (grasp, crate::certify::merged_contacts(forces))
}
