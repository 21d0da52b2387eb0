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
pub fn centre_curve(
    lp: &PartLoop,
    loop_index: usize,
    r: f64,
    arc_step_mm: f64,
) -> Result<Vec<CentreVertex>, OffsetError> {
    let sharpened = sharpen(&lp.vertices_mm, loop_index, r)?;
    let v = &sharpened;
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

/// The wedge point of vertex `i` (turning away from the free space), if it is one.
fn wedge_point(v: &[Point2<f64>], i: usize, r: f64) -> Option<Point2<f64>> {
    let n = v.len();
    let (prev, cur, next) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
    let (d0, d1) = (cur - prev, next - cur);
    let sin_turn = (d0.x * d1.y - d0.y * d1.x) / (d0.norm() * d1.norm());
    if sin_turn >= -1e-9 {
        return None;
    }
    let (n0, n1) = (right_normal(d0), right_normal(d1));
    Some(cur + (n0 + n1) * (r / (1.0 + n0.dot(&n1))))
}

/// Removes the edges a finger of radius `r` cannot reach: an edge between
/// two wedge corners whose offset would reverse (a corner fillet smaller
/// than the finger, say) is replaced by the meeting point of its neighbours'
/// lines. The finger then touches those neighbours, as it does on the part.
fn sharpen(vertices: &[Point2<f64>], loop_index: usize, r: f64) -> Result<Vec<Point2<f64>>, OffsetError> {
    let mut v = vertices.to_vec();
    if r <= 0.0 {
        return Ok(v);
    }
    'again: loop {
        let n = v.len();
        if n < 3 {
            let c = vertices[0];
            return Err(OffsetError::TooTight { loop_index, radius_mm: r, x: c.x, y: c.y });
        }
        for i in 0..n {
            let j = (i + 1) % n;
            let (Some(a), Some(b)) = (wedge_point(&v, i, r), wedge_point(&v, j, r)) else { continue };
            if (b - a).dot(&(v[j] - v[i])) > 0.0 {
                continue;
            }
            // Lines of the edges before i and after j.
            let (p0, p1) = (v[(i + n - 1) % n], v[i]);
            let (q0, q1) = (v[j], v[(j + 1) % n]);
            let (d, e) = (p1 - p0, q1 - q0);
            let den = d.x * e.y - d.y * e.x;
            if den.abs() < 1e-12 {
                return Err(OffsetError::TooTight { loop_index, radius_mm: r, x: v[i].x, y: v[i].y });
            }
            let t = ((q0 - p0).x * e.y - (q0 - p0).y * e.x) / den;
            let x = p0 + d * t;
            if j == 0 {
                v[0] = x;
                v.remove(i);
            } else {
                v[i] = x;
                v.remove(j);
            }
            continue 'again;
        }
        return Ok(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfa_shared::part::LoopKind;

    fn hole_square(s: f64) -> PartLoop {
        // Clockwise: a hole.
        PartLoop::new(
            LoopKind::Hole,
            true,
            vec![Point2::new(0.0, 0.0), Point2::new(0.0, s), Point2::new(s, s), Point2::new(s, 0.0)],
        )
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
    fn fillets_smaller_than_the_finger_become_sharp_corners() {
        // A 20 mm square hole with 1 mm corner fillets (8 segments each), clockwise.
        let mut v = Vec::new();
        for (cx, cy, start) in [(19.0, 1.0, -90.0f64), (19.0, 19.0, 0.0), (1.0, 19.0, 90.0), (1.0, 1.0, 180.0)] {
            for k in 0..=8 {
                let a = (start + 90.0 * k as f64 / 8.0).to_radians();
                v.push(Point2::new(cx + a.cos(), cy + a.sin()));
            }
        }
        v.reverse();
        let hole = PartLoop::new(LoopKind::Hole, true, v);
        let c = centre_curve(&hole, 1, 3.0, 0.5).unwrap();
        assert_eq!(c.len(), 4, "{c:?}");
        assert!(c.iter().any(|p| (p.point - Point2::new(3.0, 3.0)).norm() < 1e-9));
    }

    #[test]
    fn too_small_hole_is_an_error() {
        let e = centre_curve(&hole_square(3.0), 2, 2.0, 0.5).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
    }

    #[test]
    fn outline_corners_become_arcs() {
        // Counter-clockwise outer loop: free space outside, corners roll.
        let outer = PartLoop::new(
            LoopKind::Outer,
            true,
            vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0), Point2::new(10.0, 10.0), Point2::new(0.0, 10.0)],
        );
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
