//! The curve of finger centres of a loop: the loop offset by the finger
//! radius r into the free space (to the right of a loop's direction, by the
//! conventions of [`rfa_shared::part`]).
//!
//! Behavior: at a corner that turns away from the free space the offset
//! edges meet in a sharp corner (the finger wedges there, touching both
//! edges); at a corner that turns towards the free space the finger rolls
//! round the vertex, which becomes an arc of radius r, sampled at most
//! `arc_step_mm` apart. An edge that the offset would reverse means the
//! feature is too small for the finger: an error, not a silent trim.

use nalgebra::{Point2, Vector2};
use rfa_shared::part::{segment_intersection, PartLoop};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OffsetError {
    #[error("loop {loop_index}: finger radius {radius_mm} mm is too large for the feature near ({x:.3}, {y:.3}) mm; use thinner fingers (gripper.finger_radius_mm) or mark the loop graspable = false")]
    TooTight { loop_index: usize, radius_mm: f64, x: f64, y: f64 },
}

/// A vertex of the centre curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentreVertex {
    pub point: Point2<f64>,
    /// True when the finger touches two edges here (a wedge corner).
    pub wedge: bool,
}

fn right_normal(d: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(d.y, -d.x) / d.norm()
}

/// Offsets `lp` by `r` (mm) into its free space.
pub fn centre_curve(lp: &PartLoop, loop_index: usize, r: f64, arc_step_mm: f64) -> Result<Vec<CentreVertex>, OffsetError> {
    let v = &lp.vertices_mm;
    let n = v.len();
    if r <= 0.0 {
        return Ok(v.iter().map(|p| CentreVertex { point: *p, wedge: true }).collect());
    }
    let mut out: Vec<CentreVertex> = Vec::new();
    // Which output indices start each original edge (for the reversal check).
    let mut edge_start = vec![0usize; n];
    let mut edge_end = vec![0usize; n];
    for i in 0..n {
        let prev = v[(i + n - 1) % n];
        let cur = v[i];
        let next = v[(i + 1) % n];
        let d0 = cur - prev;
        let d1 = next - cur;
        let n0 = right_normal(d0);
        let n1 = right_normal(d1);
        let turn = d0.x * d1.y - d0.y * d1.x;
        let sin_turn = turn / (d0.norm() * d1.norm());
        edge_end[(i + n - 1) % n] = out.len();
        if sin_turn < -1e-9 {
            // Turns away from the free space: offset lines meet.
            let p = cur + (n0 + n1) * (r / (1.0 + n0.dot(&n1)));
            out.push(CentreVertex { point: p, wedge: true });
            edge_end[(i + n - 1) % n] = out.len() - 1;
            edge_start[i] = out.len() - 1;
        } else if sin_turn > 1e-9 {
            // Turns towards the free space: an arc round the vertex.
            let a0 = n0.y.atan2(n0.x);
            let mut a1 = n1.y.atan2(n1.x);
            while a1 < a0 {
                a1 += std::f64::consts::TAU;
            }
            let sweep = a1 - a0;
            let k = ((sweep * r / arc_step_mm).ceil() as usize).max(1);
            edge_end[(i + n - 1) % n] = out.len();
            for j in 0..=k {
                let a = a0 + sweep * j as f64 / k as f64;
                out.push(CentreVertex { point: cur + Vector2::new(a.cos(), a.sin()) * r, wedge: false });
            }
            edge_start[i] = out.len() - 1;
        } else {
            out.push(CentreVertex { point: cur + n0 * r, wedge: false });
            edge_end[(i + n - 1) % n] = out.len() - 1;
            edge_start[i] = out.len() - 1;
        }
    }
    // Reversal: an offset edge pointing against its original edge.
    for i in 0..n {
        let a = out[edge_start[i]].point;
        let b = out[edge_end[i]].point;
        let d = v[(i + 1) % n] - v[i];
        if (b - a).dot(&d) <= 0.0 {
            return Err(OffsetError::TooTight { loop_index, radius_mm: r, x: v[i].x, y: v[i].y });
        }
    }
    // Self-intersection of the centre curve.
    let m = out.len();
    for i in 0..m {
        for j in (i + 2)..m {
            if i == 0 && j == m - 1 {
                continue;
            }
            let (p1, p2) = (out[i].point, out[(i + 1) % m].point);
            let (q1, q2) = (out[j].point, out[(j + 1) % m].point);
            if let Some(p) = segment_intersection(p1, p2, q1, q2) {
                return Err(OffsetError::TooTight { loop_index, radius_mm: r, x: p.x, y: p.y });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::LoopKind;

    fn hole_square(s: f64) -> PartLoop {
        // Clockwise: a hole.
        PartLoop { kind: LoopKind::Hole, graspable: true, vertices_mm: vec![Point2::new(0.0, 0.0), Point2::new(0.0, s), Point2::new(s, s), Point2::new(s, 0.0)] }
    }

    #[test]
    fn square_hole_shrinks_by_r_with_wedge_corners() {
        let c = centre_curve(&hole_square(10.0), 1, 2.0, 0.5).unwrap();
        assert_eq!(c.len(), 4);
        assert!(c.iter().all(|v| v.wedge));
        assert!(c.iter().any(|v| (v.point - Point2::new(2.0, 2.0)).norm() < 1e-12));
        assert!(c.iter().any(|v| (v.point - Point2::new(8.0, 8.0)).norm() < 1e-12));
    }

    #[test]
    fn too_small_hole_is_an_error() {
        let e = centre_curve(&hole_square(3.0), 2, 2.0, 0.5).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
    }

    #[test]
    fn outline_corners_become_arcs() {
        // Counter-clockwise outer loop: free space outside, corners roll.
        let outer = PartLoop { kind: LoopKind::Outer, graspable: true, vertices_mm: vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0), Point2::new(10.0, 10.0), Point2::new(0.0, 10.0)] };
        let c = centre_curve(&outer, 0, 1.0, 0.1).unwrap();
        assert!(c.len() > 8);
        for v in &c {
            // Every centre is at distance >= r from the square.
            let dx = (v.point.x.clamp(0.0, 10.0) - v.point.x).abs();
            let dy = (v.point.y.clamp(0.0, 10.0) - v.point.y).abs();
            assert!(((dx * dx + dy * dy).sqrt() - 1.0).abs() < 1e-9);
        }
    }
}
