//! Simulator benchmark: grasps simulated per second, campaign case 1 (the
//! plate, inside-out, the paper's Table 1 spread), side by side:
//! frictionless (one linear cone per contact) against the cell's Coulomb
//! friction (a second-order cone per contact), on one thread, and the
//! campaign's spread over every core. Run with `cargo bench --bench sim`.

use std::time::Instant;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cell-config");
    let config = rfa_shared::config::ConfigDir::load(&root).unwrap();
    let file = rfa_cell::campaign::CampaignFile::load(&root).unwrap();
    let case = file.cases.iter().find(|c| c.case == 1).unwrap().clone();
    let trials = 24;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let run = |friction: f64, threads: usize| {
        let mut cfg = config.clone();
        cfg.cell.sim.friction_coefficient = friction;
        let start = Instant::now();
        let (r, rows) = rfa_cell::campaign::run_case(&cfg, &file, &case, trials, 11, threads, &|_| {}).unwrap();
        let secs = start.elapsed().as_secs_f64();
        let steps: u64 = rows.iter().map(|r| r.steps).sum();
        (trials as f64 / secs, steps as f64 / trials as f64, r.successes)
    };
    let mu = config.cell.sim.friction_coefficient;
    // Interleaved, twice, best of two: drift affects both alike.
    let mut best = [(0.0, 0.0, 0), (0.0, 0.0, 0), (0.0, 0.0, 0)];
    for _ in 0..2 {
        for (slot, (friction, threads)) in [(0.0, 1), (mu, 1), (mu, cores)].into_iter().enumerate() {
            let r = run(friction, threads);
            if r.0 > best[slot].0 {
                best[slot] = r;
            }
        }
    }
    println!("Grasps simulated per second, campaign case 1, {trials} trials (best of 2)");
    println!("| variant | grasps/s | steps/grasp | held |");
    println!("|---|---|---|---|");
    println!("| frictionless, 1 thread (baseline) | {:.1} | {:.0} | {} |", best[0].0, best[0].1, best[0].2);
    println!("| friction {mu}, 1 thread | {:.1} | {:.0} | {} |", best[1].0, best[1].1, best[1].2);
    println!("| friction {mu}, {cores} threads | {:.1} | {:.0} | {} |", best[2].0, best[2].1, best[2].2);
    println!("ratio friction / frictionless (1 thread): {:.2}", best[1].0 / best[0].0);
    println!("ratio {cores} threads / 1 thread: {:.2}", best[2].0 / best[1].0);
    println!("a 100-trial campaign of one case: {:.1} s on {cores} cores", 100.0 / best[2].0);
}
