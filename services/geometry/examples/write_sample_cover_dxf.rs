//! Writes the shipped sample `cell-config/parts/cover.dxf`, or the file
//! given as the first argument:
//!
//! ```text
//! cargo run --release -p rfa-geometry --example write_sample_cover_dxf [-- OUT.dxf]
//! ```
//!
//! An outline as one LWPOLYLINE with rounded corners, a cut-out drawn as
//! loose LINEs and ARCs (1 mm laser fillets), rivet holes as CIRCLEs and a
//! TEXT label, in mm: every way a laser-cut flat pattern arrives from CAD.

fn main() {
    use dxf::entities::*;
    use dxf::{LwPolylineVertex, Point};
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2004;
    d.header.default_drawing_units = dxf::enums::Units::Millimeters;
    // Outline 180 x 120 with 5 mm corner radii: bulge tan(90°/4).
    let b = (std::f64::consts::FRAC_PI_2 / 4.0).tan();
    let mut lw = LwPolyline::default();
    lw.flags = 1;
    for (x, y, bulge) in [
        (5.0, 0.0, 0.0),
        (175.0, 0.0, b),
        (180.0, 5.0, 0.0),
        (180.0, 115.0, b),
        (175.0, 120.0, 0.0),
        (5.0, 120.0, b),
        (0.0, 115.0, 0.0),
        (0.0, 5.0, b),
    ] {
        lw.vertices.push(LwPolylineVertex { x, y, bulge, ..Default::default() });
    }
    let mut outline = Entity::new(EntityType::LwPolyline(lw));
    outline.common.layer = "OUTLINE".into();
    d.add_entity(outline);
    // Trapezoid cut-out (40,30) (140,30) (125,90) (55,90) with 1 mm fillets:
    // lines between tangent points, arcs at the corners.
    let corners = [(40.0f64, 30.0f64), (140.0, 30.0), (125.0, 90.0), (55.0, 90.0)];
    let r = 1.0;
    let n = corners.len();
    let mut tangents = Vec::new();
    for i in 0..n {
        let p = nalgebra::Vector2::new(corners[i].0, corners[i].1);
        let a = nalgebra::Vector2::new(corners[(i + n - 1) % n].0, corners[(i + n - 1) % n].1);
        let c = nalgebra::Vector2::new(corners[(i + 1) % n].0, corners[(i + 1) % n].1);
        let (u, w) = ((a - p).normalize(), (c - p).normalize());
        let half = u.angle(&w) / 2.0;
        let dist = r / half.tan();
        let centre = p + (u + w).normalize() * (r / half.sin());
        tangents.push((p + u * dist, p + w * dist, centre));
    }
    for i in 0..n {
        let (_, leave, _) = tangents[i];
        let (arrive, _, _) = tangents[(i + 1) % n];
        let mut l = Entity::new(EntityType::Line(Line::new(
            Point::new(leave.x, leave.y, 0.0),
            Point::new(arrive.x, arrive.y, 0.0),
        )));
        l.common.layer = "CUTOUT".into();
        d.add_entity(l);
        let (t_in, t_out, c) = tangents[i];
        let (a0, a1) = ((t_in - c).y.atan2((t_in - c).x).to_degrees(), (t_out - c).y.atan2((t_out - c).x).to_degrees());
        // CCW from the earlier to the later tangent point around the fillet.
        let (s, e) = if ((a1 - a0 + 360.0) % 360.0) < 180.0 { (a0, a1) } else { (a1, a0) };
        let mut arc = Entity::new(EntityType::Arc(Arc::new(Point::new(c.x, c.y, 0.0), r, s, e)));
        arc.common.layer = "CUTOUT".into();
        d.add_entity(arc);
    }
    for (x, y) in [(12.0, 12.0), (168.0, 12.0), (168.0, 108.0), (12.0, 108.0)] {
        let mut c = Entity::new(EntityType::Circle(Circle::new(Point::new(x, y, 0.0), 3.0)));
        c.common.layer = "HOLES".into();
        d.add_entity(c);
    }
    let mut t = Text::default();
    t.value = "COVER 1.2 DC04".into();
    t.location = Point::new(60.0, 10.0, 0.0);
    t.text_height = 3.0;
    d.add_entity(Entity::new(EntityType::Text(t)));
    let out = std::env::args_os()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config/parts/cover.dxf"));
    if let Err(e) = d.save_file(&out) {
        eprintln!("cannot write {}: {e}", out.display());
        std::process::exit(1);
    }
    println!("wrote {}", out.display());
}
