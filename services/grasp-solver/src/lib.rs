//! # rfa-grasp-solver: where the fingers go
//!
//! The reference solver is the seed paper's Algorithm 1 by brute force: the
//! curve of finger centres (each graspable loop offset by the finger radius
//! into the free space) is sampled at a constant spacing, all distances
//! between samples are tabulated, and every tuple of three samples is
//! tested with the acceptance criterion of step 3.
//!
//! ## Layout
//! - [`curve`]: the exact curve of finger centres of a loop (lines, arcs,
//!   wedge corners), and its sampling for Algorithm 1.
//! - [`algorithm1`]: sampling, the distance table and the brute-force search.
//! - [`exact`]: the exact solver on the curves' corners and elements.
//! - [`certify`]: first- and second-order form closure and the quality of a grasp.
//! - [`service`]: the Zenoh adapter (`grasp/solve`), which fetches parts from
//!   the geometry service and caches them per version.
//!
//! ## Entry point
//! [`solve`]`(part, request) -> Result<Vec<Grasp>, SolveError>`.

pub mod algorithm1;
pub mod certify;
pub mod curve;
pub mod exact;
pub mod service;

pub use algorithm1::{solve, SolveError, SolveStats};
pub use exact::solve_exact;

/// Solves with the algorithm the request names.
pub fn solve_with(
    part: &rfa_shared::part::PartModel,
    req: &rfa_shared::msg::SolveRequest,
) -> Result<(Vec<rfa_shared::msg::Grasp>, SolveStats), SolveError> {
    match req.algorithm {
        rfa_shared::msg::Algorithm::Brute => solve(part, req),
        rfa_shared::msg::Algorithm::Exact => solve_exact(part, req),
    }
}
