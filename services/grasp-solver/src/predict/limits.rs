//! What limits a grasp's accuracy, in words, largest first: each source's
//! share of the outline error.

use super::*;

/// The part's outline, for the error a pose error makes at its vertices.
pub(super) struct Outline(pub(super) Vec<Point2<f64>>);

impl Outline {
    /// The largest vertex displacement (mm): in the plane from the gripper's
    /// planar offset `g` (x mm, y mm, θ rad), across it from the sheet's
    /// (z mm, rot x rad, rot y rad) `o`.
    pub(super) fn error_3d(&self, g: [f64; 3], o: [f64; 3]) -> f64 {
        self.0
            .iter()
            .map(|v| {
                let planar = (Vector2::new(g[0], g[1]) + perp(v.coords) * g[2]).norm();
                let across = o[0] + o[1] * v.y - o[2] * v.x;
                planar.hypot(across)
            })
            .fold(0.0, f64::max)
    }

    /// [`Outline::error_3d`] in the plane only.
    pub(super) fn error(&self, g: [f64; 3]) -> f64 {
        self.error_3d(g, [0.0; 3])
    }
}

/// What the limits are weighed from: the balance, the linear responses to
/// each source and the sampled end states.
pub(super) struct Contributions<'a> {
    pub(super) outline: &'a Outline,
    pub(super) errors: &'a ErrorSources,
    pub(super) fingers: usize,
    pub(super) wedged_fingers: usize,
    /// The balance's offset from the plan (x mm, y mm, θ rad).
    pub(super) bias: [f64; 3],
    /// Friction in the plane (the groove included).
    pub(super) mu: f64,
    pub(super) friction_generators: &'a [[f64; 3]],
    pub(super) across_resp: &'a [[f64; 3]],
    pub(super) edge_resp: &'a [[f64; 3]],
    pub(super) other_end_states: &'a [EndState],
    /// The sampled out-of-plane poses (z mm, rot x rad, rot y rad).
    pub(super) out_of_plane: &'a [Vec<f64>; 3],
    /// Whether the fingers' seats set the sheet's tilt (not on one line).
    pub(super) seats_known: bool,
    /// The part's largest compliance (mm/N) in the balance.
    pub(super) softest_compliance: f64,
    pub(super) force_n: f64,
}

impl Contributions<'_> {
    /// The limits in words, largest share first.
    pub(super) fn limits(&self) -> Vec<String> {
        let mut limits: Vec<(f64, String)> = Vec::new();
        let rms = |resp: &[[f64; 3]], sigma: f64| -> f64 {
            (resp.iter().map(|g| self.outline.error(*g).powi(2)).sum::<f64>()).sqrt() * sigma
        };
        let bias_error = self.outline.error(self.bias);
        if bias_error > 0.005 {
            limits.push((
                bias_error,
                format!(
                    "the fingers' forces balance {bias_error:.3} mm (largest outline displacement) away from the planned contacts: {} of {} fingers rest on smooth edges, where the balance, not a corner, sets the position",
                    self.fingers - self.wedged_fingers,
                    self.fingers
                ),
            ));
        }
        let fric: f64 = self.friction_generators.iter().map(|g| self.outline.error(*g)).sum();
        if fric > 1e-4 {
            limits.push((
                fric,
                format!(
                    "friction (μ {}) lets the part stop up to {fric:.3} mm from the balance, on the side it comes from",
                    self.mu
                ),
            ));
        }
        let fp = rms(self.across_resp, self.errors.finger_position_std_mm);
        if fp > 1e-4 {
            limits.push((
                fp,
                format!(
                    "finger placement ({} mm across each line) moves the outline by {fp:.3} mm (1 σ)",
                    self.errors.finger_position_std_mm
                ),
            ));
        }
        let edges = rms(
            self.edge_resp,
            (self.errors.edge_offset_std_mm.powi(2) + self.errors.edge_waviness_mm.powi(2) / 2.0).sqrt(),
        );
        if edges > 1e-4 {
            limits.push((
                edges,
                format!(
                    "the part's edges (offset {} mm, waviness {} mm) move it by {edges:.3} mm (1 σ)",
                    self.errors.edge_offset_std_mm, self.errors.edge_waviness_mm
                ),
            ));
        }
        for st in self.other_end_states {
            limits.push((
                st.error_mm * st.probability.sqrt(),
                format!("{} in {:.0} % of grasps ({:.3} mm)", st.description, st.probability * 100.0, st.error_mm),
            ));
        }
        let across_rms = {
            let n = self.out_of_plane[0].len().max(1) as f64;
            let at_outline = (0..self.out_of_plane[0].len())
                .map(|j| {
                    self.outline
                        .error_3d([0.0; 3], [self.out_of_plane[0][j], self.out_of_plane[1][j], self.out_of_plane[2][j]])
                        .powi(2)
                })
                .sum::<f64>();
            (at_outline / n).sqrt()
        };
        match self.seats_known {
            true if across_rms > 1e-4 => limits.push((
                across_rms,
                format!(
                    "the grooves set the sheet's height under each finger: finger heights ({} mm), axis lean ({} mrad) and cut faces off square ({} mm) tilt it by {across_rms:.3} mm at the outline (RMS)",
                    self.errors.finger_height_std_mm, self.errors.finger_tilt_std_mrad, self.errors.edge_squareness_std_mm
                ),
            )),
            true => {}
            false => limits.push((
                0.0,
                "the fingers' seats lie on one line: nothing but the support sets the sheet's tilt about it (out-of-plane spread not predicted)".into(),
            )),
        }
        if self.softest_compliance > 0.0 {
            let stiffness = 1.0 / self.softest_compliance;
            if stiffness < 50.0 {
                limits.push((
                    0.0,
                    format!(
                        "held only by the curvature of its edges along one motion (stiffness {stiffness:.2} N/mm under the fingers' {:.0} N): every force on the part there moves it",
                        self.force_n
                    ),
                ));
            }
        }
        limits.sort_by(|a, b| b.0.total_cmp(&a.0));
        limits.into_iter().map(|(_, s)| s).collect()
    }
}
