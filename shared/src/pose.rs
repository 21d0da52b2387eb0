//! Poses: nalgebra `Isometry3<f64>`, translations in millimetres, rotations in
//! radians. On the wire a pose is
//! `{"translation_mm": [x, y, z], "rotation_xyzw": [qx, qy, qz, qw]}`
//! (a unit quaternion, scalar last), readable from any language.

use nalgebra::{Isometry2, Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// JSON wire form of a pose.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct PoseWire {
    pub translation_mm: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseWire {
    fn from(p: &Isometry3<f64>) -> Self {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        PoseWire { translation_mm: [t.x, t.y, t.z], rotation_xyzw: [q.i, q.j, q.k, q.w] }
    }
}

impl From<PoseWire> for Isometry3<f64> {
    fn from(w: PoseWire) -> Self {
        let [x, y, z, qw_last] = [w.rotation_xyzw[0], w.rotation_xyzw[1], w.rotation_xyzw[2], w.rotation_xyzw[3]];
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw_last, x, y, z));
        Isometry3::from_parts(Translation3::from(Vector3::from(w.translation_mm)), q)
    }
}

/// `#[serde(with = "rfa_shared::pose::wire")]` for `Isometry3<f64>` fields.
pub mod wire {
    use super::*;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
        PoseWire::from(p).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f64>, D::Error> {
        let w = PoseWire::deserialize(d)?;
        let n = w.rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(n > 1e-9) || !n.is_finite() || w.translation_mm.iter().any(|v| !v.is_finite()) {
            return Err(serde::de::Error::custom(
                "pose must have finite translation_mm and a non-zero rotation_xyzw quaternion",
            ));
        }
        Ok(w.into())
    }
}

/// `#[serde(default, with = "rfa_shared::pose::wire_option")]` for
/// `Option<Isometry3<f64>>` fields: `null` or absent is `None`.
pub mod wire_option {
    use super::*;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Option<Isometry3<f64>>, s: S) -> Result<S::Ok, S::Error> {
        p.as_ref().map(PoseWire::from).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Isometry3<f64>>, D::Error> {
        #[derive(Deserialize)]
        struct Checked(#[serde(with = "super::wire")] Isometry3<f64>);
        Ok(Option::<Checked>::deserialize(d)?.map(|c| c.0))
    }
}

/// A planar pose (x, y in mm, rotation about z in rad) lifted into 3-D at z = 0.
pub fn planar(x_mm: f64, y_mm: f64, rz_rad: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(x_mm, y_mm, 0.0), Vector3::new(0.0, 0.0, rz_rad))
}

/// The in-plane part of a pose (drops z, roll and pitch).
pub fn to_planar(p: &Isometry3<f64>) -> Isometry2<f64> {
    let t = p.translation.vector;
    let (_, _, yaw) = p.rotation.euler_angles();
    Isometry2::new(Vector2::new(t.x, t.y), yaw)
}

/// Lifts a planar pose into 3-D at z = 0.
pub fn from_planar(p: &Isometry2<f64>) -> Isometry3<f64> {
    planar(p.translation.vector.x, p.translation.vector.y, p.rotation.angle())
}

/// Six error components of `actual` relative to `nominal`, expressed in the
/// nominal frame: translations in mm (x, y, z), rotations in rad (rx, ry, rz)
/// as the rotation vector of `nominal⁻¹ · actual`.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct PoseError6 {
    pub x_mm: f64,
    pub y_mm: f64,
    pub z_mm: f64,
    pub rx_rad: f64,
    pub ry_rad: f64,
    pub rz_rad: f64,
}

impl PoseError6 {
    pub fn between(nominal: &Isometry3<f64>, actual: &Isometry3<f64>) -> Self {
        let d = nominal.inverse() * actual;
        let t = d.translation.vector;
        let r = d.rotation.scaled_axis();
        PoseError6 { x_mm: t.x, y_mm: t.y, z_mm: t.z, rx_rad: r.x, ry_rad: r.y, rz_rad: r.z }
    }

    /// The error as a pose in the nominal frame, undoing [`PoseError6::between`]:
    /// `actual = nominal * error.as_pose()`.
    pub fn as_pose(&self) -> Isometry3<f64> {
        Isometry3::new(
            Vector3::new(self.x_mm, self.y_mm, self.z_mm),
            Vector3::new(self.rx_rad, self.ry_rad, self.rz_rad),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_round_trip_and_error_components() {
        let p = Isometry3::new(Vector3::new(1.0, -2.0, 3.5), Vector3::new(0.01, -0.02, 0.3));
        #[derive(Serialize, Deserialize)]
        struct W(#[serde(with = "wire")] Isometry3<f64>);
        let json = serde_json::to_string(&W(p)).unwrap();
        assert!(json.contains("translation_mm"));
        let back: W = serde_json::from_str(&json).unwrap();
        assert!((back.0.to_homogeneous() - p.to_homogeneous()).norm() < 1e-12);
        let e = PoseError6::between(&p, &(p * planar(0.1, 0.0, 0.002)));
        assert!((e.x_mm - 0.1).abs() < 1e-12 && (e.rz_rad - 0.002).abs() < 1e-12);
        let actual = p * Isometry3::new(Vector3::new(0.3, -0.1, 0.05), Vector3::new(0.004, -0.003, 0.02));
        let undone = p * PoseError6::between(&p, &actual).as_pose();
        assert!((undone.to_homogeneous() - actual.to_homogeneous()).norm() < 1e-12);
        assert!(serde_json::from_str::<W>(r#"{"translation_mm":[0,0,0],"rotation_xyzw":[0,0,0,0]}"#).is_err());
    }
}
