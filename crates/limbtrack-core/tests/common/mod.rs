//! What several test files measure the same way.

use limbtrack_core::simulate::Simulation;

/// Every estimator, each counting a reading once but `s2s1s2`, which adds its second message.
pub const ESTIMATORS: [&str; 4] = ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"];

/// RMSE [deg] of arm5's five joint angles (`mean` in CSV layout, 15 columns) against the
/// simulation's truth, over the samples from `from` seconds on, averaged over the joints.
pub fn q_rmse_deg(sim: &Simulation, mean: &[f64], from: f64) -> f64 {
    let rows: Vec<usize> = (0..sim.t.len()).filter(|&k| sim.t[k] >= from).collect();
    let sum: f64 =
        rows.iter().map(|&k| (0..5).map(|j| (mean[k * 15 + j] - sim.truth[k * 15 + j]).powi(2)).sum::<f64>()).sum();
    (sum / (5 * rows.len()) as f64).sqrt().to_degrees()
}
