//! DXF flat patterns into part loops (mm).
//!
//! ## Entry points
//! - [`import_dxf`]: a file into closed loops with their exact arcs, and a
//!   [`DxfReport`] of what was skipped, merged or assumed.
//! - [`crate::loops::classify_loops`] (not here: meshes' loops use it too)
//!   turns the imported loops into one outline and its holes.
//!
//! ## What is read
//! LINE, ARC, CIRCLE, ELLIPSE (full or partial), LWPOLYLINE and old-style
//! 2-D/3-D POLYLINE with bulges (exact arcs), SPLINE (control points with
//! knots and weights, or fit points only), and INSERT: blocks exploded with
//! their transform (base point, scale, rotation, column/row arrays, nested,
//! extrusion), entities on layer `0` inside a block taking the INSERT's
//! layer. Entities with extrusion (0, 0, −1) (mirrored object coordinates)
//! are placed correctly; anything not parallel to the XY plane is refused.
//! Text, dimensions, hatches and other annotation are skipped and counted;
//! so are bend lines, by their layer's name ([`is_bend_line_layer`]), with
//! a warning giving their end points. An entity that breaks the chain on
//! a layer of its own is named with the `ignore_layers` entry that drops it.
//! Any other entity is refused with its handle and layer, so a drawing is
//! never imported with pieces silently missing.
//!
//! Arcs stay exact: their samples (chord error ≤
//! [`crate::loops::CIRCLE_CHORD_ERROR_MM`]) carry a
//! [`rfa_shared::part::LoopArc`]. Ellipses and splines, which have no exact
//! form in the part model, are sampled finer ([`CURVE_CHORD_ERROR_MM`]).
//! An arc under a non-uniform block scale becomes an ellipse and is sampled.
//!
//! ## Normalisation
//! Units: `$INSUNITS` inch, foot, cm, m are scaled to mm; unitless files use
//! the descriptor's `units` with a warning giving the part's size in mm.
//! Duplicate edges (same line or arc twice) and overlapping collinear lines
//! are removed or merged, with a warning at their location. Loose pieces
//! are chained into closed loops end to end within `chain_tolerance_mm`, in
//! any order and direction; an end that meets no other end, or a point
//! where three or more ends meet, is an error with its coordinates.
//!
//! ## Layout
//! This module: options, report, units, the import's driver; `entities`:
//! reading entities and exploding blocks into pieces; `curves`: sampling
//! arcs, ellipses and splines; `chain`: duplicates removed, pieces chained
//! into loops.
//!
//! Performance: O(E log E) in the number of entities (hashed end points,
//! boxes pruning the containment and no-touching checks); `cargo bench
//! --bench geometry` measures a 10 000-entity drawing against its parse.

use nalgebra::{Matrix2, Point2, Vector2};
use std::collections::HashMap;
use std::f64::consts::TAU;
use std::path::Path;

/// Largest distance (mm) between an ellipse or spline and its samples.
pub const CURVE_CHORD_ERROR_MM: f64 = 0.0001;

/// Nested INSERTs deeper than this are taken for a cycle.
const MAX_BLOCK_DEPTH: usize = 16;

#[derive(Debug, Clone)]
pub struct DxfOptions {
    /// Units of a file without `$INSUNITS` ("mm", "inch", "m", "cm").
    pub fallback_units: String,
    /// Only these layers hold geometry (empty: all but `ignore_layers`).
    pub layers: Vec<String>,
    pub ignore_layers: Vec<String>,
    pub chain_tolerance_mm: f64,
}

impl Default for DxfOptions {
    fn default() -> Self {
        DxfOptions { fallback_units: "mm".into(), layers: vec![], ignore_layers: vec![], chain_tolerance_mm: 0.001 }
    }
}

/// What the import did besides producing loops.
#[derive(Debug, Default, Clone)]
pub struct DxfReport {
    /// Geometry entities read (after exploding blocks).
    pub entities_read: usize,
    pub skipped_annotation: usize,
    pub skipped_by_layer: usize,
    /// Entities on layers named for bend lines ([`is_bend_line_layer`]),
    /// skipped unless `layers` lists them.
    pub skipped_bend_lines: usize,
    /// Those layers, and the first bend lines' end points (mm), for the
    /// warning that says where they are.
    pub bend_line_layers: Vec<String>,
    pub bend_lines_mm: Vec<[Point2<f64>; 2]>,
    pub skipped_paper_space: usize,
    /// Duplicate edges removed and overlapping lines merged.
    pub duplicates_removed: usize,
    pub overlaps_merged: usize,
    pub warnings: Vec<String>,
}

/// mm per unit for a units name of the descriptor.
pub fn units_scale(name: &str) -> Option<f64> {
    match name {
        "mm" | "millimeter" | "millimetre" => Some(1.0),
        "cm" => Some(10.0),
        "m" | "meter" | "metre" => Some(1000.0),
        "inch" | "in" => Some(25.4),
        "foot" | "ft" => Some(304.8),
        _ => None,
    }
}

/// A 2-D affine map p ↦ m p + t (drawing units to mm, block transforms).
#[derive(Debug, Clone, Copy)]
struct Affine {
    m: Matrix2<f64>,
    t: Vector2<f64>,
}

impl Affine {
    fn scale(s: f64) -> Affine {
        Affine { m: Matrix2::identity() * s, t: Vector2::zeros() }
    }
    fn apply(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::from(self.m * p.coords + self.t)
    }
    /// self ∘ other: apply `other` first.
    fn then_after(&self, other: &Affine) -> Affine {
        Affine { m: self.m * other.m, t: self.m * other.t + self.t }
    }
    /// The uniform scale when the map keeps circles circles.
    fn conformal_scale(&self) -> Option<f64> {
        let g = self.m.transpose() * self.m;
        let s2 = (g[(0, 0)] + g[(1, 1)]) / 2.0;
        let tol = 1e-9 * s2.max(1e-300);
        ((g[(0, 0)] - g[(1, 1)]).abs() < tol && g[(0, 1)].abs() < tol).then(|| s2.sqrt())
    }
    fn mirrors(&self) -> bool {
        self.m.determinant() < 0.0
    }
}

/// Object coordinates of an entity with this extrusion direction, in the
/// world XY plane (the DXF arbitrary-axis algorithm for N = (0, 0, ±1)).
fn ocs(nz: f64, nx: f64, ny: f64, what: &str) -> Result<Affine, String> {
    if nx.abs() > 1e-9 || ny.abs() > 1e-9 || (nz.abs() - 1.0).abs() > 1e-9 {
        return Err(format!(
            "{what} is not in the XY plane (extrusion direction ({nx}, {ny}, {nz})); flatten the drawing to 2-D"
        ));
    }
    Ok(Affine { m: Matrix2::new(nz.signum(), 0.0, 0.0, 1.0), t: Vector2::zeros() })
}

/// One piece of an outline before chaining.
#[derive(Debug, Clone)]
struct Piece {
    pts: Vec<Point2<f64>>,
    arc: Option<(Point2<f64>, f64)>,
    circle: bool,
    origin: std::rc::Rc<str>,
    /// Set after the entity is read (blocks: the effective layer).
    layer: Option<std::rc::Rc<str>>,
}

pub use crate::loops::ImportedLoop;

mod chain;
mod curves;
mod entities;
#[cfg(test)]
mod tests;

/// Collects the pieces of one drawing, exploding blocks.
struct Reader<'a> {
    blocks: HashMap<&'a str, &'a dxf::Block>,
    opts: &'a DxfOptions,
    file: String,
    report: DxfReport,
    pieces: Vec<Piece>,
    /// Entity kinds not read: count and the first one's description.
    unsupported: std::collections::BTreeMap<String, (usize, String)>,
}

/// Layer names for a message: `"A", "B"`.
fn quoted<'s>(layers: impl IntoIterator<Item = &'s str>) -> String {
    layers.into_iter().map(|l| format!("{l:?}")).collect::<Vec<_>>().join(", ")
}

/// Whether a layer's name marks the bend lines of a flat pattern, as CAD
/// exports them (BEND, BENDLINES, BEND_UP, BEND-DOWN, IV_BEND, "Bend
/// lines", FOLD, ...): case and separators aside, it names a bend or a fold.
/// Bend lines cross the part and are not cut edges.
pub fn is_bend_line_layer(layer: &str) -> bool {
    let letters: String = layer.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_uppercase();
    letters.contains("BEND") || letters.contains("FOLD")
}

/// Why a DXF file cannot be imported. Every message names the file, and
/// where it can the entity (kind, handle, layer, block path) or the point
/// (mm), and the setting or the edit that fixes it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DxfError {
    /// The file cannot be read from disk.
    #[error("{file}: cannot read: {message}")]
    Read { file: String, message: String },
    /// Not a complete DXF file the reader can parse: cut short (no EOF
    /// marker), a syntax error (with its DXF line), a damaged value.
    #[error("{file}: {message}")]
    Unreadable { file: String, message: String },
    /// The drawing's `$INSUNITS` is not supported, or the descriptor's
    /// fallback `units` is unknown.
    #[error("{file}: {message}")]
    Units { file: String, message: String },
    /// One entity cannot be used (off the XY plane, a zero radius or
    /// scale, a damaged spline, a mesh, an unknown block): the message
    /// starts with the file and the entity.
    #[error("{0}")]
    Entity(String),
    /// Entities of kinds this importer does not read, by kind with the
    /// first of each.
    #[error("{file}: {count} entities this importer does not read: {}; the readable kinds are LINE, ARC, CIRCLE, ELLIPSE, LWPOLYLINE, POLYLINE, SPLINE and INSERT: explode or convert them, or move them to a layer in ignore_layers", .kinds.join(", "))]
    Unsupported { file: String, count: usize, kinds: Vec<String> },
    /// The pieces do not chain into closed loops: an open end (with the
    /// gap to the nearest end, mm) or three or more ends at one point.
    #[error("{0}")]
    Contour(String),
    /// The only geometry is on layers taken for bend lines by their names.
    #[error("{file}: no closed contour: the only geometry is on layers {layers} that were taken for bend lines by their names and skipped; list the part's layers in layers")]
    OnlyBendLines { file: String, layers: String },
}

/// Imports the closed loops of a DXF file (mm).
///
/// # Errors
/// [`DxfError`]: unreadable or truncated file (with the line), unsupported
/// units or entities, curves off the XY plane, open contours with the gap,
/// three or more ends at one point.
pub fn import_dxf(path: &Path, opts: &DxfOptions) -> Result<(Vec<ImportedLoop>, DxfReport), DxfError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| DxfError::Read { file: file.clone(), message: e.to_string() })?;
    let unreadable = |message: String| DxfError::Unreadable { file: file.clone(), message };
    let text = String::from_utf8_lossy(&bytes);
    // The dxf crate accepts a file cut short; a complete ASCII DXF ends with EOF.
    let is_binary = bytes.starts_with(b"AutoCAD Binary DXF");
    if !is_binary {
        let lines = text.lines().count();
        if text.lines().rev().find(|l| !l.trim().is_empty()).map(str::trim) != Some("EOF") {
            return Err(unreadable(format!(
                "truncated: the file ends at line {lines} without the EOF marker; save or copy it again"
            )));
        }
    }
    // The dxf crate panics on some damaged values (a header date past the
    // calendar's end): that is a bad file, reported as one, never a crash of
    // the service that loads it.
    let loaded = std::panic::catch_unwind(|| dxf::Drawing::load(&mut std::io::Cursor::new(&bytes)));
    let drawing = match loaded {
        Ok(loaded) => {
            loaded.map_err(|e| unreadable(format!("not a readable DXF file: {e} (line numbers count DXF lines)")))?
        }
        Err(panic) => {
            let why = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("no message");
            return Err(unreadable(format!(
                "not a readable DXF file: the DXF reader gave up on a damaged value ({why}); export the drawing again"
            )));
        }
    };
    let mut report = DxfReport::default();
    use dxf::enums::Units;
    let (scale, unitless) = match drawing.header.default_drawing_units {
        Units::Millimeters => (1.0, false),
        Units::Centimeters => (10.0, false),
        Units::Meters => (1000.0, false),
        Units::Inches => (25.4, false),
        Units::Feet => (304.8, false),
        Units::Unitless => (
            units_scale(&opts.fallback_units).ok_or_else(|| DxfError::Units {
                file: file.clone(),
                message: format!(
                    "units = {:?} is not one of mm, cm, m, inch, foot; fix units in the descriptor",
                    opts.fallback_units
                ),
            })?,
            true,
        ),
        other => {
            return Err(DxfError::Units {
                file,
                message: format!("$INSUNITS = {other:?} is not supported; save the drawing in mm or inch"),
            })
        }
    };
    let mut reader = Reader {
        blocks: drawing.blocks().map(|b| (b.name.as_str(), b)).collect(),
        opts,
        file: file.clone(),
        report,
        pieces: Vec::new(),
        unsupported: Default::default(),
    };
    let top: Vec<&dxf::entities::Entity> = drawing.entities().collect();
    reader.entities(&top, &Affine::scale(scale), None, "", 0).map_err(DxfError::Entity)?;
    let Reader { mut pieces, report: r, unsupported, .. } = reader;
    report = r;
    if !unsupported.is_empty() {
        let kinds: Vec<String> =
            unsupported.iter().map(|(k, (n, first))| format!("{n} {k} (first: {first})")).collect();
        return Err(DxfError::Unsupported { file, count: unsupported.values().map(|v| v.0).sum::<usize>(), kinds });
    }
    if unitless {
        let (lo, hi) = rfa_shared::part::bounds_mm(pieces.iter().flat_map(|p| p.pts.iter().copied()));
        report.warnings.push(format!(
            "{file}: $INSUNITS missing or unitless; assumed units = {:?} from the descriptor, which makes the drawing {:.3} x {:.3} mm",
            opts.fallback_units,
            hi.x - lo.x,
            hi.y - lo.y
        ));
    }
    if report.skipped_bend_lines > 0 {
        let lines: Vec<String> = report
            .bend_lines_mm
            .iter()
            .map(|[a, b]| format!("({:.3}, {:.3})-({:.3}, {:.3}) mm", a.x, a.y, b.x, b.y))
            .collect();
        report.warnings.push(format!(
            "{file}: skipped {} bend line(s) on layer(s) {} ({}{}): bend lines cross a flat pattern and are not cut edges; to fold the part along them give [[bends]] with their line_mm in the descriptor; to read them as geometry list the layers in layers",
            report.skipped_bend_lines,
            quoted(report.bend_line_layers.iter().map(String::as_str)),
            lines.join(", "),
            if report.skipped_bend_lines > lines.len() { ", ..." } else { "" }
        ));
    }
    let tol = opts.chain_tolerance_mm;
    chain::remove_duplicates(&mut pieces, tol, &mut report);
    let loops = chain::chain(pieces, tol).map_err(DxfError::Contour)?;
    if loops.is_empty() && report.skipped_bend_lines > 0 {
        return Err(DxfError::OnlyBendLines {
            file,
            layers: quoted(report.bend_line_layers.iter().map(String::as_str)),
        });
    }
    Ok((loops, report))
}
