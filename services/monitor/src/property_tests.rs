//! Property tests of the monitor's one input, [`Recorder::handle`]: a run's
//! trial results arriving with hostile publications between them
//! (undecodable bytes on the topics it records, well-formed messages with
//! values far out of range or arrays of ten thousand, keys it does not
//! know).
//!
//! The properties: it never panics; every undecodable message on a topic
//! it records is counted in `rejected`; and the recording, once closed,
//! still holds every trial result that came before, between and after
//! them (read back from the `.rrd`). Bounded for CI by the number of cases
//! (`PROPTEST_CASES` raises it).

use crate::recorder::{Recorder, RerunMode};
use proptest::prelude::*;
use serde_json::{json, Value};
use std::collections::BTreeSet;

const CELL: &str = "prop";

fn pose(t: f64) -> Value {
    json!({ "translation_mm": [t, -t, 0.0], "rotation_xyzw": [0.0, 0.0, 0.0, 1.0] })
}

fn contact(v: f64) -> Value {
    json!({ "finger": 0, "point_mm": [v, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], "force_n": v })
}

fn error6(v: f64) -> Value {
    json!({ "x_mm": v, "y_mm": v, "z_mm": 0.0, "rx_rad": 0.0, "ry_rad": 0.0, "rz_rad": v })
}

pub(crate) fn trial_result(trial: u64, v: f64, contacts: usize) -> Value {
    json!({
        "job": "prop-job", "trial": trial, "robot": "robot-a", "part": "plate", "mode": "inside-out",
        "held": true, "reason": null, "before": error6(v), "after": error6(v * 1e-3),
        "final_error_mm": v.abs(), "within_tolerance": true, "part_in_gripper_final": pose(v),
        "contacts": (0..contacts).map(|i| contact(v + i as f64)).collect::<Vec<_>>(),
    })
}

pub(crate) fn robot_state(trial: u64, v: f64, fingers: usize) -> Value {
    json!({
        "robot": "robot-a", "trial": trial, "simulated_time_s": v, "base_pose_world": pose(0.0),
        "tool_pose_world": pose(v), "finger_centres_mm": vec![[v, v, 0.0]; fingers],
        "finger_radius_mm": 3.0, "groove_height_mm": 4.0, "fingers_locked": vec![false; fingers],
        "part": null, "part_in_gripper": pose(v),
    })
}

#[derive(Debug, Clone)]
enum Hostile {
    /// Bytes that are not the topic's message, on a topic it records.
    Garbage(usize, Vec<u8>),
    /// A result with values far out of range or many contacts.
    WildResult(u64, f64, usize),
    /// A robot state with values far out of range or many fingers.
    WildState(u64, f64, usize),
    /// Anything on a key outside the cell's topics.
    UnknownKey(Vec<u8>),
}

const RECORDED: [&str; 3] = ["robot/robot-a/state", "gripper/robot-a/contacts", "results/prop-job/0"];

fn wild_value() -> impl Strategy<Value = f64> {
    prop::sample::select(&[0.0, -0.0, 1e300, -1e300, f64::MAX, f64::MIN_POSITIVE, 1e-300, 123.456][..])
}

fn hostile() -> impl Strategy<Value = Hostile> {
    let bytes = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..64),
        Just(b"{garbage".to_vec()),
        Just(b"[]".to_vec()),
        Just(b"null".to_vec()),
        Just(br#"{"trial": -1}"#.to_vec()),
        Just(br#"{"robot": "../x", "trial": 0}"#.to_vec()),
    ];
    prop_oneof![
        (0usize..RECORDED.len(), bytes.clone()).prop_map(|(t, b)| Hostile::Garbage(t, b)),
        (
            prop_oneof![Just(u64::MAX), Just(1u64 << 63), 1000u64..2000],
            wild_value(),
            prop_oneof![Just(0usize), Just(10_000)]
        )
            .prop_map(|(t, v, n)| Hostile::WildResult(t, v, n)),
        (any::<u64>(), wild_value(), prop_oneof![Just(0usize), Just(3), Just(10_000)])
            .prop_map(|(t, v, n)| Hostile::WildState(t, v, n)),
        bytes.prop_map(Hostile::UnknownKey),
    ]
}

fn cases(n: u32) -> ProptestConfig {
    let (cases, seed) = rfa_shared::stats::property_test_budget(n);
    let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
    ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(cases(12))]

    #[test]
    fn hostile_publications_are_counted_and_lose_no_recorded_trial(
        between in prop::collection::vec(prop::collection::vec(hostile(), 0..3), 1..5),
    ) {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "rfa-monitor-prop-{}-{}",
            std::process::id(),
            N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let rrd = dir.join("run.rrd");
        let mut recorder = Recorder::new(&RerunMode::Save(rrd.clone()), CELL, &crate::CellScene::default()).unwrap();
        let key = |topic: &str| format!("rfa/v1/{CELL}/{topic}");
        let (mut garbage, mut expected) = (0, BTreeSet::new());
        for (trial, hostiles) in between.iter().enumerate() {
            let trial = trial as u64;
            recorder.handle(&key(&format!("results/prop-job/{trial}")), trial_result(trial, 1.0, 3).to_string().as_bytes());
            expected.insert(trial as i64);
            for h in hostiles {
                match h {
                    Hostile::Garbage(t, b) => {
                        recorder.handle(&key(RECORDED[*t]), b);
                        garbage += 1;
                    }
                    Hostile::WildResult(t, v, n) => {
                        recorder.handle(&key(&format!("results/prop-job/{t}")), trial_result(*t, *v, *n).to_string().as_bytes());
                    }
                    Hostile::WildState(t, v, n) => {
                        recorder.handle(&key(RECORDED[0]), robot_state(*t, *v, *n).to_string().as_bytes());
                    }
                    Hostile::UnknownKey(b) => {
                        recorder.handle(&key("no/such/topic"), b);
                    }
                }
            }
        }
        let rejected = recorder.rejected;
        recorder.close();
        let recorded = crate::readback::trials_with(&rrd, "Transform3D:translation");
        let _ = std::fs::remove_dir_all(&dir);
        prop_assert_eq!(rejected, garbage, "undecodable messages counted");
        let recorded = recorded.map_err(|e| TestCaseError::fail(e.to_string()))?;
        let trials: BTreeSet<i64> = recorded.values().flatten().copied().collect();
        for t in &expected {
            prop_assert!(trials.contains(t), "trial {} lost; recorded {:?}", t, trials);
        }
    }
}
