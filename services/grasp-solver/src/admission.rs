//! What a solve request may cost, checked before any work: requests come
//! off the network, so the results asked for and Algorithm 1's finger
//! tuples are bounded by cell.toml's `[solver_service]`.
//!
//! ## Entry points
//! - [`admit`]`(part, request, limits)`: `Ok` or the [`Refusal`] naming the
//!   bound and the field to change.

use rfa_shared::msg::SolveRequest;
use rfa_shared::part::PartModel;

/// What one solver instance accepts from the network: cell.toml's
/// `[solver_service]` (`concurrent_solves = 0` is one per core).
pub use rfa_shared::config::SolverServiceConfig as Limits;

/// Why [`admit`] refuses a request: the bound, the setting that sets it,
/// and the request's field to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// More results asked for than `max_results`.
    #[error("max_results = {asked}: this solver returns at most {max} grasps per request (cell.toml [solver_service] max_results); ask for fewer")]
    TooManyResults { asked: usize, max: usize },
    /// Algorithm 1 on more finger tuples than `max_brute_tuples`, with the
    /// spacing (mm, rounded up to 0.01) that would fit.
    #[error("algorithm = \"brute\": {samples} samples at spacing_mm = {spacing_mm} make {tuples:.3e} finger tuples, over this solver's budget of {budget:.0e} per request (cell.toml [solver_service] max_brute_tuples); raise spacing_mm to {fitting_spacing_mm:.2} or more, or use algorithm = \"exact\"")]
    TooManyTuples { samples: usize, spacing_mm: f64, tuples: f64, budget: f64, fitting_spacing_mm: f64 },
}

/// Checks a request against `limits` before any work.
///
/// # Errors
/// [`Refusal`]: more results than `max_results`, or Algorithm 1 on more
/// tuples than `max_brute_tuples` (with the spacing that would fit). A
/// request the solve itself refuses (a bad spacing or finger count) is
/// admitted, for the solve to explain.
///
/// Performance: Algorithm 1's samples are counted, not taken.
pub fn admit(part: &PartModel, req: &SolveRequest, limits: &Limits) -> Result<(), Refusal> {
    if req.max_results > limits.max_results {
        return Err(Refusal::TooManyResults { asked: req.max_results, max: limits.max_results });
    }
    if req.algorithm == rfa_shared::msg::Algorithm::Brute {
        // A bad request (spacing, fingers) is left for the solve to explain.
        if let Ok(n) = crate::algorithm1::sample_count(part, req) {
            let tuples = rfa_shared::stats::binomial(n, req.fingers);
            if tuples > limits.max_brute_tuples {
                // Tuples grow as (length / spacing)^fingers.
                let fits = req.spacing_mm * (tuples / limits.max_brute_tuples).powf(1.0 / req.fingers as f64);
                return Err(Refusal::TooManyTuples {
                    samples: n,
                    spacing_mm: req.spacing_mm,
                    tuples,
                    budget: limits.max_brute_tuples,
                    fitting_spacing_mm: (fits * 100.0).ceil() / 100.0,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;
    use rfa_shared::msg::Algorithm;
    use rfa_shared::part::{LoopKind, PartLoop};

    fn plate() -> PartModel {
        let poly = |v: &[[f64; 2]]| v.iter().map(|p| Point2::new(p[0], p[1])).collect();
        PartModel::from_loops(
            "t",
            1.5,
            vec![
                PartLoop::new(LoopKind::Outer, false, poly(&[[0.0, 0.0], [200.0, 0.0], [200.0, 150.0], [0.0, 150.0]])),
                PartLoop::new(
                    LoopKind::Hole,
                    true,
                    poly(&[[60.0, 40.0], [140.0, 40.0], [140.0, 100.0], [60.0, 100.0]]),
                ),
            ],
        )
        .unwrap()
    }

    #[test]
    fn costly_requests_are_refused_before_any_work_naming_the_field_to_change() {
        let (part, limits) = (plate(), Limits::default());
        let mut req = SolveRequest::new(part.id.clone());
        assert!(admit(&part, &req, &limits).is_ok());
        req.max_results = 101;
        let e = admit(&part, &req, &limits).unwrap_err();
        assert!(e.to_string().contains("max_results = 101"), "{e:?}");
        req.max_results = 20;
        req.algorithm = Algorithm::Brute;
        req.spacing_mm = 1.0;
        assert!(admit(&part, &req, &limits).is_ok(), "about 260 samples are cheap");
        req.spacing_mm = 0.2;
        let e = admit(&part, &req, &limits).unwrap_err().to_string();
        assert!(e.contains("raise spacing_mm to") && e.contains("budget"), "{e}");
        // The spacing it suggests fits the budget.
        let at: f64 = e.split("raise spacing_mm to ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        req.spacing_mm = at;
        assert!(admit(&part, &req, &limits).is_ok(), "spacing {at} suggested but refused");
    }
}
