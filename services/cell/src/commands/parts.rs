//! `rfa parts check`: a descriptor or a CAD file imported, validated and
//! summarised.

use std::path::PathBuf;
use std::process::ExitCode;

/// `rfa parts check FILE`: exit 0 with the summary, 1 with the import's error.
pub fn parts_check(file: PathBuf, units: String, json: bool) -> anyhow::Result<ExitCode> {
    let (part, warnings) = match rfa_geometry::inspect::load_any(&file, &units) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::FAILURE);
        }
    };
    let s = rfa_geometry::inspect::summarize(&part, warnings);
    if json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(ExitCode::SUCCESS);
    }
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let b = s.outer.bbox;
    println!(
        "part {}: {:.3} x {:.3} mm, {} mm thick; outline [{:.3}, {:.3}]-[{:.3}, {:.3}] mm, area {:.3} mm2{}",
        s.part,
        s.size_mm[0],
        s.size_mm[1],
        s.thickness_mm,
        b[0],
        b[1],
        b[2],
        b[3],
        s.outer.area,
        if s.outer.graspable { ", graspable" } else { "" }
    );
    if let Some(p) = &s.projection {
        println!(
            "  projected from 3-D along ({:.4}, {:.4}, {:.4}) ({})",
            p.direction[0],
            p.direction[1],
            p.direction[2],
            if p.automatic { "chosen automatically" } else { "projection_direction" }
        );
    }
    for (i, h) in s.holes.iter().enumerate() {
        print!(
            "  hole {i}: {} {}, centre ({:.3}, {:.3}) mm, size {:.3} x {:.3} mm, area {:.3} mm2, inscribed circle {:.3} mm",
            h.kind,
            if h.graspable { "graspable" } else { "kept free" },
            h.centroid[0],
            h.centroid[1],
            h.size_mm[0],
            h.size_mm[1],
            h.area,
            h.inscribed_diameter
        );
        if let (Some([lo, hi]), Some(a)) = (h.sheet_height_mm, h.sheet_angle_rad) {
            print!(", sheet height {lo:.3}-{hi:.3} mm, sheet angle up to {a:.4} rad");
        }
        println!();
    }
    println!("  net area {:.3} mm2", s.net_area);
    Ok(ExitCode::SUCCESS)
}
