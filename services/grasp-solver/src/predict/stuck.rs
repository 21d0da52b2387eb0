//! A wedged finger's other end state: held by friction on one edge of its
//! corner, short of the corner.

use super::*;

/// A wedged finger's other end state: held by friction on one edge.
pub(super) struct Stuck {
    pub(super) finger: usize,
    /// `|a⊥ · tangent|`: landing distance along the edge per mm of lateral offset.
    pub(super) lateral_to_u: f64,
    /// Sign of the lateral offset that lands on this edge.
    pub(super) side: f64,
    /// Slip along the edge (mm, away from the corner positive) per mm of
    /// the finger's travel while it pushes the free part alone.
    pub(super) slip_per_mm: f64,
    /// The finger held on the edge alone at distance u (mm) from the
    /// corner: `(u, φ, λ, pose)`, φ the tangential force that holds it there
    /// (N, positive away from the corner), λ its normal force (N), pose the
    /// relative pose (gx, gy, gθ). Solved at a few u, linear between.
    pub(super) profile: Vec<(f64, f64, f64, [f64; 3])>,
    pub(super) mu: f64,
    pub(super) at: Point2<f64>,
}

impl Stuck {
    /// `(φ, λ, pose)` at `u`, interpolated in the profile.
    pub(super) fn at_u(&self, u: f64) -> (f64, f64, [f64; 3]) {
        let p = &self.profile;
        let k = p.iter().position(|q| q.0 >= u).unwrap_or(p.len() - 1).clamp(1, p.len() - 1);
        let (a, b) = (&p[k - 1], &p[k]);
        let t = if b.0 > a.0 { ((u - a.0) / (b.0 - a.0)).clamp(0.0, 1.0) } else { 0.0 };
        let lerp = |x: f64, y: f64| x + (y - x) * t;
        (lerp(a.1, b.1), lerp(a.2, b.2), std::array::from_fn(|i| lerp(a.3[i], b.3[i])))
    }

    pub(super) fn edge_mm(&self) -> f64 {
        self.profile.last().map(|p| p.0).unwrap_or(0.0)
    }

    pub(super) fn holds(&self, u: f64) -> bool {
        let (phi, lam, _) = self.at_u(u);
        lam > 0.0 && phi.abs() <= self.mu * lam
    }

    /// Where a finger that lands on this edge at `u_land` ends: `None` in
    /// its corner (planned), else the distance from the corner (mm).
    ///
    /// It stays where friction holds it; else it drifts the way the force
    /// that would hold it opposes (towards the corner when that force
    /// points away from it) until friction holds it, the corner, or the
    /// end of what was solved of the edge.
    pub(super) fn end_u(&self, u_land: f64) -> Option<f64> {
        const STEP_MM: f64 = 0.02;
        let end = self.edge_mm();
        let mut u = u_land.clamp(0.0, end);
        loop {
            if self.holds(u) {
                return Some(u);
            }
            let (phi, _, _) = self.at_u(u);
            if phi > 0.0 {
                u -= STEP_MM;
                if u <= 0.0 {
                    return None;
                }
            } else {
                u += STEP_MM;
                if u >= end {
                    return Some(end);
                }
            }
        }
    }
}
