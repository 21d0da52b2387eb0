//! Part descriptors: `cell-config/parts/<id>.toml`.
//!
//! ```toml
//! id = "plate"                 # must equal the file stem
//! name = "Flat plate with a cut-out"
//! thickness_mm = 1.5
//! material = "DC04 steel"
//!
//! [[loops]]                    # exactly one outer loop
//! kind = "outer"
//! vertices_mm = [[0, 0], [200, 0], [200, 150], [0, 150]]
//!
//! [[loops]]                    # holes: a polygon ...
//! kind = "hole"
//! graspable = true
//! vertices_mm = [[60, 40], [140, 40], [140, 100], [60, 100]]
//!
//! [[loops]]                    # ... or a circle
//! kind = "hole"
//! circle = { centre_mm = [30, 30], radius_mm = 5 }
//! ```
//! Orientation is free (it is normalised); see `docs/parts.md`.

use nalgebra::Point2;
use rfa_shared::config::{parse_toml, ConfigError};
use rfa_shared::ids::PartId;
use rfa_shared::part::{LoopKind, PartError, PartLoop, PartModel};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Largest distance between a circle and its polygon (mm).
pub const CIRCLE_CHORD_ERROR_MM: f64 = 0.005;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Circle {
    centre_mm: [f64; 2],
    radius_mm: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoopDesc {
    kind: LoopKind,
    /// Holes are graspable unless marked otherwise; the outline too.
    #[serde(default = "yes")]
    graspable: bool,
    #[serde(default)]
    vertices_mm: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    circle: Option<Circle>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Descriptor {
    id: PartId,
    #[serde(default)]
    name: String,
    thickness_mm: f64,
    #[serde(default)]
    material: String,
    /// Units of inline loops (mm only) and of a DXF without `$INSUNITS`.
    #[serde(default = "mm")]
    units: String,
    #[serde(default)]
    loops: Vec<LoopDesc>,
    /// A DXF flat pattern, relative to the descriptor's directory.
    #[serde(default)]
    source: Option<String>,
    /// DXF layers that hold geometry (default: all).
    #[serde(default)]
    layers: Vec<String>,
    #[serde(default)]
    ignore_layers: Vec<String>,
    #[serde(default = "default_chain_tolerance")]
    chain_tolerance_mm: f64,
    /// Whether DXF circles (usually rivet and locating holes) may be grasped.
    #[serde(default)]
    round_holes_graspable: bool,
}

fn default_chain_tolerance() -> f64 {
    0.001
}

fn mm() -> String {
    "mm".into()
}

#[derive(Debug, thiserror::Error)]
pub enum DescriptorError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Geometry { path: PathBuf, source: PartError },
}

/// Reads and validates one descriptor.
///
/// Returns the part at version 1 (the store assigns versions).
/// Errors name the file, the loop and the coordinates (mm) at fault.
pub fn load_descriptor(path: &Path) -> Result<PartModel, DescriptorError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Io { path: path.to_path_buf(), cause })?;
    let d: Descriptor = parse_toml(path, &text)?;
    let invalid = |message: String| DescriptorError::Invalid { path: path.to_path_buf(), message };
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    if d.id.as_str() != stem {
        return Err(invalid(format!("id = {:?} must equal the file name {:?}", d.id.as_str(), stem)));
    }
    let mut loops = Vec::new();
    if let Some(src) = &d.source {
        if !d.loops.is_empty() {
            return Err(invalid("give either source (a DXF file) or [[loops]], not both".into()));
        }
        let file = path.parent().unwrap_or(Path::new(".")).join(src);
        if !src.to_ascii_lowercase().ends_with(".dxf") {
            return Err(invalid(format!("source = {src:?}: only DXF flat patterns are imported in this version")));
        }
        let opts = crate::dxf_import::DxfOptions {
            fallback_units: d.units.clone(),
            layers: d.layers.clone(),
            ignore_layers: d.ignore_layers.clone(),
            chain_tolerance_mm: d.chain_tolerance_mm,
        };
        let (raw, report) = crate::dxf_import::import_dxf(&file, &opts).map_err(|m| invalid(m))?;
        for w in &report.warnings {
            tracing::warn!("{w}");
        }
        if report.skipped_annotation > 0 {
            tracing::info!("{}: skipped {} annotation entities", file.display(), report.skipped_annotation);
        }
        loops = crate::dxf_import::classify_loops(raw, &report, d.round_holes_graspable)
            .ok_or_else(|| invalid(format!("{}: no closed loop found", file.display())))?;
    } else if d.units != "mm" {
        return Err(invalid(format!("units = {:?}: inline loops are in mm; set units = \"mm\"", d.units)));
    }
    for (i, l) in d.loops.into_iter().enumerate() {
        let vertices_mm = match (l.vertices_mm, l.circle) {
            (Some(v), None) => v.into_iter().map(|[x, y]| Point2::new(x, y)).collect(),
            (None, Some(c)) => {
                if !(c.radius_mm > 0.0) {
                    return Err(invalid(format!("loops[{i}].circle.radius_mm = {} must be positive", c.radius_mm)));
                }
                circle_polygon(Point2::new(c.centre_mm[0], c.centre_mm[1]), c.radius_mm)
            }
            _ => return Err(invalid(format!("loops[{i}]: give exactly one of vertices_mm or circle"))),
        };
        loops.push(PartLoop { kind: l.kind, graspable: l.graspable, vertices_mm });
    }
    let mut part = PartModel {
        id: d.id,
        version: 1,
        name: d.name,
        thickness_mm: d.thickness_mm,
        material: d.material,
        loops,
        source: path.display().to_string(),
    };
    part.validate().map_err(|source| DescriptorError::Geometry { path: path.to_path_buf(), source })?;
    Ok(part)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn loads_polygon_and_circle_loops() {
        let dir = std::env::temp_dir().join(format!("rfa-geom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = write(
            &dir,
            "p.toml",
            r#"
id = "p"
thickness_mm = 1.0
[[loops]]
kind = "outer"
vertices_mm = [[0,0],[100,0],[100,50],[0,50]]
[[loops]]
kind = "hole"
circle = { centre_mm = [20, 20], radius_mm = 5 }
"#,
        );
        let part = load_descriptor(&p).unwrap();
        assert_eq!(part.loops.len(), 2);
        let hole = &part.loops[1];
        assert!(hole.signed_area_mm2() < 0.0);
        let area = -hole.signed_area_mm2();
        assert!((area - std::f64::consts::PI * 25.0).abs() < 0.2, "{area}");

        let bad = write(
            &dir,
            "q.toml",
            "id = \"q\"\nthickness_mm = 1.0\n[[loops]]\nkind = \"outer\"\nvertices_mm = [[0,0],[10,0]]\n",
        );
        let e = load_descriptor(&bad).unwrap_err().to_string();
        assert!(e.contains("q.toml") && e.contains("at least 3"), "{e}");

        let typo = write(&dir, "r.toml", "id = \"r\"\nthickness = 1.0\n");
        let e = load_descriptor(&typo).unwrap_err().to_string();
        assert!(e.contains("r.toml") && e.contains("line"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
