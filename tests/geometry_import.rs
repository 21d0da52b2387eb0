//! Part import against files made by independent CAD libraries
//! (tests/fixtures/cad, written by ezdxf and manifold3d with their true
//! values), and the errors a user gets for each kind of bad file.

use nalgebra::{Point3, Vector3};
use rfa_geometry::inspect::{load_any, summarize, PartSummary};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/cad")
}

fn expected() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("expected.json")).unwrap()).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn check(path: &Path) -> (rfa_shared::part::PartModel, PartSummary) {
    let (part, warnings) = load_any(path, "mm").unwrap_or_else(|e| panic!("{e}"));
    let s = summarize(&part, warnings);
    (part, s)
}

#[test]
fn a_dxf_with_every_entity_kind_in_inches_imports_within_a_hundredth_of_a_percent() {
    let want = &expected()["every_entity_inch.dxf"];
    let (_, s) = check(&fixtures().join("every-entity-inch.toml"));
    assert!(rel(s.outer.area, f(&want["outer_area"])) < 1e-4, "outer area {} vs {}", s.outer.area, want["outer_area"]);
    for (got, w) in s.outer.bbox.iter().zip(want["outer_bbox"].as_array().unwrap()) {
        assert!((got - f(w)).abs() < 1e-6, "bbox {:?}", s.outer.bbox);
    }
    let holes = want["holes"].as_array().unwrap();
    assert_eq!(s.holes.len(), holes.len(), "{:#?}", s.holes);
    for w in holes {
        let c = [f(&w["centroid"][0]), f(&w["centroid"][1])];
        let h = s
            .holes
            .iter()
            .min_by(|a, b| {
                let d = |h: &&rfa_geometry::inspect::HoleSummary| (h.centroid[0] - c[0]).hypot(h.centroid[1] - c[1]);
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        assert!((h.centroid[0] - c[0]).hypot(h.centroid[1] - c[1]) < 1e-3, "{h:?} vs {w}");
        assert!(rel(h.area, f(&w["area"])) < 1e-4, "area {} vs {w}", h.area);
        assert!(
            rel(h.inscribed_diameter, f(&w["inscribed_diameter"])) < 1e-4,
            "inscribed {} vs {w}",
            h.inscribed_diameter
        );
        assert_eq!(h.kind, w["kind"].as_str().unwrap(), "{h:?}");
    }
    assert!(rel(s.net_area, f(&want["net_area"])) < 1e-4);
    // The duplicate and the overlapping lines were reported where they are.
    assert!(s.warnings.iter().any(|w| w.contains("duplicates") && w.contains("(0.0000, 0.0000)")), "{:?}", s.warnings);
    assert!(s.warnings.iter().any(|w| w.contains("merged")), "{:?}", s.warnings);
}

fn project_back(p: &rfa_shared::part::Projection, x: f64, y: f64, h: f64) -> Point3<f64> {
    let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let w = -v(p.direction);
    Point3::from(v(p.origin_mm) + v(p.u_axis) * x + v(p.v_axis) * y + w * h)
}

fn check_bent_bracket(part: &rfa_shared::part::PartModel, s: &PartSummary, want: &Value, area_tol: f64) {
    let proj = part.projection.as_ref().expect("a 3-D part has a projection");
    assert!(proj.automatic);
    for (d, w) in proj.direction.iter().zip(want["direction"].as_array().unwrap()) {
        assert!((d - f(w)).abs() < 1e-5, "direction {:?}", proj.direction);
    }
    assert!(rel(s.outer.area, f(&want["outline_projected_area"])) < 1e-3, "outline {}", s.outer.area);
    let holes: Vec<&rfa_shared::part::PartLoop> =
        part.loops.iter().filter(|l| l.kind == rfa_shared::part::LoopKind::Hole).collect();
    assert_eq!(holes.len(), want["holes"].as_array().unwrap().len());
    // The flange's hole is edge-on in this view: left out, and said so.
    assert_eq!(
        s.warnings.iter().filter(|w| w.contains("left out of the 2-D model")).count(),
        want["hidden_holes"].as_array().unwrap().len(),
        "{:?}",
        s.warnings
    );
    assert!(s.warnings.iter().any(|w| w.contains("bounds the outline")), "{:?}", s.warnings);
    for w in want["holes"].as_array().unwrap() {
        let c = Point3::new(f(&w["centre_3d"][0]), f(&w["centre_3d"][1]), f(&w["centre_3d"][2]));
        // Each hole's edge, lifted back to 3-D by its sheet heights, is the
        // hole on the sheet's mid-surface.
        let found = holes.iter().find_map(|l| {
            let pts: Vec<Point3<f64>> =
                l.vertices_mm.iter().zip(&l.sheet_height_mm).map(|(v, h)| project_back(proj, v.x, v.y, *h)).collect();
            let mean = Point3::from(pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64);
            ((mean - c).norm() < 0.01).then_some((l, pts))
        });
        let (l, pts) = found.unwrap_or_else(|| panic!("no hole lifts back to {c}"));
        let r = (f(&w["area_3d"]) / std::f64::consts::PI).sqrt();
        for p in &pts {
            assert!(((p - c).norm() - r).abs() < 0.05, "rim point {p} is not {r} mm from {c}");
        }
        assert!(rel(l.exact_signed_area_mm2().abs(), f(&w["projected_area"])) < area_tol, "{}", l.signed_area_mm2());
        for a in &l.sheet_angle_rad {
            assert!((a - f(&w["sheet_angle_rad"])).abs() < 1e-4, "sheet angle {a}");
        }
    }
}

#[test]
fn an_stl_bent_bracket_is_projected_with_heights_that_lift_back_onto_its_holes() {
    let want = &expected()["bent_bracket.stl"];
    let (part, s) = check(&fixtures().join("bent-bracket.toml"));
    assert!((part.thickness_mm - 2.0).abs() < 1e-3, "measured thickness {}", part.thickness_mm);
    check_bent_bracket(&part, &s, want, 1e-4);
}

#[test]
fn the_same_bracket_as_obj_and_as_a_folded_flat_pattern() {
    let want = &expected()["bent_bracket.stl"];
    let dir = std::env::temp_dir().join(format!("rfa-geom-it-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // OBJ: the STL's triangles written as an OBJ.
    let mesh = rfa_geometry::sheet3d::load_mesh(&fixtures().join("bent_bracket.stl"), 1.0).unwrap();
    let mut obj = String::from("# bent bracket\n");
    for v in &mesh.vertices {
        obj += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(dir.join("bracket.obj"), obj).unwrap();
    std::fs::write(dir.join("bracket-obj.toml"), "id = \"bracket-obj\"\nsource = \"bracket.obj\"\n").unwrap();
    let (part, s) = check(&dir.join("bracket-obj.toml"));
    check_bent_bracket(&part, &s, want, 1e-4);

    // The flat pattern: base 60 mm, bend zone (pi/2)(R + K t) with K = 0.5
    // (neutral fibre on the mid-surface), flange 50 mm; folded 90° up. The
    // model frame of a folded part has the base's mid-surface at z = 0.
    let ba = std::f64::consts::FRAC_PI_2 * 4.0;
    let len = 60.0 + ba + 50.0;
    let toml = format!(
        r#"id = "bracket-flat"
thickness_mm = 2.0
[[loops]]
kind = "outer"
vertices_mm = [[0, 0], [{len}, 0], [{len}, 40], [0, 40]]
[[loops]]
kind = "hole"
circle = {{ centre_mm = [25, 20], radius_mm = 6 }}
[[loops]]
kind = "hole"
circle = {{ centre_mm = [{x2}, 20], radius_mm = 5 }}
[[bends]]
line_mm = [[{xb}, -10], [{xb}, 50]]
angle_rad = {a}
inner_radius_mm = 3.0
k_factor = 0.5
"#,
        x2 = 60.0 + ba + 25.0,
        xb = 60.0 + ba / 2.0,
        a = std::f64::consts::FRAC_PI_2
    );
    std::fs::write(dir.join("bracket-flat.toml"), toml).unwrap();
    let (part, s) = check(&dir.join("bracket-flat.toml"));
    let mut want = want.clone();
    // Same base hole, with the base's mid-surface at z = 0 instead of z = 1;
    // the circle is a polygon after folding (chord error 0.005 mm). The
    // neutral fibre of this pattern is the mid-surface, so the bend's
    // radius there (4 mm) is the mesh's too.
    for h in want["holes"].as_array_mut().unwrap() {
        let z = f(&h["centre_3d"][2]);
        h["centre_3d"][2] = (z - 1.0).into();
        h["area_3d"] = (std::f64::consts::PI * 36.0).into();
        h["projected_area"] = (std::f64::consts::PI * 36.0).into();
    }
    check_bent_bracket(&part, &s, &want, 3e-3);
    std::fs::remove_dir_all(&dir).ok();
}

// ---- bad files: each error says what, where, and which setting to change.

fn write_dxf(dir: &Path, name: &str, units: dxf::enums::Units, entities: Vec<dxf::entities::Entity>) -> PathBuf {
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2004;
    d.header.default_drawing_units = units;
    for e in entities {
        d.add_entity(e);
    }
    let p = dir.join(name);
    d.save_file(&p).unwrap();
    p
}

fn line(x1: f64, y1: f64, x2: f64, y2: f64) -> dxf::entities::Entity {
    use dxf::entities::*;
    Entity::new(EntityType::Line(Line::new(dxf::Point::new(x1, y1, 0.0), dxf::Point::new(x2, y2, 0.0))))
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<dxf::entities::Entity> {
    vec![line(x0, y0, x1, y0), line(x1, y0, x1, y1), line(x1, y1, x0, y1), line(x0, y1, x0, y0)]
}

fn err(path: &Path) -> String {
    match load_any(path, "mm") {
        Ok(_) => panic!("{} imported, but it is bad", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_kind_of_bad_file_gets_a_clear_error() {
    use dxf::enums::Units::*;
    let dir = std::env::temp_dir().join(format!("rfa-geom-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let has = |e: &str, parts: &[&str]| {
        for p in parts {
            assert!(e.contains(p), "error lacks {p:?}: {e}");
        }
    };
    // Open contour: the gap and where it is.
    let mut open = rect(0.0, 0.0, 100.0, 50.0);
    open[2] = line(100.0, 50.0, 0.5, 50.0);
    let e = err(&write_dxf(&dir, "open.dxf", Millimeters, open));
    has(&e, &["open.dxf", "open contour", "(0.5000, 50.0000) mm", "0.5000 mm away", "chain_tolerance_mm"]);
    // Two outer contours, with their boxes.
    let mut two = rect(0.0, 0.0, 100.0, 50.0);
    two.extend(rect(200.0, 0.0, 260.0, 40.0));
    let e = err(&write_dxf(&dir, "two.dxf", Millimeters, two));
    has(&e, &["2 outer contours", "[200.000, 0.000] to [260.000, 40.000] mm", "ignore_layers"]);
    // Self-intersection near a point.
    let bow = vec![
        line(0.0, 0.0, 100.0, 0.0),
        line(100.0, 0.0, 20.0, 50.0),
        line(20.0, 50.0, 100.0, 60.0),
        line(100.0, 60.0, 0.0, 0.0),
    ];
    let e = err(&write_dxf(&dir, "bow.dxf", Millimeters, bow));
    has(&e, &["bow.dxf", "intersects itself near (51.020, 30.612) mm"]);
    // Three ends at one point.
    let mut three = rect(0.0, 0.0, 100.0, 50.0);
    three.push(line(100.0, 50.0, 120.0, 80.0));
    let e = err(&write_dxf(&dir, "three.dxf", Millimeters, three));
    has(&e, &["three or more ends meet at", "mm", "LINE"]);
    // Unsupported entities, counted.
    let mut unsupported = rect(0.0, 0.0, 100.0, 50.0);
    for k in 0..3 {
        let mut face = dxf::entities::Face3D::default();
        face.first_corner = dxf::Point::new(k as f64, 0.0, 0.0);
        face.second_corner = dxf::Point::new(k as f64 + 1.0, 0.0, 0.0);
        face.third_corner = dxf::Point::new(k as f64, 1.0, 0.0);
        face.fourth_corner = dxf::Point::new(k as f64, 1.0, 0.0);
        unsupported.push(dxf::entities::Entity::new(dxf::entities::EntityType::Face3D(face)));
    }
    let e = err(&write_dxf(&dir, "faces.dxf", Millimeters, unsupported));
    has(&e, &["3 entities this importer does not read", "3 FACE3D", "ignore_layers"]);
    // No closed contour on the geometry layers.
    let p = write_dxf(&dir, "layers.dxf", Millimeters, rect(0.0, 0.0, 100.0, 50.0));
    std::fs::write(
        dir.join("layers.toml"),
        "id = \"layers\"\nthickness_mm = 1\nsource = \"layers.dxf\"\nlayers = [\"CUT\"]\n",
    )
    .unwrap();
    let e = err(&dir.join("layers.toml"));
    has(&e, &["no closed contour on the geometry layers", "layers / ignore_layers"]);
    // Unknown units: a warning with the assumed size.
    let p2 = write_dxf(&dir, "unitless.dxf", Unitless, rect(0.0, 0.0, 4.0, 2.0));
    std::fs::write(
        dir.join("unitless.toml"),
        "id = \"unitless\"\nthickness_mm = 1\nsource = \"unitless.dxf\"\nunits = \"inch\"\n",
    )
    .unwrap();
    let (part, warnings) = load_any(&dir.join("unitless.toml"), "mm").unwrap();
    assert!((part.size_mm().0 - 101.6).abs() < 1e-9);
    assert!(
        warnings.iter().any(|w| w.contains("$INSUNITS missing") && w.contains("101.600 x 50.800 mm")),
        "{warnings:?}"
    );
    // Parse errors with the line number, and truncated files.
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let at = lines.iter().position(|l| l.trim() == "10").unwrap() + 1;
    lines[at] = "ten";
    std::fs::write(dir.join("garbled.dxf"), lines.join("\r\n") + "\r\n").unwrap();
    let e = err(&dir.join("garbled.dxf"));
    has(&e, &["garbled.dxf", "not a readable DXF", "line"]);
    std::fs::write(dir.join("cut.dxf"), &text[..text.len() / 2]).unwrap();
    let e = err(&dir.join("cut.dxf"));
    has(&e, &["cut.dxf", "truncated", "line"]);
    let _ = p2;
    // A mesh with a hole in its surface, and a wrong thickness.
    let mesh = rfa_geometry::sheet3d::load_mesh(&fixtures().join("bent_bracket.stl"), 1.0).unwrap();
    let mut obj = String::new();
    for v in &mesh.vertices {
        obj += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for t in mesh.triangles.iter().skip(1) {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(dir.join("leaky.obj"), obj).unwrap();
    let e = err(&dir.join("leaky.obj"));
    has(&e, &["leaky.obj", "not a closed solid", "mm", "watertight"]);
    std::fs::write(
        dir.join("thick.toml"),
        format!(
            "id = \"thick\"\nthickness_mm = 3\nsource = {:?}\n",
            fixtures().join("bent_bracket.stl").display().to_string()
        ),
    )
    .unwrap();
    let e = err(&dir.join("thick.toml"));
    has(&e, &["thickness_mm = 3", "2.0000 mm thick"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn editing_a_dxf_source_reimports_the_part_and_a_broken_edit_keeps_the_last_good_version() {
    let dir = std::env::temp_dir().join(format!("rfa-geom-edit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut ents = rect(0.0, 0.0, 100.0, 50.0);
    ents.extend(rect(20.0, 10.0, 60.0, 40.0));
    write_dxf(&dir, "lid.dxf", dxf::enums::Units::Millimeters, ents);
    std::fs::write(dir.join("lid.toml"), "id = \"lid\"\nthickness_mm = 1\nsource = \"lid.dxf\"\n").unwrap();
    std::fs::write(
        dir.join("plate.toml"),
        "id = \"plate\"\nthickness_mm = 1\n[[loops]]\nkind = \"outer\"\nvertices_mm = [[0,0],[10,0],[10,10],[0,10]]\n",
    )
    .unwrap();
    let (mut store, report) = rfa_geometry::PartStore::open(&dir);
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    let id = rfa_shared::ids::PartId::new("lid").unwrap();
    assert_eq!(store.get(&id).unwrap().size_mm().0, 100.0);
    // Some file systems keep whole-second mtimes.
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let mut ents = rect(0.0, 0.0, 120.0, 50.0);
    ents.extend(rect(20.0, 10.0, 60.0, 40.0));
    write_dxf(&dir, "lid.dxf", dxf::enums::Units::Millimeters, ents);
    let report = store.rescan();
    assert_eq!(report.imported, vec![(id.clone(), 2)]);
    assert_eq!(store.get(&id).unwrap().size_mm().0, 120.0);
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let mut open = rect(0.0, 0.0, 120.0, 50.0);
    open.pop();
    write_dxf(&dir, "lid.dxf", dxf::enums::Units::Millimeters, open);
    let report = store.rescan();
    assert_eq!(report.failed.len(), 1);
    assert!(report.failed[0].1.contains("open contour"), "{:?}", report.failed);
    assert_eq!(store.get(&id).unwrap().version, 2, "the last good version stays served");
    assert!(store.get(&rfa_shared::ids::PartId::new("plate").unwrap()).is_some(), "other parts stay served");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn grasp_layers_choose_which_dxf_loops_may_be_grasped() {
    let dir = std::env::temp_dir().join(format!("rfa-geom-layers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cover = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config/parts/cover.dxf");
    let text =
        |extra: &str| format!("id = \"c\"\nthickness_mm = 1.2\nsource = {:?}\n{extra}", cover.display().to_string());
    std::fs::write(dir.join("c.toml"), text("")).unwrap();
    let (part, _) = load_any(&dir.join("c.toml"), "mm").unwrap();
    let graspable: Vec<bool> = part.loops.iter().map(|l| l.graspable).collect();
    // Outline (outside-in) and the cut-out; the four rivet circles kept free.
    assert_eq!(graspable, vec![true, true, false, false, false, false]);
    std::fs::write(dir.join("c.toml"), text("round_holes_graspable = true\ngrasp_layers = [\"CUTOUT\", \"HOLES\"]\n"))
        .unwrap();
    let (part, _) = load_any(&dir.join("c.toml"), "mm").unwrap();
    let graspable: Vec<bool> = part.loops.iter().map(|l| l.graspable).collect();
    assert_eq!(graspable, vec![false, true, true, true, true, true]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_grasp_on_a_bent_flange_sets_each_finger_to_the_sheet_height() {
    // The cut-out is in a flange bent down 45°; projected along the
    // flange's normal, the flange is flat-on and the base foreshortened and
    // tilted away from the palm.
    let dir = std::env::temp_dir().join(format!("rfa-geom-flange-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    std::fs::write(
        dir.join("flange.toml"),
        format!(
            r#"id = "flange"
thickness_mm = 1.5
projection_direction = [-{s}, 0, -{s}]
[[loops]]
kind = "outer"
vertices_mm = [[0, 0], [150, 0], [150, 100], [0, 100]]
[[loops]]
kind = "hole"
vertices_mm = [[110, 30], [140, 30], [135, 70], [115, 70]]
[[bends]]
line_mm = [[100, -10], [100, 110]]
angle_rad = -0.7853981633974483
inner_radius_mm = 2.0
"#
        ),
    )
    .unwrap();
    let (part, _) = load_any(&dir.join("flange.toml"), "mm").unwrap();
    let hole = part.loops.iter().find(|l| l.kind == rfa_shared::part::LoopKind::Hole).unwrap();
    // The flange is flat-on: one height all round the cut-out, the base's
    // far edge 100 mm × sin 45° lower (heights count from the lowest point).
    let h = hole.sheet_height_mm[0];
    assert!(hole.sheet_height_mm.iter().all(|x| (x - h).abs() < 1e-6), "{:?}", hole.sheet_height_mm);
    assert!((h - 100.0 * s).abs() < 1.0, "cut-out at {h} mm");
    assert!(hole.sheet_angle_rad.iter().all(|a| a.abs() < 1e-6));
    let mut req = rfa_shared::msg::SolveRequest::new(part.id.clone());
    req.finger_radius_mm = 3.0;
    let (grasps, _) = rfa_grasp_solver::solve_with(&part, &req).unwrap();
    for f in &grasps[0].fingers {
        assert!((f.height_mm - h).abs() < 1e-6, "finger height {} vs sheet {h}", f.height_mm);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn edges_steeper_than_half_the_groove_angle_are_not_grasped() {
    // The bent bracket seen along its base's normal: the flange meets the
    // fingers at 60°, beyond a 90° groove's 45°; its cut-out is refused and
    // the base's is used.
    let dir = std::env::temp_dir().join(format!("rfa-geom-steep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("steep.toml"),
        r#"id = "steep"
thickness_mm = 1.5
projection_direction = [0, 0, -1]
[[loops]]
kind = "outer"
vertices_mm = [[0, 0], [180, 0], [180, 100], [0, 100]]
[[loops]]
kind = "hole"
vertices_mm = [[20, 30], [80, 30], [75, 70], [25, 70]]
[[loops]]
kind = "hole"
vertices_mm = [[120, 20], [170, 20], [165, 80], [125, 80]]
[[bends]]
line_mm = [[100, -10], [100, 110]]
angle_rad = 1.0471975511965976
inner_radius_mm = 2.0
"#,
    )
    .unwrap();
    let (part, _) = load_any(&dir.join("steep.toml"), "mm").unwrap();
    let mut req = rfa_shared::msg::SolveRequest::new(part.id.clone());
    req.finger_radius_mm = 3.0;
    req.max_results = 50;
    let (grasps, stats) = rfa_grasp_solver::solve_with(&part, &req).unwrap();
    for g in &grasps {
        for f in &g.fingers {
            let l = &part.loops[f.loop_index];
            for q in &f.contacts_mm {
                assert!(l.sheet_angle_near(q) < 1e-6, "a finger on the 60° flange at {q}");
            }
        }
    }
    assert!(stats.rejected.iter().any(|r| r.reason.starts_with("unreachable: the sheet")), "{:?}", stats.rejected);
    assert!(!grasps.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// The corners of a projected loop lifted back to 3-D lie on `corners`.
fn lifts_back_onto(part: &rfa_shared::part::PartModel, l: &rfa_shared::part::PartLoop, corners: &Value) {
    let proj = part.projection.as_ref().unwrap();
    let pts: Vec<Point3<f64>> =
        l.vertices_mm.iter().zip(&l.sheet_height_mm).map(|(v, h)| project_back(proj, v.x, v.y, *h)).collect();
    for c in corners.as_array().unwrap() {
        let c = Point3::new(f(&c[0]), f(&c[1]), f(&c[2]));
        let d = pts.iter().map(|p| (p - c).norm()).fold(f64::INFINITY, f64::min);
        assert!(d < 0.01, "no vertex of the cut-out lifts back to its corner {c} (nearest {d} mm)");
    }
}

#[test]
fn an_l_bracket_is_grasped_on_the_face_that_holds_its_cut_out_and_its_flange_bounds_the_outline() {
    let want = &expected()["l_bracket_cutouts.stl"];
    let stl = fixtures().join("l_bracket_cutouts.stl");
    let (part, s) = check(&stl);
    let proj = part.projection.clone().unwrap();
    assert!(proj.automatic);
    for (d, w) in proj.direction.iter().zip(want["direction"].as_array().unwrap()) {
        assert!((d - f(w)).abs() < 1e-3, "direction {:?}", proj.direction);
    }
    assert!(rel(s.outer.area, f(&want["outline_projected_area"])) < 1e-3, "outline {}", s.outer.area);
    let holes: Vec<&rfa_shared::part::PartLoop> =
        part.loops.iter().filter(|l| l.kind == rfa_shared::part::LoopKind::Hole).collect();
    assert_eq!(holes.len(), 1, "the flange's cut-out is edge-on in the base's view");
    assert!(rel(holes[0].signed_area_mm2().abs(), f(&want["cutout"]["area"])) < 1e-4);
    lifts_back_onto(&part, holes[0], &want["cutout"]["corners_3d"]);
    // Which face, why, and the setting that grasps the other one.
    assert!(s.warnings.iter().any(|w| w.contains("the face that sees the most graspable holes")), "{:?}", s.warnings);
    assert!(
        s.warnings.iter().any(|w| w.contains("projection_direction = [1.0000, 0.0000, 0.0000]")),
        "{:?}",
        s.warnings
    );

    // Grasped inside-out in the base's cut-out, every finger at the base's
    // height, none on the edge-on flange.
    let mut req = rfa_shared::msg::SolveRequest::new(part.id.clone());
    req.finger_radius_mm = 3.0;
    let (grasps, _) = rfa_grasp_solver::solve_with(&part, &req).unwrap_or_else(|e| panic!("{e}"));
    let best = &grasps[0];
    let prediction = best.prediction.as_ref().unwrap();
    assert!(prediction.error_p99_mm <= 0.1, "{prediction:?}");
    for f in &best.fingers {
        assert_eq!(part.loops[f.loop_index].kind, rfa_shared::part::LoopKind::Hole);
        let lifted = project_back(&proj, f.centre_mm.x, f.centre_mm.y, f.height_mm);
        assert!((lifted.z - 1.0).abs() < 1e-6, "finger at {lifted}, off the base's mid-surface z = 1 mm");
    }
    // Outside-in, the flange's side of the outline is never touched.
    let mut outside = req.clone();
    outside.mode = rfa_shared::msg::GraspMode::OutsideIn;
    if let Ok((grasps, _)) = rfa_grasp_solver::solve_with(&part, &outside) {
        for g in &grasps {
            for f in &g.fingers {
                let lifted = project_back(&proj, f.centre_mm.x, f.centre_mm.y, f.height_mm);
                assert!(lifted.x < 80.0, "an outside-in finger at {lifted}, on the bend or the flange");
            }
        }
    }

    // The other face, as the note says to set it.
    let dir = std::env::temp_dir().join(format!("rfa-geom-l-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fd = &want["flange_direction"];
    std::fs::write(
        dir.join("l-flange.toml"),
        format!(
            "id = \"l-flange\"\nsource = {:?}\nprojection_direction = [{}, {}, {}]\n",
            stl.display().to_string(),
            f(&fd[0]),
            f(&fd[1]),
            f(&fd[2])
        ),
    )
    .unwrap();
    let (part, s) = check(&dir.join("l-flange.toml"));
    assert!(rel(s.outer.area, f(&want["flange_outline_projected_area"])) < 1e-3, "outline {}", s.outer.area);
    let holes: Vec<&rfa_shared::part::PartLoop> =
        part.loops.iter().filter(|l| l.kind == rfa_shared::part::LoopKind::Hole).collect();
    assert_eq!(holes.len(), 1);
    lifts_back_onto(&part, holes[0], &want["flange_cutout"]["corners_3d"]);
    let proj = part.projection.clone().unwrap();
    let (grasps, _) = rfa_grasp_solver::solve_with(&part, &req).unwrap_or_else(|e| panic!("{e}"));
    let x_flange = f(&want["flange_cutout"]["corners_3d"][0][0]);
    for f in &grasps[0].fingers {
        let lifted = project_back(&proj, f.centre_mm.x, f.centre_mm.y, f.height_mm);
        assert!((lifted.x - x_flange).abs() < 1e-6, "finger at {lifted}, off the flange's mid-surface");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bend_lines_of_a_flat_pattern_are_skipped_by_their_layer_or_named_in_the_error() {
    use dxf::enums::Units::Millimeters;
    let dir = std::env::temp_dir().join(format!("rfa-geom-bendlines-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let on = |layer: &str, es: Vec<dxf::entities::Entity>| -> Vec<dxf::entities::Entity> {
        es.into_iter()
            .map(|mut e| {
                e.common.layer = layer.into();
                e
            })
            .collect()
    };
    // A 140 x 100 mm flat pattern with a cut-out, and its bend line across
    // it at x = 100, on a layer of its own as CAD exports it.
    let drawing = |bend_layer: &str| {
        let mut es = on("OUTLINE", rect(0.0, 0.0, 140.0, 100.0));
        es.extend(on("CUTOUT", rect(30.0, 30.0, 70.0, 70.0)));
        es.extend(on(bend_layer, vec![line(100.0, 0.0, 100.0, 100.0)]));
        es
    };
    let descriptor = |name: &str, extra: &str| {
        std::fs::write(
            dir.join(format!("{name}.toml")),
            format!("id = \"{name}\"\nthickness_mm = 1.5\nsource = \"{name}.dxf\"\n{extra}"),
        )
        .unwrap();
        dir.join(format!("{name}.toml"))
    };
    for (name, layer) in [("sw", "BEND_LINES"), ("inv", "IV_BEND_DOWN"), ("plain", "Bend lines")] {
        write_dxf(&dir, &format!("{name}.dxf"), Millimeters, drawing(layer));
        let (part, s) = check(&descriptor(name, ""));
        assert_eq!(part.loops.len(), 2, "{layer}: {:?}", s.warnings);
        assert!((s.outer.area - 14000.0).abs() < 1e-6, "{layer}: {}", s.outer.area);
        assert!(
            s.warnings.iter().any(|w| w.contains("1 bend line")
                && w.contains(layer)
                && w.contains("(100.000, 0.000)-(100.000, 100.000) mm")),
            "{layer}: {:?}",
            s.warnings
        );
    }
    // Folded along the line the warning gives.
    let (part, _) = check(&descriptor(
        "sw",
        "[[bends]]\nline_mm = [[100, 0], [100, 100]]\nangle_rad = 0.5\ninner_radius_mm = 2.0\n",
    ));
    assert!(part.projection.is_some());
    // A layer whose name says nothing: the error names the entity, where
    // its end is, and the ignore_layers entry that fixes it.
    write_dxf(&dir, "marks.dxf", Millimeters, drawing("MARKS"));
    let e = err(&descriptor("marks", ""));
    for want in ["marks.dxf", "open contour", "on layer \"MARKS\"", "(100.0000, ", "ignore_layers = [\"MARKS\"]"] {
        assert!(e.contains(want), "error lacks {want:?}: {e}");
    }
    let (part, _) = check(&descriptor("marks", "ignore_layers = [\"MARKS\"]\n"));
    assert_eq!(part.loops.len(), 2);
    // CAD often splits the outline where a bend line meets it: then three
    // ends meet there, and the error names the odd layer out.
    let mut split = on(
        "OUTLINE",
        vec![
            line(0.0, 0.0, 100.0, 0.0),
            line(100.0, 0.0, 140.0, 0.0),
            line(140.0, 0.0, 140.0, 100.0),
            line(140.0, 100.0, 100.0, 100.0),
            line(100.0, 100.0, 0.0, 100.0),
            line(0.0, 100.0, 0.0, 0.0),
        ],
    );
    split.extend(on("CUTOUT", rect(30.0, 30.0, 70.0, 70.0)));
    let mut marked = split.clone();
    marked.extend(on("MARKS", vec![line(100.0, 0.0, 100.0, 100.0)]));
    write_dxf(&dir, "split.dxf", Millimeters, marked);
    let e = err(&descriptor("split", ""));
    assert!(e.contains("three or more ends meet") && e.contains("ignore_layers = [\"MARKS\"]"), "{e}");
    split.extend(on("BEND", vec![line(100.0, 0.0, 100.0, 100.0)]));
    write_dxf(&dir, "split.dxf", Millimeters, split);
    let (part, _) = check(&descriptor("split", ""));
    assert_eq!(part.loops.len(), 2);
    // A genuinely open cut contour gets no such advice.
    let mut open = on("OUTLINE", rect(0.0, 0.0, 140.0, 100.0));
    open.pop();
    open.extend(on("OUTLINE", vec![line(0.0, 100.0, 0.0, 1.0)]));
    open.extend(on("CUTOUT", rect(30.0, 30.0, 70.0, 70.0)));
    write_dxf(&dir, "open.dxf", Millimeters, open);
    let e = err(&descriptor("open", ""));
    assert!(e.contains("open contour") && !e.contains("ignore_layers"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
