//! Summaries of repeated measurements, shared by both applications' studies
//! and trials.

use serde::Serialize;

/// Distribution summary of one quantity.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Stats {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Stats {
    /// Summary of `values` (NaN entries ignored).
    pub fn of(values: impl Iterator<Item = f64>) -> Stats {
        let mut v: Vec<f64> = values.filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return Stats { mean: f64::NAN, median: f64::NAN, min: f64::NAN, max: f64::NAN };
        }
        let median = if v.len() % 2 == 1 { v[v.len() / 2] } else { 0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2]) };
        Stats { mean: v.iter().sum::<f64>() / v.len() as f64, median, min: v[0], max: v[v.len() - 1] }
    }
}
