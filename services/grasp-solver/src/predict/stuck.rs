//! A wedged finger's other end state: held by friction on one edge of its
//! corner, short of the corner.

use super::*;

/// A wedged finger's other end state: held by friction on one edge.
pub(super) struct Stuck {
    pub(super) finger: usize,
    /// The contact (index into `Statics::contacts`) whose edge it stays on.
    pub(super) kept: usize,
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

impl Stuck {
    /// For every wedged finger and each edge of its corner, the finger held
    /// on that edge alone: its profile along the edge (see [`Stuck`]).
    /// `mu`: the friction coefficient in the plane (the groove's wedging
    /// included). An edge whose single-edge balance has no solution, or
    /// whose normal force vanishes at the corner, is left out.
    pub(super) fn profiles(statics: &Statics, wedged: &[bool], mu: f64) -> Vec<Stuck> {
        let (m, k, r) = (statics.fingers.len(), statics.contacts.len(), statics.radius);
        let mut stuck: Vec<Stuck> = Vec::new();
        for i in (0..m).filter(|&i| wedged[i]) {
            let own: Vec<usize> = (0..k).filter(|&c| statics.contacts[c].finger == i).collect();
            for &kept in &own {
                let mut single = statics.clone();
                let dropped: Vec<usize> = own.iter().copied().filter(|&c| c != kept).collect();
                let keep_index: Vec<usize> = (0..k).filter(|c| !dropped.contains(c)).collect();
                single.contacts = keep_index.iter().map(|&c| statics.contacts[c].clone()).collect();
                let kept_new = keep_index.iter().position(|&c| c == kept).unwrap_or(0);
                let n = statics.normal_of(kept);
                let tangent = statics.away_from_corner(kept);
                let ks = single.contacts.len();
                let at = statics.fingers[i].centre - n * r;
                // The pin's force acts along perp(n); count it away from the corner.
                let away = perp(n).dot(&tangent).signum();
                let piece = crate::curve::Element::from(statics.contacts[kept].piece);
                let (s_at, _) = piece.closest(&at);
                let forward = piece.tangent(s_at.clamp(0.0, piece.len())).dot(&tangent) > 0.0;
                let edge_mm = if forward { piece.len() - s_at } else { s_at }.clamp(0.0, 10.0);
                let zero_single = Inputs::zero(m, ks);
                let mut profile = Vec::new();
                let mut warm: Option<Vec<f64>> = None;
                for u in [0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0] {
                    let u = f64::min(u, edge_mm);
                    let pin = Pin { finger: i, contact: kept_new, tangent, u };
                    let solved = match warm.take() {
                        Some(x) => single.solve_from(x, &zero_single, Some(&pin)),
                        None => single.solve(&zero_single, Some(&pin)),
                    };
                    let Some((xs, _)) = solved else { break };
                    profile.push((u, away * xs[3 + m + ks], xs[3 + m + kept_new], [xs[0], xs[1], xs[2]]));
                    warm = Some(xs);
                    if u >= edge_mm {
                        break;
                    }
                }
                if profile.len() < 2 || profile[0].2 <= 0.0 {
                    continue;
                }
                stuck.push(Stuck { finger: i, kept, profile, mu, at });
            }
        }
        stuck
    }
}
