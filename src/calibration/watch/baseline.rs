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
use nalgebra::Vector6;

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
        let first = samples[0].camera_from_table_marker;
        let table_sigma = noise.table_sigma_px;
        let table_value = |pose: &Pose, n: &MarkerPoseNoise| {
            (
                perturbation(pose, &first),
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
        let camera_from_table_ref = apply(&table.mean, &first);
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

/// The robust mean of [`robust_mean`] over frames that each offer up to two
/// hypotheses, each frame taking the one nearer the mean (Mahalanobis), as the
/// watched frames do: from the best solutions' mean, until the choices settle.
/// Also returns each frame's choice (0 the best, 1 the other).
fn consistent_mean(frames: &[Candidates], clip_sigma: f64) -> Option<(RobustMean, Vec<usize>)> {
    let best: Vec<_> = frames.iter().filter_map(|f| f[0]).collect();
    let mut estimate = robust_mean(&best, clip_sigma)?;
    let mut chosen: Vec<usize> = vec![0; frames.len()];
    for _ in 0..8 {
        let mean = estimate.mean;
        let m2 = |c: &(Vector6<f64>, PoseCovariance)| {
            let d = c.0 - mean;
            c.1.cholesky()
                .map_or(f64::INFINITY, |ch| d.dot(&ch.solve(&d)))
        };
        let next: Vec<usize> = frames
            .iter()
            .map(|f| match f {
                [Some(b), Some(a)] if m2(a) < m2(b) => 1,
                _ => 0,
            })
            .collect();
        if next == chosen {
            break;
        }
        chosen = next;
        let values: Vec<_> = frames
            .iter()
            .zip(&chosen)
            .filter_map(|(f, &k)| f[k])
            .collect();
        estimate = robust_mean(&values, clip_sigma)?;
    }
    Some((estimate, chosen))
}
