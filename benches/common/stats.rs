//! Order statistics shared by the benches that report medians and
//! percentiles (included by `#[path]`, like `apriltag.rs`).

/// Nearest-rank percentile of `v` (p in [0, 1]); NaN for an empty list.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let rank = ((p * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}
