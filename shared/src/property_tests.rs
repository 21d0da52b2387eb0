//! Property tests of the common floor's decoders: every request a service
//! serves, decoded by [`crate::msg::decode`] (what `Bus::serve` does with a
//! query's payload) from noise and from a well-formed request with one
//! value replaced by a hostile one; and `cell-config/`'s TOML files (cell
//! and jobs) with one setting replaced.
//!
//! The properties: no panic; a refused payload's error names the message
//! type it was read as; a refused file's error names the file. Bounded for
//! CI by the number of cases (`PROPTEST_CASES` raises it).

use crate::config::ConfigDir;
use crate::msg::{
    decode, CellDescriptionRequest, ExecuteRequest, ListPartsRequest, MoveRequest, ReleaseRequest, RunRequest,
    SolveRequest,
};
use proptest::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn cases(n: u32) -> ProptestConfig {
    let (cases, seed) = crate::stats::property_test_budget(n);
    let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
    ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// One well-formed payload of each request type the cell's queryables take.
fn requests() -> Vec<(&'static str, Value)> {
    let fixture = |name: &str| -> Value {
        let text = std::fs::read_to_string(repo("tests/fixtures/messages").join(name)).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let pose = json!({ "translation_mm": [400.0, 0.0, 50.0], "rotation_xyzw": [0.0, 0.0, 0.0, 1.0] });
    vec![
        ("SolveRequest", fixture("solve-plate.json")),
        ("ExecuteRequest", fixture("execute-plate.json")),
        (
            "RunRequest",
            json!({ "job": "plate-inside-out", "trials": 3, "seed": 1, "resume": false, "journal": null, "force": false }),
        ),
        ("MoveRequest", json!({ "trial": 0, "seed": 1, "tool_target_world": pose })),
        ("ReleaseRequest", json!({})),
        ("ListPartsRequest", json!({})),
        ("CellDescriptionRequest", json!({})),
    ]
}

/// Decodes `bytes` as the request type named `what`; `Err` carries the message.
fn decode_as(what: &str, bytes: &[u8]) -> Result<(), String> {
    let e = match what {
        "SolveRequest" => decode::<SolveRequest>(bytes).err(),
        "ExecuteRequest" => decode::<ExecuteRequest>(bytes).err(),
        "RunRequest" => decode::<RunRequest>(bytes).err(),
        "MoveRequest" => decode::<MoveRequest>(bytes).err(),
        "ReleaseRequest" => decode::<ReleaseRequest>(bytes).err(),
        "ListPartsRequest" => decode::<ListPartsRequest>(bytes).err(),
        "CellDescriptionRequest" => decode::<CellDescriptionRequest>(bytes).err(),
        other => panic!("no decoder for {other}"),
    };
    e.map_or(Ok(()), |e| Err(e.message))
}

fn hostile_json() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        Just(json!(-1)),
        Just(json!(1e308)),
        Just(json!(-1e308)),
        Just(json!(u64::MAX)),
        Just(json!("")),
        Just(json!("../../etc/passwd")),
        Just(json!("nan")),
        Just(json!([])),
        Just(json!({})),
        Just(json!([[1e308, 1e308], [0, 0]])),
        Just(json!([0.0, 0.0, 0.0, 0.0])),
        Just(Value::Array(vec![json!(0); 10_000])),
    ]
}

/// Replaces the `pick`-th leaf (in a depth-first walk) of `v` by `with`.
fn replace_leaf(v: &mut Value, pick: usize, with: &Value) -> bool {
    fn walk(v: &mut Value, left: &mut usize, with: &Value) -> bool {
        match v {
            Value::Object(m) if !m.is_empty() => m.values_mut().any(|c| walk(c, left, with)),
            Value::Array(a) if !a.is_empty() => a.iter_mut().any(|c| walk(c, left, with)),
            leaf => {
                if *left == 0 {
                    *leaf = with.clone();
                    return true;
                }
                *left -= 1;
                false
            }
        }
    }
    let mut left = pick;
    walk(v, &mut left, with)
}

fn count_leaves(v: &Value) -> usize {
    match v {
        Value::Object(m) if !m.is_empty() => m.values().map(count_leaves).sum(),
        Value::Array(a) if !a.is_empty() => a.iter().map(count_leaves).sum(),
        _ => 1,
    }
}

/// A TOML line's value replaced, the way a hand edit breaks a setting.
fn replace_setting(text: &str, pick: prop::sample::Index, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let settings: Vec<usize> =
        (0..lines.len()).filter(|&i| lines[i].contains(" = ") && !lines[i].trim_start().starts_with('#')).collect();
    if !settings.is_empty() {
        let at = settings[pick.index(settings.len())];
        let key = lines[at].split(" = ").next().unwrap_or_default().to_string();
        lines[at] = format!("{key} = {value}");
    }
    lines.join("\n")
}

const HOSTILE_SETTINGS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1",
    "0",
    "-0.0",
    "\"\"",
    "[]",
    "{}",
    "true",
    "\"../../x\"",
    "18446744073709551616",
];

proptest! {
    #![proptest_config(cases(64))]

    #[test]
    fn noise_is_refused_naming_the_message_it_was_read_as(which in 0usize..7, bytes in prop::collection::vec(any::<u8>(), 1..200)) {
        let (what, _) = requests()[which].clone();
        if let Err(message) = decode_as(what, &bytes) {
            prop_assert!(message.contains(what), "{message}");
        }
    }

    #[test]
    fn a_request_with_a_hostile_value_decodes_or_is_refused_naming_its_type(
        which in 0usize..7,
        pick in any::<prop::sample::Index>(),
        with in hostile_json(),
    ) {
        let (what, mut body) = requests()[which].clone();
        let leaves = count_leaves(&body);
        replace_leaf(&mut body, pick.index(leaves), &with);
        if let Err(message) = decode_as(what, body.to_string().as_bytes()) {
            prop_assert!(message.contains(what), "{message}");
        }
    }

    #[test]
    fn a_hand_edited_cell_or_job_file_loads_or_is_refused_naming_the_file(
        job in any::<bool>(),
        pick in any::<prop::sample::Index>(),
        value in prop::sample::select(HOSTILE_SETTINGS),
    ) {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let root = std::env::temp_dir().join(format!(
            "rfa-config-prop-{}-{}",
            std::process::id(),
            N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        std::fs::create_dir_all(root.join("jobs")).unwrap();
        let (edited, file) = if job { ("jobs/plate-inside-out.toml", "plate-inside-out.toml") } else { ("cell.toml", "cell.toml") };
        for f in ["cell.toml", "jobs/plate-inside-out.toml"] {
            let text = std::fs::read_to_string(repo("cell-config").join(f)).unwrap();
            let text = if f == edited { replace_setting(&text, pick, value) } else { text };
            std::fs::write(root.join(f), text).unwrap();
        }
        let loaded = ConfigDir::load(&root).and_then(|c| c.job(&crate::ids::JobId::new("plate-inside-out").unwrap()).map(|_| ()));
        let _ = std::fs::remove_dir_all(&root);
        if let Err(e) = loaded {
            let message = e.to_string();
            prop_assert!(message.contains(file), "{message}");
        }
    }
}
