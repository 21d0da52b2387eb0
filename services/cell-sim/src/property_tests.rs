//! Property tests of `robot/<robot>/execute`'s domain side: a well-formed
//! request (`tests/fixtures/messages/execute-plate.json`: the shipped plate
//! and its best grasp) made hostile one field at a time the way a buggy
//! client or a hand-written message would (fingers dropped or repeated, a
//! radius of zero or 1e300, an approach that is not a unit vector, poses
//! and spreads far out of range, part loops broken, any seed).
//!
//! The property: [`SimRobot::check_request`] refuses it with a reason, or
//! the simulation runs it to an end within its step budget, never panics,
//! and a grasp it reports held leaves the part at a finite pose. Bounded
//! for CI by the number of cases (`PROPTEST_CASES` raises it).

use crate::robot::SimRobot;
use proptest::prelude::*;
use rfa_shared::msg::ExecuteRequest;
use std::path::Path;
use std::time::{Duration, Instant};

const HOSTILE: &[f64] = &[0.0, -0.0, -1.0, 1e-12, 1e-300, 1e6, 1e12, 1e300, -1e300, f64::MAX, f64::MIN_POSITIVE];

fn fixture() -> ExecuteRequest {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/messages/execute-plate.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: no longer an ExecuteRequest: {e}", p.display()))
}

fn robot() -> SimRobot {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
    let config = rfa_shared::config::ConfigDir::load(&root).unwrap();
    SimRobot::from_config(&config.cell, &config.cell.robots[0].id).unwrap()
}

#[derive(Debug, Clone)]
enum Hostile {
    DropFingers(usize),
    RepeatFinger(usize),
    FingerRadius(f64),
    Centre(usize, f64, f64),
    Approach(usize, f64, f64),
    Height(usize, f64),
    LoopIndex(usize, usize),
    NoContacts(usize),
    GripperAt(f64, f64),
    PartAt(f64, f64),
    PlacementSpread(f64),
    PartVertex(usize, f64, f64),
    ArcRange(usize),
    Seed(u64),
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![prop::sample::select(HOSTILE), -500.0..500.0f64]
}

fn hostile() -> impl Strategy<Value = Hostile> {
    prop_oneof![
        (0usize..4).prop_map(Hostile::DropFingers),
        (0usize..40).prop_map(Hostile::RepeatFinger),
        value().prop_map(Hostile::FingerRadius),
        (0usize..3, value(), value()).prop_map(|(i, x, y)| Hostile::Centre(i, x, y)),
        (0usize..3, value(), value()).prop_map(|(i, x, y)| Hostile::Approach(i, x, y)),
        (0usize..3, value()).prop_map(|(i, h)| Hostile::Height(i, h)),
        (0usize..3, any::<usize>()).prop_map(|(i, l)| Hostile::LoopIndex(i, l)),
        (0usize..3).prop_map(Hostile::NoContacts),
        (value(), value()).prop_map(|(x, y)| Hostile::GripperAt(x, y)),
        (value(), value()).prop_map(|(x, y)| Hostile::PartAt(x, y)),
        value().prop_map(Hostile::PlacementSpread),
        (any::<usize>(), value(), value()).prop_map(|(v, x, y)| Hostile::PartVertex(v, x, y)),
        any::<usize>().prop_map(Hostile::ArcRange),
        any::<u64>().prop_map(Hostile::Seed),
    ]
}

fn apply(req: &mut ExecuteRequest, h: &Hostile) {
    let fingers = &mut req.grasp.fingers;
    let n = fingers.len().max(1);
    match *h {
        Hostile::DropFingers(k) => fingers.truncate(fingers.len().saturating_sub(k)),
        Hostile::RepeatFinger(k) => {
            if let Some(f) = fingers.first().cloned() {
                fingers.extend(std::iter::repeat_n(f, k));
            }
        }
        Hostile::FingerRadius(r) => req.grasp.finger_radius_mm = r,
        Hostile::Centre(i, x, y) => {
            if let Some(f) = fingers.get_mut(i % n) {
                f.centre_mm = nalgebra::Point2::new(x, y);
            }
        }
        Hostile::Approach(i, x, y) => {
            if let Some(f) = fingers.get_mut(i % n) {
                f.approach = nalgebra::Vector2::new(x, y);
            }
        }
        Hostile::Height(i, h) => {
            if let Some(f) = fingers.get_mut(i % n) {
                f.height_mm = h;
            }
        }
        Hostile::LoopIndex(i, l) => {
            if let Some(f) = fingers.get_mut(i % n) {
                f.loop_index = l;
            }
        }
        Hostile::NoContacts(i) => {
            if let Some(f) = fingers.get_mut(i % n) {
                f.contacts_mm.clear();
            }
        }
        Hostile::GripperAt(x, y) => req.grasp.gripper_in_part.translation.vector = nalgebra::Vector3::new(x, y, 0.0),
        Hostile::PartAt(x, y) => req.part_pose_world.translation.vector = nalgebra::Vector3::new(x, y, 0.0),
        Hostile::PlacementSpread(s) => {
            req.placement_error = Some(rfa_shared::config::PoseErrorStd {
                x_mm: s,
                y_mm: s,
                rz_mrad: s,
                z_mm: 0.0,
                rx_mrad: 0.0,
                ry_mrad: 0.0,
            })
        }
        Hostile::PartVertex(v, x, y) => {
            let loops = req.part.loops.len();
            let l = &mut req.part.loops[v % loops];
            let k = v % l.vertices_mm.len();
            l.vertices_mm[k] = nalgebra::Point2::new(x, y);
        }
        Hostile::ArcRange(a) => {
            if let Some(l) = req.part.loops.iter_mut().find(|l| !l.arcs.is_empty()) {
                l.arcs[0].first_vertex = a;
            }
        }
        Hostile::Seed(s) => req.seed = s,
    }
}

fn cases(n: u32) -> ProptestConfig {
    let (cases, seed) = rfa_shared::stats::property_test_budget(n);
    let rng_seed = proptest::test_runner::RngSeed::Fixed(seed);
    ProptestConfig { cases, rng_seed, failure_persistence: None, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(cases(32))]

    #[test]
    fn a_hostile_execute_request_is_refused_with_a_reason_or_simulated_to_an_end(
        edits in prop::collection::vec(hostile(), 1..4),
    ) {
        let robot = robot();
        let mut req = fixture();
        for e in &edits {
            apply(&mut req, e);
        }
        match robot.check_request(&req) {
            Err(reason) => prop_assert!(!reason.to_string().trim().is_empty()),
            Ok(()) => {
                let started = Instant::now();
                let out = robot.execute(&req, &mut |_, _| {});
                prop_assert!(started.elapsed() < Duration::from_secs(60), "took {:?}", started.elapsed());
                prop_assert!(out.steps <= robot.mechanics.max_steps, "{} steps", out.steps);
                if out.status == rfa_shared::msg::GraspStatus::Held {
                    let t = out.part_in_gripper_final.translation.vector;
                    prop_assert!(t.iter().all(|v| v.is_finite()), "held at {t:?}");
                }
            }
        }
    }
}

#[test]
fn the_fixture_request_is_accepted_and_held() {
    // The property above is only as strong as its starting point: a request
    // that the simulator executes and holds.
    let robot = robot();
    let req = fixture();
    robot.check_request(&req).unwrap();
    let out = robot.execute(&req, &mut |_, _| {});
    assert_eq!(out.status, rfa_shared::msg::GraspStatus::Held, "{:?}", out.status);
}

#[test]
fn the_parallel_jaw_refuses_a_grasp_its_jaw_cannot_reach_before_simulating_it() {
    // The fixture's grasp was planned for independent fingers; moving one
    // finger's planned contact behind it leaves no layout of the jaw that
    // presses it, and the request is refused with the jaw's reason.
    let mut robot = robot();
    robot.kinematics = rfa_shared::config::GripperKinematics::ParallelJaw;
    let mut req = fixture();
    let f = &mut req.grasp.fingers[0];
    let behind = f.centre_mm - (f.contacts_mm[0] - f.centre_mm);
    f.contacts_mm[0] = behind;
    let e = robot.check_request(&req).unwrap_err().to_string();
    assert!(e.contains("the parallel jaw cannot execute this grasp") && e.contains("unreachable"), "{e}");
    // Executed without the check (as the campaign does), the grasp fails
    // with the same reason before any motion: the independent fingers do
    // not stand in for the jaw.
    let out = robot.execute(&req, &mut |_, _| {});
    match &out.status {
        rfa_shared::msg::GraspStatus::Failed { reason } => assert_eq!(reason, &e),
        held => panic!("executed as {held:?}"),
    }
    assert_eq!((out.steps, out.finger_travel_mm.len()), (0, 0));
    // With independent fingers the same request is the planner's business.
    robot.kinematics = rfa_shared::config::GripperKinematics::Independent;
    assert!(robot.check_request(&req).is_ok());
}
