//! Small statistics helpers used by the sequencer and the campaign reports,
//! and the solver's counts of finger tuples and vertex subsets.

/// Sample standard deviation (n − 1 in the denominator); 0 for fewer than 2 values.
pub fn sample_std(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    var.sqrt()
}

pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        0.0
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// The spread of pose errors: sample standard deviations of the three
/// translations (mm) and the three rotations (mrad), for run summaries and
/// campaign tables alike.
pub fn pose_spread(errors: &[crate::pose::PoseError6]) -> (crate::msg::StdMm, crate::msg::StdMrad) {
    let col = |f: fn(&crate::pose::PoseError6) -> f64| sample_std(&errors.iter().map(f).collect::<Vec<_>>());
    (
        crate::msg::StdMm { x: col(|e| e.x_mm), y: col(|e| e.y_mm), z: col(|e| e.z_mm) },
        crate::msg::StdMrad { rx: col(|e| e.rx_rad) * 1e3, ry: col(|e| e.ry_rad) * 1e3, rz: col(|e| e.rz_rad) * 1e3 },
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn std_of_known_values() {
        assert!((super::sample_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]) - 2.138089935).abs() < 1e-6);
        assert_eq!(super::sample_std(&[1.0]), 0.0);
    }
}

/// SplitMix64 of a (seed, stream) pair: distinct, reproducible seeds for
/// every stream of one seed (per-trial draws of jobs and campaigns).
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ stream.wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The budget of a property test (the services' `property_tests`):
/// `default_cases` cases drawn from one fixed seed, so that every run, CI's
/// included, tries the same cases; `PROPTEST_CASES` and `PROPTEST_RNG_SEED`
/// choose others for a longer hunt. Returns (cases, seed).
pub fn property_test_budget(default_cases: u32) -> (u32, u64) {
    let var = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<u64>().ok());
    let cases = var("PROPTEST_CASES").map_or(default_cases, |n| n.min(u32::MAX as u64) as u32);
    (cases, var("PROPTEST_RNG_SEED").unwrap_or(0x5eed_2026))
}

/// C(n, k) as a float (no overflow for the sizes met: finger tuples of
/// Algorithm 1's samples, vertex subsets of a closure LP).
pub fn binomial(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    (0..k).map(|i| (n - i) as f64 / (i + 1) as f64).product()
}
