//! Timing helper shared by the benchmarks (included with `#[path]`).

use std::time::Instant;

/// Median wall time (ms) of `runs` calls of `f`.
pub fn median_ms(mut f: impl FnMut(), runs: usize) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[runs / 2]
}
