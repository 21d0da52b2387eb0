use super::*;
use dxf::entities::*;
use dxf::{LwPolylineVertex, Point};

fn line(x1: f64, y1: f64, x2: f64, y2: f64) -> Entity {
    Entity::new(EntityType::Line(Line::new(Point::new(x1, y1, 0.0), Point::new(x2, y2, 0.0))))
}

fn save(name: &str, entities: Vec<Entity>, units: dxf::enums::Units) -> std::path::PathBuf {
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2004;
    d.header.default_drawing_units = units;
    for e in entities {
        d.add_entity(e);
    }
    let p = std::env::temp_dir().join(format!("rfa-dxf-{}-{name}.dxf", std::process::id()));
    d.save_file(&p).unwrap();
    p
}

#[test]
fn loose_lines_chain_in_any_order_and_inches_scale() {
    // A 4 x 2 inch rectangle drawn as shuffled, reversed lines, and a hole.
    let p = save(
        "rect",
        vec![
            line(4.0, 0.0, 4.0, 2.0),
            line(0.0, 0.0, 4.0, 0.0),
            line(0.0, 2.0, 0.0, 0.0),
            line(0.0, 2.0, 4.0, 2.0),
            Entity::new(EntityType::Circle(Circle::new(Point::new(1.0, 1.0, 0.0), 0.25))),
        ],
        dxf::enums::Units::Inches,
    );
    let (loops, report) = import_dxf(&p, &DxfOptions::default()).unwrap();
    assert_eq!(loops.len(), 2);
    let _ = report;
    assert_eq!(loops.iter().map(|l| l.from_circle).collect::<Vec<_>>(), vec![false, true]);
    let xs: Vec<f64> = loops[0].vertices_mm.iter().map(|v| v.x).collect();
    assert!((xs.iter().cloned().fold(f64::MIN, f64::max) - 101.6).abs() < 1e-9);
}

#[test]
fn an_open_contour_is_an_error_with_coordinates() {
    let p = save(
        "open",
        vec![line(0.0, 0.0, 10.0, 0.0), line(10.0, 0.0, 10.0, 10.0), line(10.0, 10.0, 0.0, 10.5)],
        dxf::enums::Units::Millimeters,
    );
    let e = import_dxf(&p, &DxfOptions::default()).unwrap_err();
    assert!(matches!(e, DxfError::Contour(_)), "{e}");
    let e = e.to_string();
    assert!(e.contains("open contour") && e.contains("mm"), "{e}");
}

#[test]
fn arc_ends_rounded_off_their_circle_stay_exact_arcs() {
    // A CAD export's rounding: the lines meet the corner arc 1e-5 mm off
    // its circle, far inside the chain tolerance.
    let arc = Entity::new(EntityType::Arc(Arc::new(Point::new(35.0, 25.0, 0.0), 5.0, 0.0, 90.0)));
    let p = save(
        "rounded",
        vec![
            line(0.0, 0.0, 40.0, 0.0),
            line(40.0, 0.0, 40.0, 25.0 - 1e-5),
            arc,
            line(35.0 + 1e-5, 30.0, 0.0, 30.0),
            line(0.0, 30.0, 0.0, 0.0),
        ],
        dxf::enums::Units::Millimeters,
    );
    let (loops, _) = import_dxf(&p, &DxfOptions::default()).unwrap();
    assert_eq!(loops[0].arcs.len(), 1, "the arc stays exact");
    let mut outline =
        rfa_shared::part::PartLoop::new(rfa_shared::part::LoopKind::Outer, false, loops[0].vertices_mm.clone());
    outline.arcs = loops[0].arcs.clone();
    rfa_shared::part::PartModel::from_loops("rounded", 1.0, vec![outline]).expect("a valid part");
}

#[test]
fn a_bulged_polyline_is_an_exact_arc() {
    // A closed LWPOLYLINE: a 20 mm slot with semicircular ends (bulge 1).
    let mut lw = LwPolyline::default();
    lw.flags = 1;
    for (x, y, b) in [(0.0, 0.0, 0.0), (20.0, 0.0, 1.0), (20.0, 10.0, 0.0), (0.0, 10.0, 1.0)] {
        lw.vertices.push(LwPolylineVertex { x, y, bulge: b, ..Default::default() });
    }
    let p = save("slot", vec![Entity::new(EntityType::LwPolyline(lw))], dxf::enums::Units::Millimeters);
    let (loops, _) = import_dxf(&p, &DxfOptions::default()).unwrap();
    let max_x = loops[0].vertices_mm.iter().map(|v| v.x).fold(f64::MIN, f64::max);
    assert!((max_x - 25.0).abs() < 0.01, "{max_x}");
}
