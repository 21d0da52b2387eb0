//! Property tests of `grasp/solve`'s domain side: the shipped plate (the
//! part of `tests/fixtures/messages/execute-plate.json`) and the cell's
//! request (`solve-plate.json`), made hostile a few fields at a time the
//! way a buggy client would (no fingers or a hundred, a radius or spacing
//! of zero or 1e300, fractions outside [0, 1], error spreads of any size,
//! weights of any sign, either algorithm and criterion).
//!
//! The property: [`crate::admission::admit`] with the shipped limits refuses
//! it, or [`crate::solve_with`] answers (grasps or an error naming the
//! problem) within a bounded time, never panics, and every grasp it
//! returns is well formed (one finger plan per finger, unit approaches,
//! a prediction whose probabilities lie in [0, 1]). Bounded for CI by the
//! number of cases (`PROPTEST_CASES` raises it).

use proptest::prelude::*;
use rfa_shared::msg::{Algorithm, ExecuteRequest, Metrics, SolutionCriterion, SolveRequest};
use rfa_shared::part::PartModel;
use std::path::Path;
use std::time::{Duration, Instant};

const HOSTILE: &[f64] = &[0.0, -1.0, 1e-12, 1e-300, 0.5, 2.0, 1e6, 1e300, -1e300, f64::MAX];

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/messages").join(name);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: no longer decodes: {e}", p.display()))
}

fn part() -> PartModel {
    fixture::<ExecuteRequest>("execute-plate.json").part
}

fn limits() -> crate::admission::Limits {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
    rfa_shared::config::ConfigDir::load(&root).unwrap().cell.solver_service
}

#[derive(Debug, Clone)]
enum Hostile {
    Fingers(usize),
    Radius(f64),
    Spacing(f64),
    Fraction(f64),
    MaxResults(usize),
    Brute,
    Perimeter,
    GrooveAngle(f64),
    Weight(f64),
    ConvergentRegion(f64),
    GrooveHeight(f64),
    StartSpread(f64),
    FingerSpread(f64),
    Clearance(f64),
    RankingOnly,
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![prop::sample::select(HOSTILE), -10.0..10.0f64]
}

fn hostile() -> impl Strategy<Value = Hostile> {
    prop_oneof![
        prop_oneof![0usize..8, Just(100), Just(usize::MAX)].prop_map(Hostile::Fingers),
        value().prop_map(Hostile::Radius),
        value().prop_map(Hostile::Spacing),
        value().prop_map(Hostile::Fraction),
        prop_oneof![0usize..30, Just(usize::MAX)].prop_map(Hostile::MaxResults),
        Just(Hostile::Brute),
        Just(Hostile::Perimeter),
        value().prop_map(Hostile::GrooveAngle),
        value().prop_map(Hostile::Weight),
        value().prop_map(Hostile::ConvergentRegion),
        value().prop_map(Hostile::GrooveHeight),
        value().prop_map(Hostile::StartSpread),
        value().prop_map(Hostile::FingerSpread),
        value().prop_map(Hostile::Clearance),
        Just(Hostile::RankingOnly),
    ]
}

fn apply(req: &mut SolveRequest, h: &Hostile) {
    match *h {
        Hostile::Fingers(n) => req.fingers = n,
        Hostile::Radius(r) => req.finger_radius_mm = r,
        Hostile::Spacing(s) => req.spacing_mm = s,
        Hostile::Fraction(f) => req.min_perimeter_fraction = f,
        Hostile::MaxResults(n) => req.max_results = n,
        Hostile::Brute => req.algorithm = Algorithm::Brute,
        Hostile::Perimeter => req.criterion = SolutionCriterion::Perimeter,
        Hostile::GrooveAngle(a) => req.groove_included_angle_rad = a,
        Hostile::Weight(w) => req.ranking.epsilon = w,
        Hostile::ConvergentRegion(c) => req.min_convergent_region_mm = c,
        Hostile::GrooveHeight(h) => req.groove_height_mm = h,
        Hostile::StartSpread(s) => req.errors.start_std.x_mm = s,
        Hostile::FingerSpread(s) => req.errors.finger_position_std_mm = s,
        Hostile::Clearance(c) => req.errors.start_clearance_mm = c,
        Hostile::RankingOnly => req.metrics = Metrics::Ranking,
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
    fn a_hostile_solve_request_is_refused_or_answered_with_well_formed_grasps(
        edits in prop::collection::vec(hostile(), 1..4),
    ) {
        let part = part();
        let mut req: SolveRequest = fixture("solve-plate.json");
        for e in &edits {
            apply(&mut req, e);
        }
        if let Err(refused) = crate::admission::admit(&part, &req, &limits()) {
            prop_assert!(!refused.to_string().trim().is_empty());
            return Ok(());
        }
        let started = Instant::now();
        let solved = crate::solve_with(&part, &req);
        prop_assert!(started.elapsed() < Duration::from_secs(60), "took {:?}", started.elapsed());
        match solved {
            Err(e) => prop_assert!(!e.to_string().trim().is_empty()),
            Ok((grasps, _)) => {
                prop_assert!(grasps.len() <= req.max_results);
                // The reply crosses the bus: nothing JSON cannot carry.
                let wire = serde_json::to_string(&grasps).map_err(|e| TestCaseError::fail(e.to_string()))?;
                let back: Result<Vec<rfa_shared::msg::Grasp>, _> = serde_json::from_str(&wire);
                prop_assert!(back.is_ok(), "the grasps do not survive JSON: {:?}", back.err());
                for g in &grasps {
                    prop_assert_eq!(g.fingers.len(), req.fingers);
                    for f in &g.fingers {
                        prop_assert!((f.approach.norm() - 1.0).abs() < 1e-6, "approach {:?}", f.approach);
                    }
                    if let Some(p) = &g.prediction {
                        prop_assert!((0.0..=1.0).contains(&p.planned_probability), "{}", p.planned_probability);
                        prop_assert!(p.other_end_states.iter().all(|s| (0.0..=1.0).contains(&s.probability)));
                    }
                }
            }
        }
    }
}

#[test]
fn the_fixture_request_is_admitted_and_solved() {
    // The property above starts from a request that works.
    let part = part();
    let req: SolveRequest = fixture("solve-plate.json");
    crate::admission::admit(&part, &req, &limits()).unwrap();
    let (grasps, _) = crate::solve_with(&part, &req).unwrap();
    assert!(!grasps.is_empty());
}
