//! Closed loops into a part: which loop is the outline and which are its
//! holes, for DXF drawings and projected meshes alike.
//!
//! ## Entry points
//! - [`ImportedLoop`]: one closed loop as read (drawing frame, mm).
//! - [`classify_loops`]: loops into one outline and its holes, by
//!   containment (not file order).
//! - [`circle_polygon`]: a circle as a polygon within
//!   [`CIRCLE_CHORD_ERROR_MM`].

use nalgebra::Point2;
use rfa_shared::part::LoopArc;

/// Largest distance between a circle and its polygon (mm).
pub const CIRCLE_CHORD_ERROR_MM: f64 = 0.005;

/// One closed loop as imported (mm, drawing frame; orientation as drawn).
#[derive(Debug, Clone)]
pub struct ImportedLoop {
    pub vertices_mm: Vec<Point2<f64>>,
    pub arcs: Vec<LoopArc>,
    /// The loop is one CIRCLE (a rivet or locating hole, usually).
    pub from_circle: bool,
    /// The entities it came from, for messages ("LINE 1F on layer CUT", ...).
    pub origin: String,
    /// The layers of those entities (blocks: the effective layer).
    pub layers: Vec<String>,
}

/// Why imported loops do not make one part.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// No closed loop at all.
    #[error("no closed contour on the geometry layers; check layers / ignore_layers in the descriptor")]
    NoContour,
    /// More than one loop lies outside every other: each outline's box (mm)
    /// and where it came from.
    #[error("{} outer contours, a part has one: {}; put the other parts on a layer in ignore_layers, or in their own file", .outlines.len(), .outlines.join("; "))]
    SeveralOutlines { outlines: Vec<String> },
    /// A loop inside a hole: a point of it (mm) and where it came from.
    #[error("an island: the contour through ({:.4}, {:.4}) mm ({origin}) lies inside a hole; islands are separate parts, remove it or ignore its layer", .through_mm.x, .through_mm.y)]
    Island { through_mm: Point2<f64>, origin: String },
}

/// Turns imported loops into part loops by containment: the one loop that
/// no other contains is the outline, loops directly inside it are holes.
/// The outline is graspable (for outside-in grasps), and holes unless they
/// came from a CIRCLE and `round_holes_graspable` is off.
///
/// # Errors
/// [`LoopError`]: no loop; two or more outlines (with their boxes in mm); a
/// loop inside a hole (an island).
pub fn classify_loops(
    raw: Vec<ImportedLoop>,
    round_holes_graspable: bool,
) -> Result<Vec<rfa_shared::part::PartLoop>, LoopError> {
    use rfa_shared::part::{point_in_loop, LoopKind, PartLoop};
    if raw.is_empty() {
        return Err(LoopError::NoContour);
    }
    let loops: Vec<PartLoop> = raw
        .iter()
        .map(|l| {
            let mut p = PartLoop::new(LoopKind::Hole, true, l.vertices_mm.clone());
            p.arcs = l.arcs.clone();
            p
        })
        .collect();
    let boxes: Vec<(Point2<f64>, Point2<f64>)> =
        loops.iter().map(|l| rfa_shared::part::bounds_mm(l.vertices_mm.iter().copied())).collect();
    let areas: Vec<f64> = loops.iter().map(|l| l.signed_area_mm2().abs()).collect();
    let depth: Vec<usize> = (0..loops.len())
        .map(|i| {
            let v = loops[i].vertices_mm[0];
            (0..loops.len())
                .filter(|&j| {
                    let (lo, hi) = boxes[j];
                    j != i
                        && areas[j] > areas[i]
                        && (lo.x..=hi.x).contains(&v.x)
                        && (lo.y..=hi.y).contains(&v.y)
                        && point_in_loop(&v, &loops[j])
                })
                .count()
        })
        .collect();
    let outers: Vec<usize> = (0..loops.len()).filter(|&i| depth[i] == 0).collect();
    if outers.len() > 1 {
        let boxes: Vec<String> = outers
            .iter()
            .map(|&i| {
                let (lo, hi) = rfa_shared::part::bounds_mm(loops[i].vertices_mm.iter().copied());
                format!("[{:.3}, {:.3}] to [{:.3}, {:.3}] mm ({})", lo.x, lo.y, hi.x, hi.y, raw[i].origin)
            })
            .collect();
        return Err(LoopError::SeveralOutlines { outlines: boxes });
    }
    if let Some(i) = (0..loops.len()).find(|&i| depth[i] > 1) {
        let v = loops[i].vertices_mm[0];
        return Err(LoopError::Island { through_mm: v, origin: raw[i].origin.clone() });
    }
    Ok(loops
        .into_iter()
        .enumerate()
        .map(|(i, mut l)| {
            if depth[i] == 0 {
                l.kind = LoopKind::Outer;
            }
            // The outline is graspable (outside-in); holes unless round and kept free.
            l.graspable = l.kind == LoopKind::Outer || round_holes_graspable || !raw[i].from_circle;
            l
        })
        .collect())
}

/// A circle as a polygon whose chords stay within [`CIRCLE_CHORD_ERROR_MM`].
pub fn circle_polygon(c: Point2<f64>, r: f64) -> Vec<Point2<f64>> {
    let half_angle = (1.0 - (CIRCLE_CHORD_ERROR_MM / r).min(1.0)).acos();
    let n = ((std::f64::consts::PI / half_angle).ceil() as usize).max(12);
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Point2::new(c.x + r * a.cos(), c.y + r * a.sin())
        })
        .collect()
}
