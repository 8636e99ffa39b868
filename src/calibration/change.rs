//! A sequential test for a step in the mean of a 6-vector (rotation;
//! translation) observed with a known covariance per observation: the
//! window-limited generalized likelihood ratio (GLR) of Lai (1995) and
//! Willsky & Jones (1976), made robust by clipping each observation's
//! whitened deviation (Huber) and capping the weight it claims relative to a
//! typical observation. The drift watch (issue 17) runs one per stream.
//!
//! For a change starting `n` observations ago, the information-weighted
//! (Huber) mean `δ̂` of the deviations from the baseline has covariance about
//! `(Σ Λᵢ)⁻¹`; with the baseline's own uncertainty `Σ₀` added, the statistic
//! `g_n = δ̂ᵀ ((Σ Λᵢ)⁻¹ + Σ₀)⁻¹ δ̂` is χ² with 6 degrees of freedom under no
//! change. The test alarms when the largest `g_n` over the window passes a
//! threshold set from the false-alarm rate wanted per observation.

use super::robust::cap_information;
pub use super::robust::{robust_mean, RobustMean, CHI2_6_MEDIAN};
use super::uncertainty::normal_quantile;
use nalgebra::{Matrix6, Vector6};
use serde::Serialize;
use std::collections::VecDeque;

/// Degrees of freedom of one observation: rotation and translation, 3 each.
pub const DOF: f64 = 6.0;
/// The longest window a test may keep (3 s at 30 fps).
pub const MAX_WINDOW: usize = 90;

/// How a [`ShiftTest`] decides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShiftTestConfig {
    /// Observations kept: the longest change segment tested.
    pub window: usize,
    /// The shortest change segment tested: a change must persist this many
    /// observations, so that one or two bad detections cannot alarm (2 gross
    /// outliers among 5 observations of typical weight raise the robust
    /// statistic by about `(4/3)·c²` = 21, `c` the clip, on top of the
    /// inliers' own noise: below the threshold).
    pub min_segment: usize,
    /// An observation's whitened deviation is clipped to this norm (σ) before
    /// it enters the statistic: a gross outlier weighs no more than a 4σ one.
    pub clip_sigma: f64,
    /// False alarms wanted per observation when nothing changes (the
    /// threshold spreads it over the window's segments, Bonferroni).
    pub false_alarm_per_frame: f64,
    /// No observation weighs more than this many typical ones
    /// ([`Baseline::frame_information`]), in any direction: a wrong pose
    /// solution (a flipped marker) is linearised where it is, and may claim
    /// far more precision than the frames around it. Clipping bounds its
    /// whitened deviation, not the weight it claims: two gross outliers in a
    /// shortest segment raise its statistic by about `(4/3)·c²·r` (`c` the
    /// clip, `r` this ratio) on top of the inliers' own noise — 32 at 1.5,
    /// below the threshold; the 15 cm table marker's flips at 640×480 claimed
    /// 3× and more, and raised false alarms (docs/accuracy.md).
    pub max_information_ratio: f64,
}

impl Default for ShiftTestConfig {
    fn default() -> Self {
        ShiftTestConfig {
            window: 30,
            min_segment: 5,
            clip_sigma: 4.0,
            false_alarm_per_frame: 1e-7,
            max_information_ratio: 1.5,
        }
    }
}

impl ShiftTestConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=MAX_WINDOW).contains(&self.window) {
            return Err(format!(
                "window {} must be between 1 and {MAX_WINDOW}",
                self.window
            ));
        }
        if !(1..=self.window).contains(&self.min_segment) {
            return Err(format!(
                "min_segment {} must be between 1 and the window ({})",
                self.min_segment, self.window
            ));
        }
        if !(self.clip_sigma.is_finite() && self.clip_sigma > 0.0) {
            return Err(format!("clip_sigma {} must be positive", self.clip_sigma));
        }
        if !(self.max_information_ratio.is_finite() && self.max_information_ratio >= 1.0) {
            return Err(format!(
                "max_information_ratio {} must be at least 1",
                self.max_information_ratio
            ));
        }
        if !(self.false_alarm_per_frame > 0.0 && self.false_alarm_per_frame < 0.5) {
            return Err(format!(
                "false_alarm_per_frame {} must be between 0 and 0.5",
                self.false_alarm_per_frame
            ));
        }
        Ok(())
    }

    /// The segment lengths tested: every one up to twice the shortest (a
    /// fresh change is decided there), then every fifth, and the window.
    pub fn segments(&self) -> impl Iterator<Item = usize> {
        let (min, window) = (self.min_segment, self.window);
        (min..=window).filter(move |&n| n <= 2 * min || n % 5 == 0 || n == window)
    }

    /// The alarm threshold on `g_n`.
    pub fn threshold(&self) -> f64 {
        let segments = self.segments().count() as f64;
        chi2_upper_quantile(DOF, self.false_alarm_per_frame / segments)
    }
}

/// `x` with `P(χ²_k > x) = alpha`: Wilson–Hilferty's cube-root normal
/// approximation (within a few per cent in the far tail for k = 6, which the
/// false-alarm measurements in docs/accuracy.md check end to end).
pub fn chi2_upper_quantile(k: f64, alpha: f64) -> f64 {
    let z = normal_quantile(1.0 - alpha);
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// What the stream looked like before any change: the mean deviation and the
/// covariance of that mean (its estimation error plus a floor for what the
/// per-observation model leaves out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    pub mean: Vector6<f64>,
    pub covariance: Matrix6<f64>,
    /// The information of a typical observation (the mean over the frames
    /// that set the baseline, in the units the observations are pushed in).
    pub frame_information: Matrix6<f64>,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    timestamp_us: i64,
    /// Deviation from the baseline, unclipped.
    deviation: Vector6<f64>,
    information: Matrix6<f64>,
    /// `Λ·clip(deviation)`.
    clipped_information_deviation: Vector6<f64>,
}

/// The most likely change over the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftEstimate {
    /// `g_n` of the best segment.
    pub statistic: f64,
    /// Its length (observations) and the timestamp of its first observation.
    pub segment: usize,
    pub start_us: i64,
    /// The shift over the segment: a Huber M-estimate (outliers down-weighted,
    /// not clipped towards the baseline), relative to the baseline.
    pub shift: Vector6<f64>,
}

/// One stream's windowed GLR test.
#[derive(Debug, Clone)]
pub struct ShiftTest {
    config: ShiftTestConfig,
    threshold: f64,
    baseline: Baseline,
    entries: VecDeque<Entry>,
}

impl ShiftTest {
    pub fn new(config: ShiftTestConfig, baseline: Baseline) -> Result<Self, String> {
        config.validate()?;
        if baseline.frame_information.cholesky().is_none() {
            return Err("the baseline's frame information is not positive definite".into());
        }
        Ok(ShiftTest {
            config,
            threshold: config.threshold(),
            baseline,
            entries: VecDeque::with_capacity(config.window),
        })
    }

    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    pub fn baseline(&self) -> &Baseline {
        &self.baseline
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Observations at or after `start_us` in the window.
    pub fn count_since(&self, start_us: i64) -> usize {
        self.entries
            .iter()
            .filter(|e| e.timestamp_us >= start_us)
            .count()
    }

    /// Starts afresh from a new baseline (after a change has been accepted).
    pub fn rebaseline(&mut self, baseline: Baseline) {
        self.baseline = baseline;
        self.entries.clear();
    }

    /// Adds one observation (`value` in the stream's units, `covariance` its
    /// covariance). Returns its squared Mahalanobis distance from the
    /// baseline, or `None` (nothing added) when the covariance is not
    /// positive definite or the value is not finite.
    pub fn push(
        &mut self,
        timestamp_us: i64,
        value: &Vector6<f64>,
        covariance: &Matrix6<f64>,
    ) -> Option<f64> {
        if !value.iter().all(|v| v.is_finite()) {
            return None;
        }
        let information = cap_information(
            &covariance.cholesky()?.inverse(),
            &self.baseline.frame_information,
            self.config.max_information_ratio,
        )?;
        let deviation = value - self.baseline.mean;
        let m2 = deviation.dot(&(information * deviation));
        if !m2.is_finite() {
            return None;
        }
        let c = self.config.clip_sigma;
        let scale = if m2 > c * c { c / m2.sqrt() } else { 1.0 };
        if self.entries.len() == self.config.window {
            self.entries.pop_front();
        }
        self.entries.push_back(Entry {
            timestamp_us,
            deviation,
            information,
            clipped_information_deviation: information * deviation * scale,
        });
        Some(m2)
    }

    /// `g_n` of the last `n` observations (0 when there are fewer).
    pub fn statistic_over(&self, n: usize) -> f64 {
        if n == 0 || n > self.entries.len() {
            return 0.0;
        }
        self.statistic(n, &self.robust_shift(n)).unwrap_or(0.0)
    }

    /// The segment (of at least `min_segment` observations) with the largest
    /// statistic, or `None` when there are too few observations.
    pub fn best(&self) -> Option<ShiftEstimate> {
        let mut best: Option<ShiftEstimate> = None;
        for n in self
            .config
            .segments()
            .take_while(|&n| n <= self.entries.len())
        {
            let shift = self.robust_shift(n);
            let Some(statistic) = self.statistic(n, &shift) else {
                continue;
            };
            if best.is_none_or(|b| statistic > b.statistic) {
                best = Some(ShiftEstimate {
                    statistic,
                    segment: n,
                    start_us: self.entries[self.entries.len() - n].timestamp_us,
                    shift,
                });
            }
        }
        best
    }

    /// Whether the best segment passes the threshold; then the estimate is
    /// that of [`Self::change`] (its statistic the alarm's).
    pub fn alarm(&self) -> Option<ShiftEstimate> {
        let alarm = self.best().filter(|b| b.statistic > self.threshold)?;
        Some(ShiftEstimate {
            statistic: alarm.statistic,
            ..self.change().unwrap_or(alarm)
        })
    }

    /// The most likely change point in the window (the segment whose robust
    /// log-likelihood ratio is largest, any length) and the shift after it:
    /// the segments of the test are kept short to decide fast, and may reach
    /// back across the change.
    pub fn change(&self) -> Option<ShiftEstimate> {
        let mut best: Option<ShiftEstimate> = None;
        for n in 1..=self.entries.len() {
            let shift = self.robust_shift(n);
            let lr = 2.0 * self.huber_drop(n, &shift);
            if best.is_none_or(|b| lr > b.statistic) {
                best = Some(ShiftEstimate {
                    statistic: lr,
                    segment: n,
                    start_us: self.entries[self.entries.len() - n].timestamp_us,
                    shift,
                });
            }
        }
        best
    }

    /// Huber M-estimate of the mean deviation of the last `n` observations.
    pub fn robust_shift(&self, n: usize) -> Vector6<f64> {
        let n = n.min(self.entries.len());
        let recent = || self.entries.iter().skip(self.entries.len() - n);
        let (info, eta) = self.sums(n);
        let mut shift = info.cholesky().map_or(Vector6::zeros(), |c| c.solve(&eta));
        let c = self.config.clip_sigma;
        for _ in 0..8 {
            let mut wi = Matrix6::zeros();
            let mut we = Vector6::zeros();
            for e in recent() {
                let d = e.deviation - shift;
                let m = d.dot(&(e.information * d)).sqrt();
                let w = if m > c { c / m } else { 1.0 };
                wi += e.information * w;
                we += e.information * e.deviation * w;
            }
            match wi.cholesky() {
                Some(ch) => shift = ch.solve(&we),
                None => break,
            }
        }
        shift
    }

    /// How much the Huber loss of the last `n` observations drops when they
    /// are shifted by `shift`.
    fn huber_drop(&self, n: usize, shift: &Vector6<f64>) -> f64 {
        let c = self.config.clip_sigma;
        let huber = |m2: f64| {
            if m2 <= c * c {
                m2 / 2.0
            } else {
                c * m2.sqrt() - c * c / 2.0
            }
        };
        self.entries
            .iter()
            .rev()
            .take(n)
            .map(|e| {
                let after = e.deviation - shift;
                huber(e.deviation.dot(&(e.information * e.deviation)))
                    - huber(after.dot(&(e.information * after)))
            })
            .sum()
    }

    fn sums(&self, n: usize) -> (Matrix6<f64>, Vector6<f64>) {
        let mut info = Matrix6::zeros();
        let mut eta = Vector6::zeros();
        for e in self.entries.iter().rev().take(n) {
            info += e.information;
            eta += e.clipped_information_deviation;
        }
        (info, eta)
    }

    /// The statistic of the last `n` observations shifted by `shift`: the
    /// smaller of twice the drop of their Huber loss (the robust
    /// log-likelihood ratio: an outlier's weight is bounded, and a segment
    /// that reaches back before the change pays for the frames that do not
    /// fit) and `δᵀ(S⁻¹ + Σ₀)⁻¹δ` with `S = Σ Λᵢ` (the shift against the
    /// baseline's uncertainty too). Without outliers and baseline error both
    /// are `δᵀSδ`, χ²₆ under no change; the smaller is conservative.
    fn statistic(&self, n: usize, shift: &Vector6<f64>) -> Option<f64> {
        let drop = self.huber_drop(n, shift);
        let (info, _) = self.sums(n);
        let gauss = shift.dot(&(info * shift));
        if !(gauss > 0.0) {
            return Some(0.0);
        }
        let total = info.cholesky()?.inverse() + self.baseline.covariance;
        let with_baseline = shift.dot(&total.cholesky()?.solve(shift));
        let g = (2.0 * drop).min(with_baseline).max(0.0);
        g.is_finite().then_some(g)
    }
}

#[cfg(test)]
mod tests {
    use super::super::robust::gaussian_noise as noise;
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_threshold_matches_chi2_tables() {
        // χ²₆ upper quantiles: 12.592 (5 %), 22.458 (0.1 %).
        assert!((chi2_upper_quantile(6.0, 0.05) - 12.592).abs() < 0.1);
        assert!((chi2_upper_quantile(6.0, 1e-3) - 22.458).abs() < 0.3);
    }

    #[test]
    fn a_step_is_found_with_its_size_and_start_and_noise_alone_is_not() {
        let sigma = Vector6::new(0.01, 0.01, 0.01, 0.001, 0.001, 0.02);
        let cov = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
        let baseline = Baseline {
            mean: Vector6::zeros(),
            covariance: cov / 30.0,
            frame_information: cov.try_inverse().unwrap(),
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut test = ShiftTest::new(ShiftTestConfig::default(), baseline).unwrap();
        for i in 0..3000 {
            test.push(i, &noise(&mut rng, &sigma), &cov);
            assert!(test.alarm().is_none(), "false alarm at {i}");
        }
        let step = Vector6::new(0.0, 0.0, 0.0, 0.02, 0.0, 0.0);
        let mut flagged = None;
        for i in 3000..3030 {
            test.push(i, &(step + noise(&mut rng, &sigma)), &cov);
            if let Some(a) = test.alarm() {
                flagged = Some((i, a));
                break;
            }
        }
        let (i, a) = flagged.expect("a 20σ step is flagged");
        assert!(i < 3000 + 6, "flagged at {i}");
        assert!(
            a.start_us >= 2999 && a.start_us <= 3001,
            "start {}",
            a.start_us
        );
        assert!((a.shift[3] - 0.02).abs() < 0.002, "shift {}", a.shift[3]);
    }

    #[test]
    fn two_gross_outliers_in_a_row_do_not_alarm() {
        let sigma = Vector6::repeat(0.01);
        let cov = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
        let baseline = Baseline {
            mean: Vector6::zeros(),
            covariance: cov / 30.0,
            frame_information: cov.try_inverse().unwrap(),
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let mut test = ShiftTest::new(ShiftTestConfig::default(), baseline).unwrap();
        for i in 0..200 {
            let mut v = noise(&mut rng, &sigma);
            if i % 50 == 10 || i % 50 == 11 {
                v += Vector6::repeat(1.0); // 100σ: a flipped pose
            }
            test.push(i, &v, &cov);
            assert!(test.alarm().is_none(), "alarm at {i}");
        }
    }

    #[test]
    fn an_outlier_claiming_more_precision_weighs_no_more_than_the_cap() {
        // A flipped pose solution is linearised at its own (wrong) pose and
        // may claim several times the precision of the frames around it:
        // capped, it moves the statistic exactly as one at the cap does.
        let sigma = Vector6::repeat(0.01);
        let cov = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
        let baseline = Baseline {
            mean: Vector6::zeros(),
            covariance: cov / 30.0,
            frame_information: cov.try_inverse().unwrap(),
        };
        let outlier = Vector6::new(1.0, 1.0, 1.0, 0.0, 0.0, 0.0);
        let largest = |config: ShiftTestConfig, claimed_ratio: f64| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(6);
            let mut test = ShiftTest::new(config, baseline).unwrap();
            let mut largest = 0.0f64;
            for i in 0..400 {
                let (v, c) = if i % 40 == 20 || i % 40 == 23 {
                    (outlier, cov / claimed_ratio)
                } else {
                    (noise(&mut rng, &sigma), cov)
                };
                test.push(i, &v, &c);
                largest = largest.max(test.best().map_or(0.0, |b| b.statistic));
            }
            largest
        };
        let config = ShiftTestConfig::default();
        let cap = config.max_information_ratio;
        let capped = largest(config, 10.0);
        assert!((capped - largest(config, cap)).abs() < 1e-6 * capped);
        let uncapped = ShiftTestConfig {
            max_information_ratio: 1e6,
            ..config
        };
        let claimed = largest(uncapped, 10.0);
        assert!(
            claimed > 1.5 * capped,
            "uncapped {claimed:.1}, capped {capped:.1}"
        );
    }
}
