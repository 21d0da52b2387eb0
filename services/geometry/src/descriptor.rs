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

use crate::loops::circle_polygon;
use nalgebra::Point2;
use rfa_shared::config::{parse_toml, ConfigError};
use rfa_shared::ids::PartId;
use rfa_shared::part::{LoopArc, LoopKind, PartError, PartLoop, PartModel};
use serde::Deserialize;
use std::path::{Path, PathBuf};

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
    /// Required for flat patterns; measured from a mesh when absent.
    #[serde(default)]
    thickness_mm: Option<f64>,
    #[serde(default)]
    material: String,
    /// Units of a DXF without `$INSUNITS` and of meshes (STL and OBJ carry
    /// none); inline loops are always mm.
    #[serde(default = "mm")]
    units: String,
    #[serde(default)]
    loops: Vec<LoopDesc>,
    /// A DXF flat pattern or an STL/OBJ mesh, relative to the descriptor.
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
    /// DXF: when given, only loops drawn entirely on these layers may be
    /// grasped (the outline included); the others are kept free.
    #[serde(default)]
    grasp_layers: Vec<String>,
    /// Bends of a flat pattern (inline loops or DXF): the part is folded
    /// and projected like a mesh.
    #[serde(default)]
    bends: Vec<crate::sheet3d::Bend>,
    /// 3-D parts: the fingers' direction in the model frame, from the palm
    /// into the sheet (default: chosen automatically).
    #[serde(default)]
    projection_direction: Option<[f64; 3]>,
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
    // Not a `source` field: the message carries the cause, and an error
    // chain would print it twice.
    #[error("{path}: {cause}")]
    Geometry { path: PathBuf, cause: PartError },
    /// The DXF flat pattern the descriptor names cannot be imported.
    #[error("{path}: {cause}")]
    Dxf { path: PathBuf, cause: crate::dxf_import::DxfError },
    /// The imported loops do not make one part (no contour, several
    /// outlines, an island).
    #[error("{path}: {cause}")]
    Loops { path: PathBuf, cause: crate::loops::LoopError },
    /// The mesh, the bends or the view do not make a sheet.
    #[error("{path}: {cause}")]
    Sheet { path: PathBuf, cause: crate::sheet3d::SheetError },
}

/// Reads and validates one descriptor.
///
/// Returns the part at version 1 (the store assigns versions).
/// Errors name the file, the loop and the coordinates (mm) at fault.
/// Import warnings (assumed units, merged duplicates) go to the log.
pub fn load_descriptor(path: &Path) -> Result<PartModel, DescriptorError> {
    let mut warnings = Vec::new();
    let part = load_descriptor_with_warnings(path, &mut warnings)?;
    for w in &warnings {
        tracing::warn!("{w}");
    }
    Ok(part)
}

/// [`load_descriptor`], handing the import warnings to the caller.
pub fn load_descriptor_with_warnings(path: &Path, warnings: &mut Vec<String>) -> Result<PartModel, DescriptorError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Io { path: path.to_path_buf(), cause })?;
    let part = parse_descriptor(path, &text, path.parent().unwrap_or(Path::new(".")), warnings)?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    if part.id.as_str() != stem {
        return Err(DescriptorError::Invalid {
            path: path.to_path_buf(),
            message: format!("id = {:?} must equal the file name {:?}", part.id.as_str(), stem),
        });
    }
    Ok(part)
}

/// A descriptor's text into a part; `source` files are found relative to `dir`.
pub fn parse_descriptor(
    path: &Path,
    text: &str,
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<PartModel, DescriptorError> {
    let d: Descriptor = parse_toml(path, text)?;
    let invalid = |message: String| DescriptorError::Invalid { path: path.to_path_buf(), message };
    let sheet_error = |cause| DescriptorError::Sheet { path: path.to_path_buf(), cause };
    let mut loops = Vec::new();
    let mut sheet = None;
    let mut thickness = d.thickness_mm;
    let mesh_scale = || {
        crate::dxf_import::units_scale(&d.units)
            .ok_or_else(|| invalid(format!("units = {:?} is not one of mm, cm, m, inch, foot", d.units)))
    };
    if let Some(src) = &d.source {
        if !d.loops.is_empty() {
            return Err(invalid("give either source (a DXF or mesh file) or [[loops]], not both".into()));
        }
        let file = dir.join(src);
        let ext = file.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
        match ext.as_str() {
            "dxf" => {
                let opts = crate::dxf_import::DxfOptions {
                    fallback_units: d.units.clone(),
                    layers: d.layers.clone(),
                    ignore_layers: d.ignore_layers.clone(),
                    chain_tolerance_mm: d.chain_tolerance_mm,
                };
                let (raw, report) = crate::dxf_import::import_dxf(&file, &opts)
                    .map_err(|cause| DescriptorError::Dxf { path: path.to_path_buf(), cause })?;
                warnings.extend(report.warnings.iter().cloned());
                if report.skipped_annotation + report.skipped_paper_space > 0 {
                    tracing::info!(
                        "{}: skipped {} annotation and {} paper-space entities",
                        file.display(),
                        report.skipped_annotation,
                        report.skipped_paper_space
                    );
                }
                let layers: Vec<Vec<String>> = raw.iter().map(|l| l.layers.clone()).collect();
                loops = crate::loops::classify_loops(raw, d.round_holes_graspable)
                    .map_err(|m| invalid(format!("{}: {m}", file.display())))?;
                if !d.grasp_layers.is_empty() {
                    for (l, on) in loops.iter_mut().zip(&layers) {
                        l.graspable = on.iter().all(|x| d.grasp_layers.contains(x));
                    }
                }
            }
            "stl" | "obj" => {
                if !d.bends.is_empty() {
                    return Err(invalid(
                        "bends apply to flat patterns; a mesh is already bent: remove [[bends]]".into(),
                    ));
                }
                let mesh = crate::sheet3d::load_mesh(&file, mesh_scale()?).map_err(sheet_error)?;
                let s = crate::sheet3d::analyse_mesh(&mesh, d.thickness_mm, &file.display().to_string())
                    .map_err(sheet_error)?;
                thickness = Some(s.thickness_mm);
                sheet = Some(s);
            }
            _ => return Err(invalid(format!("source = {src:?}: give a .dxf flat pattern or an .stl/.obj mesh"))),
        }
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
                let centre = Point2::new(c.centre_mm[0], c.centre_mm[1]);
                let v = circle_polygon(centre, c.radius_mm);
                let arc = LoopArc { first_vertex: 0, edge_count: v.len(), centre_mm: centre, radius_mm: c.radius_mm };
                let mut lp = PartLoop::new(l.kind, l.graspable, v);
                lp.arcs.push(arc);
                loops.push(lp);
                continue;
            }
            _ => return Err(invalid(format!("loops[{i}]: give exactly one of vertices_mm or circle"))),
        };
        loops.push(PartLoop::new(l.kind, l.graspable, vertices_mm));
    }
    let thickness_mm =
        thickness.ok_or_else(|| invalid("thickness_mm is missing (mm; required unless source is a mesh)".into()))?;
    if sheet.is_none() && !d.bends.is_empty() {
        // Validate the flat pattern first so a bad outline is reported as such.
        let mut flat = PartModel {
            id: d.id.clone(),
            version: 1,
            name: d.name.clone(),
            thickness_mm,
            material: d.material.clone(),
            loops: loops.clone(),
            source: path.display().to_string(),
            projection: None,
        };
        flat.validate().map_err(|cause| DescriptorError::Geometry { path: path.to_path_buf(), cause })?;
        sheet = Some(
            crate::sheet3d::fold(&flat.loops, &d.bends, thickness_mm, &path.display().to_string())
                .map_err(sheet_error)?,
        );
    }
    let mut projection = None;
    if let Some(sheet) = sheet {
        let (direction, automatic, mut notes) = match d.projection_direction {
            Some(v) => (nalgebra::Vector3::new(v[0], v[1], v[2]), false, Vec::new()),
            None => {
                let view = crate::sheet3d::choose_view(&sheet);
                (view.direction, true, view.notes)
            }
        };
        let (projected, proj) = crate::sheet3d::project(&sheet, direction, automatic).map_err(sheet_error)?;
        notes.extend(crate::sheet3d::hidden_notes(&sheet, &projected));
        warnings.extend(notes);
        // Holes on faces seen edge-on are not in this view's model.
        let (projected, edges): (Vec<_>, Vec<_>) =
            projected.into_iter().zip(&sheet.edges).filter(|(p, _)| !p.is_hidden()).unzip();
        let raw: Vec<crate::loops::ImportedLoop> = projected
            .iter()
            .zip(&edges)
            .map(|(p, e)| crate::loops::ImportedLoop {
                vertices_mm: p.vertices_mm.clone(),
                arcs: Vec::new(),
                // Graspability is decided already (round DXF holes included).
                from_circle: false,
                origin: e.origin.clone(),
                layers: Vec::new(),
            })
            .collect();
        let mut classified = crate::loops::classify_loops(raw, true)
            .map_err(|cause| DescriptorError::Loops { path: path.to_path_buf(), cause })?;
        for ((l, p), e) in classified.iter_mut().zip(projected).zip(&edges) {
            l.sheet_height_mm = p.sheet_height_mm;
            l.sheet_angle_rad = p.sheet_angle_rad;
            // A folded pattern keeps its loops' graspable flags (round DXF holes already decided).
            l.graspable = e.graspable;
        }
        loops = classified;
        projection = Some(proj);
    }
    let mut part = PartModel {
        id: d.id,
        version: 1,
        name: d.name,
        thickness_mm,
        material: d.material,
        loops,
        source: path.display().to_string(),
        projection,
    };
    part.validate().map_err(|cause| DescriptorError::Geometry { path: path.to_path_buf(), cause })?;
    Ok(part)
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
