//! DXF import benchmark: a perforated panel of 10 000 entities (a 1000-line
//! outline, 750 square cut-outs of loose lines, 2000 round holes and 1000
//! slots of lines and arcs), side by side with its baseline, the `dxf`
//! crate's parse of the same file. Run with `cargo bench --bench geometry`.
//!
//! "import" is what the geometry service does for a part: parse, explode,
//! sample arcs, remove duplicates, chain, classify by containment and
//! validate the part (no self-intersections, no touching loops).

use dxf::entities::*;
use dxf::Point;
#[path = "timing.rs"]
mod timing;
use timing::median_ms;

fn line(x1: f64, y1: f64, x2: f64, y2: f64) -> Entity {
    Entity::new(EntityType::Line(Line::new(Point::new(x1, y1, 0.0), Point::new(x2, y2, 0.0))))
}

fn panel(path: &std::path::Path) -> usize {
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2004;
    d.header.default_drawing_units = dxf::enums::Units::Millimeters;
    let (w, h) = (1000.0, 560.0);
    let mut n = 0;
    let mut add = |d: &mut dxf::Drawing, e: Entity| {
        d.add_entity(e);
        n += 1;
    };
    // Outline: 1000 lines, drawn in an interleaved order, every other one reversed.
    let per_side = [300usize, 200, 300, 200];
    let mut pts = Vec::new();
    for (side, &k) in per_side.iter().enumerate() {
        for i in 0..k {
            let t = i as f64 / k as f64;
            pts.push(match side {
                0 => (t * w, 0.0),
                1 => (w, t * h),
                2 => (w - t * w, h),
                _ => (0.0, h - t * h),
            });
        }
    }
    let m = pts.len();
    for i in (0..m).step_by(2).chain((1..m).step_by(2)) {
        let (a, b) = (pts[i], pts[(i + 1) % m]);
        let e = if i % 4 == 0 { line(b.0, b.1, a.0, a.1) } else { line(a.0, a.1, b.0, b.1) };
        add(&mut d, e);
    }
    // 3750 holes on a 75 x 50 grid of 13 x 11 mm cells.
    let mut kind = 0;
    for gx in 0..75 {
        for gy in 0..50 {
            let (cx, cy) = (12.0 + gx as f64 * 13.0, 10.0 + gy as f64 * 11.0);
            match kind % 15 {
                0..=2 => {
                    let s = 3.0;
                    for (a, b) in [((-s, -s), (s, -s)), ((s, s), (s, -s)), ((s, s), (-s, s)), ((-s, -s), (-s, s))] {
                        add(&mut d, line(cx + a.0, cy + a.1, cx + b.0, cy + b.1));
                    }
                }
                3..=10 => add(&mut d, Entity::new(EntityType::Circle(Circle::new(Point::new(cx, cy, 0.0), 2.5)))),
                _ => {
                    // A slot: two lines and two half-circle arcs.
                    let (l, r) = (3.0, 2.0);
                    add(&mut d, line(cx - l, cy - r, cx + l, cy - r));
                    add(&mut d, line(cx + l, cy + r, cx - l, cy + r));
                    add(&mut d, Entity::new(EntityType::Arc(Arc::new(Point::new(cx + l, cy, 0.0), r, -90.0, 90.0))));
                    add(&mut d, Entity::new(EntityType::Arc(Arc::new(Point::new(cx - l, cy, 0.0), r, 90.0, 270.0))));
                }
            }
            kind += 1;
        }
    }
    d.save_file(path).unwrap();
    n
}

fn main() {
    let dir = std::env::temp_dir().join(format!("rfa-bench-geometry-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dxf_path = dir.join("panel.dxf");
    let entities = panel(&dxf_path);
    std::fs::write(
        dir.join("panel.toml"),
        "id = \"panel\"\nthickness_mm = 1.0\nsource = \"panel.dxf\"\nround_holes_graspable = true\n",
    )
    .unwrap();
    let part = rfa_geometry::load_descriptor(&dir.join("panel.toml")).unwrap();
    let edges: usize = part.loops.iter().map(|l| l.vertices_mm.len()).sum();
    let runs = 7;
    let (mut parse, mut import) = (Vec::new(), Vec::new());
    // Interleaved so that drift affects both alike.
    for _ in 0..runs {
        parse.push(median_ms(|| drop(dxf::Drawing::load_file(&dxf_path).unwrap()), 1));
        import.push(median_ms(|| drop(rfa_geometry::load_descriptor(&dir.join("panel.toml")).unwrap()), 1));
    }
    parse.sort_by(f64::total_cmp);
    import.sort_by(f64::total_cmp);
    let (p, i) = (parse[runs / 2], import[runs / 2]);
    println!("DXF import, {entities} entities -> {} loops, {edges} edges ({runs} runs, median)", part.loops.len());
    println!("| step | median (ms) |");
    println!("|---|---|");
    println!("| dxf crate parse only (baseline) | {p:.1} |");
    println!("| rfa import (parse, chain, classify, validate) | {i:.1} |");
    println!("ratio import / parse: {:.2}", i / p);
    std::fs::remove_dir_all(&dir).ok();
}
