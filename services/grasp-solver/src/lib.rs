//! # rfa-grasp-solver: where the fingers go
//!
//! Two solvers answer the same request. The default, [`exact`], works on the
//! exact curves of finger centres (each graspable loop offset by the finger
//! radius into the free space: lines, arcs and wedge corners, [`curve`]) and
//! finds solutions by solving the equations that place their points (at
//! corners, where the perimeter is stationary on arcs, at the feet that end
//! maximal-lengths regions). The reference, [`algorithm1`], is the seed
//! paper's Algorithm 1 by brute force on samples of the same curves. Both
//! filter and certify their candidates alike ([`certify`]: first- and
//! second-order closure, 3-D V-groove closure, quality, convergent region).
//!
//! ## Layout
//! - [`admission`]: what a request may cost, checked before any work.
//! - [`curve`]: the exact curve of finger centres of a loop (lines, arcs,
//!   wedge corners), and its sampling for Algorithm 1.
//! - [`algorithm1`]: sampling, the distance table and the brute-force search.
//! - [`exact`]: the exact solver on the curves' corners and elements.
//! - [`pipeline`]: what both solvers share: request checks, the grasped
//!   loops, step 4's filter, and the steps after the search (certification,
//!   convergent region, ranking).
//! - [`certify`]: first- and second-order form closure and the quality of a grasp.
//! - [`predict`]: what a grasp will do: its end state, spread, other end
//!   states and 99 % outline error under the cell's error sources.
//! - [`reference`]: independent reference values for tests and benchmarks.
//! - [`service`] (feature `service`, on by default; without it the crate
//!   builds without zenoh): the Zenoh adapter (`grasp/solve`), which fetches parts from
//!   the geometry service and caches them per version.
//!
//! ## Entry points
//! - [`solve_with`]`(part, request) -> Result<(Vec<Grasp>, SolveStats), SolveError>`:
//!   the algorithm the request names.
//! - [`solve_exact`] (the default) and [`solve`] (Algorithm 1) directly.

pub mod admission;
pub mod algorithm1;
pub mod certify;
pub mod curve;
pub mod exact;
pub mod pipeline;
pub mod predict;
#[cfg(test)]
mod property_tests;
pub mod reference;
#[cfg(feature = "service")]
pub mod service;

pub use algorithm1::solve;
pub use exact::solve_exact;
pub use pipeline::{SolveError, SolveStats};

/// Solves with the algorithm the request names, after checking its error
/// sources ([`pipeline::check_error_sources`]: the prediction's inputs).
pub fn solve_with(
    part: &rfa_shared::part::PartModel,
    req: &rfa_shared::msg::SolveRequest,
) -> Result<(Vec<rfa_shared::msg::Grasp>, SolveStats), SolveError> {
    pipeline::check_error_sources(&req.errors)?;
    match req.algorithm {
        rfa_shared::msg::Algorithm::Brute => solve(part, req),
        rfa_shared::msg::Algorithm::Exact => solve_exact(part, req),
    }
}
