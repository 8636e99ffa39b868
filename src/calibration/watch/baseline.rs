//! The watch's baselines (issue 17): what the streams looked like over the
//! learning frames, each frame's planar solutions chosen as the watched
//! frames choose them.

use super::super::change::{robust_mean, Baseline, RobustMean, ShiftTest};
use super::super::uncertainty::{
    head_marker_residual, CornerNoise, MarkerPoseNoise, PoseCovariance,
};
use super::super::{CalibrationError, Sample};
use super::WatchState;
use super::{
    admits_alternative, apply, floor, inflate_rotation, perturbation, stack, Armed, DriftWatch,
    EXACT,
};
use crate::geometry::Pose;
use nalgebra::{Cholesky, Vector6, U6};

impl DriftWatch {
    /// Sets the baselines from the learning frames.
    pub(super) fn arm(&mut self) -> Result<(), CalibrationError> {
        let s = &self.settings;
        let clip = s.test.clip_sigma;
        let samples: Vec<Sample> = self
            .learning
            .iter()
            .map(|f| {
                self.sample(
                    f.rig_from_center_eye,
                    f.table,
                    f.head,
                    f.table_noise,
                    f.head_noise,
                )
            })
            .collect();
        let noise = CornerNoise::pooled(&samples).ok_or_else(|| {
            CalibrationError::InvalidInput("watch: the learning frames carry no error model".into())
        })?;
        let degenerate = || {
            CalibrationError::InvalidInput(
                "watch: the learning frames' covariances are degenerate".into(),
            )
        };
        // The table's reference: a robust mean about the first pose, over the
        // solutions the corners admit, chosen as the watched frames choose.
        let camera_from_table_marker_first = samples[0].camera_from_table_marker;
        let table_sigma = noise.table_sigma_px;
        let table_value = |pose: &Pose, n: &MarkerPoseNoise| {
            (
                perturbation(pose, &camera_from_table_marker_first),
                n.covariance_per_px2 * table_sigma.powi(2),
            )
        };
        let table_values: Vec<Candidates> = self
            .learning
            .iter()
            .map(|f| {
                [
                    Some(table_value(&f.table, &f.table_noise)),
                    f.table_alternative
                        .filter(|(_, _, e)| admits_alternative(*e, table_sigma))
                        .map(|(p, n, _)| table_value(&p, &n)),
                ]
            })
            .collect();
        let (table, table_chosen) = consistent_mean(&table_values, clip).ok_or_else(degenerate)?;
        let camera_from_table_ref = apply(&table.mean, &camera_from_table_marker_first);
        // Each frame's head residual for both planar solutions of the head
        // marker: the watched frames take the one nearer the baseline, so the
        // baseline must be the mean of such choices too. (The mean of the
        // best solutions alone sits between the two mirror clusters of a
        // face-on marker, and the watched frames, always nearer one of them,
        // would be off it by about the tilt: a shift the streams see forever.)
        let head_values = |through_ref: bool| -> Option<Vec<Candidates>> {
            samples
                .iter()
                .zip(&self.learning)
                .zip(&table_chosen)
                .map(|((s, f), &table_k)| {
                    let mut s = *s;
                    if through_ref {
                        s.camera_from_table_marker = camera_from_table_ref;
                        s.table_noise = Some(EXACT);
                    } else if let (1, Some((p, n, _))) = (table_k, f.table_alternative) {
                        // The table solution the reference chose, as a watched frame would.
                        s.camera_from_table_marker = p;
                        s.table_noise = Some(n);
                    }
                    let residual = |head: Pose, head_noise: MarkerPoseNoise| {
                        let mut s = s;
                        s.camera_from_head_marker = head;
                        s.head_noise = Some(head_noise);
                        let r =
                            head_marker_residual(&self.config, &s, &self.world_from_rig, &noise)?;
                        let cov =
                            inflate_rotation(&r.covariance, self.settings.head_rotation_inflation);
                        Some((stack(&r.rotation_rad, &r.position_m), cov))
                    };
                    Some([
                        Some(residual(f.head, f.head_noise)?),
                        f.head_alternative.and_then(|(h, n)| residual(h, n)),
                    ])
                })
                .collect()
        };
        let a = head_values(false).ok_or_else(degenerate)?;
        let b = head_values(true).ok_or_else(degenerate)?;
        let (a, _) = consistent_mean(&a, clip).ok_or_else(degenerate)?;
        let (b, _) = consistent_mean(&b, clip).ok_or_else(degenerate)?;
        let head_floor = floor(s.head_floor_mm, s.head_floor_deg);
        let table_floor = floor(s.table_floor_mm, s.table_floor_deg);
        // Both head streams widen their frames by A's noise scale.
        let test = |m: &RobustMean, mean, floor, kappa: f64| {
            let baseline = Baseline {
                mean,
                covariance: m.covariance + floor,
                frame_information: m.frame_information * (m.kappa / kappa),
            };
            ShiftTest::new(s.test, baseline).map_err(CalibrationError::InvalidConfig)
        };
        self.armed = Some(Armed {
            noise,
            kappa_head: a.kappa,
            kappa_table: table.kappa,
            camera_from_table_ref,
            head_a: test(&a, a.mean, head_floor, a.kappa)?,
            head_b: test(&b, b.mean, head_floor, a.kappa)?,
            table: test(&table, Vector6::zeros(), table_floor, table.kappa)?,
            table_alarm_frames: None,
        });
        self.state = WatchState::Watching;
        self.learning.clear();
        Ok(())
    }
}

/// A frame's value (`[rotation; position]` and its covariance) for a marker's
/// best planar solution and, when there is one, the other.
type Candidates = [Option<(Vector6<f64>, PoseCovariance)>; 2];

/// A candidate's value and the Cholesky factor of its covariance.
type Factored = (Vector6<f64>, Cholesky<f64, U6>);

/// The robust mean of [`robust_mean`] over frames that each offer up to two
/// hypotheses, each frame taking the one nearer the mean (Mahalanobis), as the
/// watched frames do: from the consensus centre, until the choices settle.
/// Also returns each frame's choice (0 the best, 1 the other).
fn consistent_mean(frames: &[Candidates], clip_sigma: f64) -> Option<(RobustMean, Vec<usize>)> {
    let factors: Vec<[Option<Factored>; 2]> = frames
        .iter()
        .map(|f| f.map(|c| c.and_then(|(v, cov)| Some((v, cov.cholesky()?)))))
        .collect();
    let c2 = clip_sigma * clip_sigma;
    let huber = |m2: f64| {
        if m2 <= c2 {
            m2 / 2.0
        } else {
            clip_sigma * m2.sqrt() - c2 / 2.0
        }
    };
    // Each frame's candidate nearer `centre`, and the summed Huber cost.
    let choose = |centre: &Vector6<f64>| {
        let mut cost = 0.0;
        let chosen: Vec<usize> = factors
            .iter()
            .map(|f| {
                let m2 = |k: usize| {
                    f[k].as_ref().map_or(f64::INFINITY, |(v, ch)| {
                        let d = v - centre;
                        d.dot(&ch.solve(&d))
                    })
                };
                let k = usize::from(m2(1) < m2(0));
                cost += huber(m2(k).min(1e12));
                k
            })
            .collect();
        (chosen, cost)
    };
    // Start from the consensus: the candidate (of up to 32 evenly spread
    // frames, either solution) whose choices cost least. The mean of the best
    // solutions would start between two mirror clusters, where the choices
    // split by noise and may settle split.
    let step = frames.len().div_ceil(32).max(1);
    let mut centre = factors
        .iter()
        .step_by(step)
        .flatten()
        .flatten()
        .map(|(v, _)| (*v, choose(v).1))
        .min_by(|a, b| a.1.total_cmp(&b.1))?
        .0;
    let mut chosen: Vec<usize> = Vec::new();
    let mut estimate = None;
    for _ in 0..8 {
        let (next, _) = choose(&centre);
        if next == chosen {
            break;
        }
        chosen = next;
        let values: Vec<_> = frames
            .iter()
            .zip(&chosen)
            .filter_map(|(f, &k)| f[k])
            .collect();
        let e = robust_mean(&values, clip_sigma)?;
        centre = e.mean;
        estimate = Some(e);
    }
    Some((estimate?, chosen))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    #[test]
    fn the_mean_of_mirror_solutions_lies_on_one_cluster_not_between() {
        // A face-on marker: each frame's two solutions at ±5° about x, the
        // best one by noise, half the frames each way. The robust mean of the
        // best solutions (the baseline before session 14) lies between the
        // clusters, where no watched frame will ever be.
        let tilt = 5f64.to_radians();
        let cov = Matrix6::from_diagonal(&Vector6::new(1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6));
        let frames: Vec<Candidates> = (0..40)
            .map(|i| {
                let noise = 0.002 * ((i * 7 % 11) as f64 - 5.0) / 5.0;
                let plus = Vector6::new(tilt + noise, 0.0, 0.0, 0.0, 0.0, 0.0);
                let minus = Vector6::new(-tilt + noise, 0.0, 0.0, 0.0, 0.0, 0.0);
                let (best, other) = if i % 2 == 0 {
                    (plus, minus)
                } else {
                    (minus, plus)
                };
                [Some((best, cov)), Some((other, cov))]
            })
            .collect();
        let best: Vec<_> = frames.iter().filter_map(|f| f[0]).collect();
        let naive = robust_mean(&best, 4.0).unwrap();
        assert!(
            (naive.mean[0].abs() - tilt).abs() > 1f64.to_radians(),
            "{}",
            naive.mean[0]
        );
        let (mean, chosen) = consistent_mean(&frames, 4.0).unwrap();
        assert!(
            (mean.mean[0].abs() - tilt).abs() < 0.5f64.to_radians(),
            "{}",
            mean.mean[0]
        );
        let side = mean.mean[0].signum();
        for (f, &k) in frames.iter().zip(&chosen) {
            assert_eq!(
                f[k].unwrap().0[0].signum(),
                side,
                "every frame on the mean's side"
            );
        }
    }
}
