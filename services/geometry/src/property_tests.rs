//! Property tests of the loaders a user's file goes through: DXF flat
//! patterns, STL and OBJ meshes and TOML descriptors, each fed the shipped
//! files mutated the ways a file gets damaged or hand-edited (truncated,
//! a line replaced by a hostile value, lines dropped or repeated, bytes
//! flipped, a binary STL's triangle count set to anything) and plain noise.
//!
//! The property: [`crate::inspect::load_any`] (the entry that `rfa parts
//! check` and `rfa solve FILE` share with the store) returns, never panics,
//! within its time; an error names the file it is about. Bounded for CI by
//! the number of cases per loader (`PROPTEST_CASES` raises it for a longer
//! run; seeds are proptest's, failures are shrunk and printed).

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Values a hand edit or a broken exporter puts where a number belongs.
const HOSTILE_TOKENS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "-1",
    "4294967296",
    "18446744073709551616",
    "99999999",
    "",
    " ",
    "EOF",
    "SECTION",
    "ENDSEC",
    "ENTITIES",
    "LWPOLYLINE",
    "CIRCLE",
    "ARC",
    "SPLINE",
    "10",
    "20",
    "40",
    "42",
    "90",
    "v 1e308 0 0",
    "f 1 2 99999",
    "f 0 0 0",
    "f -5 1 2",
    "[[loops]]",
    "source = \"../../../etc/passwd\"",
    "thickness_mm = nan",
    "vertices_mm = []",
    "kind = \"hole\"",
];

/// A generous bound on one load: the shipped files load in milliseconds,
/// so this only catches a load that hangs or blows up (a huge sampled arc).
const LOAD_BOUND: Duration = Duration::from_secs(20);

fn repo_file(rel: &str) -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn scratch_dir() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "rfa-geometry-prop-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes `files` (name, bytes) into a fresh directory, loads the first one
/// with `load_any` and checks the property; the directory is removed after.
fn check_load(files: &[(&str, Vec<u8>)]) -> Result<(), TestCaseError> {
    let dir = scratch_dir();
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let path = dir.join(files[0].0);
    let started = Instant::now();
    let result = crate::inspect::load_any(&path, "mm");
    let took = started.elapsed();
    let _ = std::fs::remove_dir_all(&dir);
    prop_assert!(took < LOAD_BOUND, "loading {} took {took:?}", files[0].0);
    match result {
        Ok((mut part, _)) => prop_assert!(part.validate().is_ok(), "a loaded part that does not validate"),
        Err(e) => {
            // The message names the file it is about: the one given, or the
            // source file its descriptor names.
            let named = files.iter().any(|(n, _)| e.to_string().contains(n));
            prop_assert!(named, "error names no file: {e}");
        }
    }
    Ok(())
}

#[derive(Debug, Clone)]
enum TextEdit {
    Truncate(prop::sample::Index),
    ReplaceLine(prop::sample::Index, &'static str),
    DeleteLine(prop::sample::Index),
    RepeatLine(prop::sample::Index),
    SwapLines(prop::sample::Index, prop::sample::Index),
}

fn text_edit() -> impl Strategy<Value = TextEdit> {
    let token = prop::sample::select(HOSTILE_TOKENS);
    prop_oneof![
        any::<prop::sample::Index>().prop_map(TextEdit::Truncate),
        (any::<prop::sample::Index>(), token).prop_map(|(i, t)| TextEdit::ReplaceLine(i, t)),
        any::<prop::sample::Index>().prop_map(TextEdit::DeleteLine),
        any::<prop::sample::Index>().prop_map(TextEdit::RepeatLine),
        (any::<prop::sample::Index>(), any::<prop::sample::Index>()).prop_map(|(a, b)| TextEdit::SwapLines(a, b)),
    ]
}

fn apply_text_edits(text: &str, edits: &[TextEdit]) -> Vec<u8> {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for edit in edits {
        if lines.is_empty() {
            break;
        }
        match edit {
            TextEdit::Truncate(i) => {
                let at = i.index(lines.len());
                lines.truncate(at);
            }
            TextEdit::ReplaceLine(i, t) => {
                let at = i.index(lines.len());
                lines[at] = t.to_string();
            }
            TextEdit::DeleteLine(i) => {
                lines.remove(i.index(lines.len()));
            }
            TextEdit::RepeatLine(i) => {
                let at = i.index(lines.len());
                let l = lines[at].clone();
                lines.insert(at, l);
            }
            TextEdit::SwapLines(a, b) => {
                let (a, b) = (a.index(lines.len()), b.index(lines.len()));
                lines.swap(a, b);
            }
        }
    }
    let mut out = lines.join("\n").into_bytes();
    out.push(b'\n');
    out
}

/// A descriptor line's value replaced, the way a hand edit breaks one.
fn descriptor_edit() -> impl Strategy<Value = (prop::sample::Index, &'static str)> {
    let value = prop::sample::select(
        &[
            "nan",
            "inf",
            "-inf",
            "1e308",
            "-1e308",
            "0",
            "-1",
            "[]",
            "[[0, 0]]",
            "[[0, 0], [0, 0], [0, 0]]",
            "[[0, 0], [1e308, 0], [0, 1e308]]",
            "[[nan, 0], [1, 0], [0, 1]]",
            "\"\"",
            "\"../../../etc/passwd\"",
            "\"x.dxf\"",
            "{}",
            "true",
        ][..],
    );
    (any::<prop::sample::Index>(), value)
}

fn apply_descriptor_edit(text: &str, (line, value): &(prop::sample::Index, &'static str)) -> Vec<u8> {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let with_value: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(" = ")).collect();
    if !with_value.is_empty() {
        let at = with_value[line.index(with_value.len())];
        let key = lines[at].split(" = ").next().unwrap_or_default().to_string();
        lines[at] = format!("{key} = {value}");
    }
    lines.join("\n").into_bytes()
}

#[derive(Debug, Clone)]
enum ByteEdit {
    Flip(prop::sample::Index, u8),
    Truncate(prop::sample::Index),
    TriangleCount(u32),
}

fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    prop_oneof![
        (any::<prop::sample::Index>(), any::<u8>()).prop_map(|(i, b)| ByteEdit::Flip(i, b)),
        any::<prop::sample::Index>().prop_map(ByteEdit::Truncate),
        prop_oneof![Just(0u32), Just(1), Just(u32::MAX), Just(1 << 28), any::<u32>()].prop_map(ByteEdit::TriangleCount),
    ]
}

fn apply_byte_edits(bytes: &[u8], edits: &[ByteEdit]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    for edit in edits {
        match edit {
            ByteEdit::Flip(i, b) if !out.is_empty() => {
                let at = i.index(out.len());
                out[at] ^= b | 1;
            }
            ByteEdit::Truncate(i) if !out.is_empty() => {
                let at = i.index(out.len());
                out.truncate(at);
            }
            ByteEdit::TriangleCount(n) if out.len() >= 84 => out[80..84].copy_from_slice(&n.to_le_bytes()),
            _ => {}
        }
    }
    out
}

/// The STL fixture rewritten as an OBJ (vertices welded per triangle, no
/// normals): the loaders' OBJ path has a file to start from.
fn obj_from_stl(stl: &[u8]) -> String {
    let mut cursor = std::io::Cursor::new(stl);
    let mesh = stl_io::read_stl(&mut cursor).expect("the fixture STL reads");
    let mut s = String::from("# converted from bent_bracket.stl\no bracket\n");
    for v in &mesh.vertices {
        s.push_str(&format!("v {} {} {}\n", v.0[0], v.0[1], v.0[2]));
    }
    for f in &mesh.faces {
        s.push_str(&format!("f {} {} {}\n", f.vertices[0] + 1, f.vertices[1] + 1, f.vertices[2] + 1));
    }
    s
}

/// `n` cases from a fixed seed (see `property_test_budget`); no regression
/// files written into the source tree.
fn cases(n: u32) -> ProptestConfig {
    let (cases, seed) = rfa_shared::stats::property_test_budget(n);
    let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
    ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(cases(48))]

    #[test]
    fn a_damaged_dxf_gets_an_error_naming_it_or_loads_a_valid_part(
        which in 0usize..2,
        edits in prop::collection::vec(text_edit(), 1..6),
    ) {
        let file = ["cell-config/parts/cover.dxf", "tests/fixtures/cad/every_entity_inch.dxf"][which];
        let text = String::from_utf8(repo_file(file)).unwrap();
        check_load(&[("damaged.dxf", apply_text_edits(&text, &edits))])?;
    }

    #[test]
    fn a_damaged_binary_stl_gets_an_error_naming_it_or_loads_a_valid_part(
        which in 0usize..2,
        edits in prop::collection::vec(byte_edit(), 1..5),
    ) {
        let file = ["tests/fixtures/cad/bent_bracket.stl", "tests/fixtures/cad/l_bracket_cutouts.stl"][which];
        check_load(&[("damaged.stl", apply_byte_edits(&repo_file(file), &edits))])?;
    }

    #[test]
    fn a_damaged_obj_gets_an_error_naming_it_or_loads_a_valid_part(
        edits in prop::collection::vec(text_edit(), 1..6),
    ) {
        let obj = obj_from_stl(&repo_file("tests/fixtures/cad/bent_bracket.stl"));
        check_load(&[("damaged.obj", apply_text_edits(&obj, &edits))])?;
    }

    #[test]
    fn a_hand_edited_descriptor_gets_an_error_naming_it_or_loads_a_valid_part(
        which in 0usize..5,
        edit in descriptor_edit(),
    ) {
        let file = ["plate", "bracket", "bent-bracket", "panel", "cover"][which];
        let text = String::from_utf8(repo_file(&format!("cell-config/parts/{file}.toml"))).unwrap();
        let descriptor = format!("{file}.toml");
        let mut files = vec![(descriptor.as_str(), apply_descriptor_edit(&text, &edit))];
        if file == "cover" {
            files.push(("cover.dxf", repo_file("cell-config/parts/cover.dxf")));
        }
        check_load(&files)?;
    }

    #[test]
    fn noise_in_any_format_gets_an_error_naming_the_file(
        ext in prop::sample::select(&["dxf", "stl", "obj", "toml"][..]),
        bytes in prop::collection::vec(any::<u8>(), 0..400),
    ) {
        let name = format!("noise.{ext}");
        check_load(&[(name.as_str(), bytes)])?;
    }
}
