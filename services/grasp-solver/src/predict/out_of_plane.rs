//! The sheet's pose across its plane as the V grooves seat it.

use super::*;

/// Where the grooves seat the sheet across its plane. In a groove of half
/// angle β a sheet edge whose bottom corner lies Δρ further from the finger
/// axis than its top corner sits Δρ tan β / 2 lower than the groove's
/// centre; a finger set h high lifts it by h. The sheet's plane is the
/// least-squares plane through those heights at the fingers' seats.
pub(super) struct OutOfPlane {
    /// Per finger: the free-space normals of the edges it touches (part frame).
    pub(super) normals: Vec<Vec<Vector2<f64>>>,
    /// (z, rot x, rot y) of the part frame from the fingers' heights: 3 × m.
    pub(super) fit: DMatrix<f64>,
    /// +1 when the gripper's z axis is the part frame's, -1 when opposed.
    pub(super) up: f64,
    pub(super) thickness_mm: f64,
    pub(super) tan_half: f64,
    /// The cut faces of the one part every grasp takes, drawn once
    /// (`ErrorSources::same_part_every_grasp`).
    pub(super) one_part_faces: Option<(f64, Vector2<f64>)>,
}

impl OutOfPlane {
    /// `None` when the seats lie on one line (the tilt about it is free).
    pub(super) fn new(
        part: &PartModel,
        grasp: &Grasp,
        statics: &Statics,
        half_groove: f64,
        e: &ErrorSources,
    ) -> Option<Self> {
        let m = statics.fingers.len();
        let mut normals = vec![Vec::new(); m];
        let mut seats = vec![Vector2::zeros(); m];
        for (i, f) in grasp.fingers.iter().enumerate() {
            let points = &f.contacts_mm;
            seats[i] = points.iter().map(|q| q.coords).sum::<Vector2<f64>>() / points.len().max(1) as f64;
        }
        for c in &statics.contacts {
            normals[c.finger].push(c.edge.distance(&statics.fingers[c.finger].centre).1);
        }
        // A point (x, y) of the sheet rises by z + rx·y - ry·x.
        let a = DMatrix::from_fn(m, 3, |i, j| match j {
            0 => 1.0,
            1 => seats[i].y,
            _ => -seats[i].x,
        });
        let sv = a.clone().svd(false, false).singular_values;
        let (least, most) = sv.iter().fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(*v), h.max(*v)));
        if m < 3 || least < 1e-6 * most {
            return None;
        }
        let fit = a.pseudo_inverse(1e-12).ok()?;
        let up = if (grasp.gripper_in_part.rotation * nalgebra::Vector3::z()).z >= 0.0 { 1.0 } else { -1.0 };
        let one_part_faces = e
            .same_part_every_grasp
            .then(|| Self::cut_faces(e, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0x6375_745f_6661_6365)));
        Some(OutOfPlane {
            normals,
            fit,
            up,
            thickness_mm: part.thickness_mm,
            tan_half: half_groove.tan(),
            one_part_faces,
        })
    }

    /// A part's cut faces: its kerf's taper and the beam's lean (mm).
    pub(super) fn cut_faces(e: &ErrorSources, rng: &mut rand_chacha::ChaCha8Rng) -> (f64, Vector2<f64>) {
        let s = e.edge_squareness_std_mm;
        let taper = normal(rng, s);
        (taper, Vector2::new(normal(rng, s), normal(rng, s)))
    }

    /// One draw of the sources: the part's (z mm, rot x rad, rot y rad).
    pub(super) fn sample(&self, e: &ErrorSources, rng: &mut rand_chacha::ChaCha8Rng) -> [f64; 3] {
        // The cut faces of each grasp's part, or of the one part every grasp takes.
        let (taper, lean) = self.one_part_faces.unwrap_or_else(|| Self::cut_faces(e, rng));
        let tilt_std = e.finger_tilt_std_mrad * 1e-3;
        let heights: Vec<f64> = self
            .normals
            .iter()
            .map(|normals| {
                let h = normal(rng, e.finger_height_std_mm);
                let tilt = Vector2::new(normal(rng, tilt_std), normal(rng, tilt_std));
                // Δρ = ρ_bottom - ρ_top: the cut face's offset towards the
                // finger, and the axis leaning towards the edge (-n) at the top.
                let d_rho =
                    normals.iter().map(|n| -(taper + lean.dot(n)) - tilt.dot(n) * self.thickness_mm).sum::<f64>()
                        / normals.len().max(1) as f64;
                self.up * (h - d_rho * self.tan_half / 2.0)
            })
            .collect();
        let o = &self.fit * DVector::from_vec(heights);
        [o[0], o[1], o[2]]
    }
}
