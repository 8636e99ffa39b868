//! The choice between a marker's two planar (IPPE) solutions (issue 13).
//!
//! A small or distant marker seen nearly face-on has two poses that explain
//! its corners about equally well: mirror images of its tilt about the line
//! of sight. For the head marker, whose tilt about the vertical *is* the yaw
//! the calibration measures, the wrong one costs degrees. The corners alone
//! cannot decide (their reprojection errors differ by noise), nor can the
//! marker's "up" (a mirror about a vertical plane keeps it). What decides is
//! consistency: every sample's correction `C_i = real_i · virtual_i⁻¹` is the
//! same rotation when the right solution is taken (DESIGN §5), and the camera
//! on its tripod sees the table marker the same way in every sample. The
//! consensus is the centre that the samples' hypotheses agree with at the
//! least summed corner evidence against them (see [`choose`]); a still head,
//! whose two clusters are both consistent, leaves a flip that the evidence
//! may not settle: its variance goes into the yaw's standard error
//! ([`FlipAmbiguity`]).

use super::uncertainty::{CornerNoise, SYSTEMATIC_VARIANCE_FRACTION};
use super::{CalibrationConfig, CalibrationError, Sample};
use crate::geometry::{mean_markley, reserve_total, Pose};
use nalgebra::UnitQuaternion;

/// An alternative whose corners reproject worse than the kept solution by
/// more than this χ² (with the pooled corner noise) is no candidate: at 4σ
/// the corners have decided.
pub(crate) const MAX_ALTERNATIVE_DELTA_CHI2: f64 = 16.0;
/// A hypothesis this near a centre (rad) agrees with it: wider than the
/// per-frame noise of the 8 cm head marker's yaw at 480p (about 4°, see
/// docs/accuracy.md), narrower than most flips (twice the marker's tilt
/// from the line of sight). A flip smaller than this costs little either way.
const CONSENSUS_RADIUS_RAD: f64 = 0.1;
/// What a sample with neither hypothesis near a centre costs it: as much as
/// the least plausible alternative admitted.
const OUTLIER_COST: f64 = MAX_ALTERNATIVE_DELTA_CHI2;
/// At most this many samples serve as candidate centres (evenly spread):
/// bounds the search at O(64·n) for long sessions.
const MAX_CENTRE_CANDIDATES: usize = 64;

/// Buffers of the choice (no allocation once reserved).
#[derive(Debug, Clone, Default)]
pub(crate) struct AmbiguityScratch {
    /// Per sample: the two hypotheses' rotations to compare with the consensus.
    candidates: Vec<[Option<UnitQuaternion<f64>>; 2]>,
    /// Per sample and hypothesis: χ² of the corners relative to the kept solution.
    reprojection: Vec<[f64; 2]>,
    chosen: Vec<UnitQuaternion<f64>>,
    /// Per sample: the hypothesis kept.
    kept: Vec<usize>,
    /// The head marker's session-level flip left open (see [`FlipAmbiguity`]).
    pub(crate) head_flip: Option<FlipAmbiguity>,
}

/// When every sample's other solution is also consistent with the others
/// (a still head: the two clusters cannot be told apart by consistency),
/// the corners' summed evidence decides, and it may be weak: the session
/// may have the wrong cluster. Carried into the yaw's uncertainty as the
/// variance of that two-point mixture, `p(1 − p)·Δψ²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FlipAmbiguity {
    /// Probability that the other cluster is the right one.
    pub probability: f64,
    /// Yaw of the other cluster's correction relative to the kept one (rad).
    pub yaw_offset_rad: f64,
}

impl FlipAmbiguity {
    pub(crate) fn variance(&self) -> f64 {
        self.probability * (1.0 - self.probability) * self.yaw_offset_rad.powi(2)
    }
}

impl AmbiguityScratch {
    pub(crate) fn reserve(&mut self, n: usize) {
        reserve_total(&mut self.candidates, n);
        reserve_total(&mut self.reprojection, n);
        reserve_total(&mut self.chosen, n);
        reserve_total(&mut self.kept, n);
    }

    fn clear(&mut self) {
        self.candidates.clear();
        self.reprojection.clear();
        self.chosen.clear();
        self.kept.clear();
    }
}

/// Picks, in each sample, the planar solution of each marker that agrees with
/// everything else (see the module documentation), and returns the samples
/// with the alternatives consumed.
pub fn resolve_ambiguities(
    config: &CalibrationConfig,
    samples: &[Sample],
) -> Result<Vec<Sample>, CalibrationError> {
    let mut out = samples.to_vec();
    resolve_in_place(config, &mut out, &mut AmbiguityScratch::default())?;
    Ok(out)
}

/// Δχ² of an alternative's corners against the kept solution's: 4 corners,
/// RMS errors `[kept, alternative]` (px), corner noise σ (px). 0 when the
/// errors are unknown (a pose fed from outside: only consistency decides).
pub(crate) fn delta_chi2(errors: [f64; 2], sigma_px: Option<f64>) -> f64 {
    match sigma_px {
        Some(s) if errors[1].is_finite() && errors[0] > 0.0 => {
            (4.0 * (errors[1].powi(2) - errors[0].powi(2)) / (s * s)).max(0.0)
        }
        _ => 0.0,
    }
}

/// [`resolve_ambiguities`] in place.
pub(crate) fn resolve_in_place(
    config: &CalibrationConfig,
    samples: &mut [Sample],
    scratch: &mut AmbiguityScratch,
) -> Result<(), CalibrationError> {
    scratch.head_flip = None;
    let noise = CornerNoise::pooled(samples.iter());
    resolve_table(samples, noise.as_ref(), scratch)?;
    resolve_head(config, samples, noise.as_ref(), scratch)
}

/// The table marker: compared in the camera frame, where it does not move.
fn resolve_table(
    samples: &mut [Sample],
    noise: Option<&CornerNoise>,
    scratch: &mut AmbiguityScratch,
) -> Result<(), CalibrationError> {
    if samples
        .iter()
        .all(|s| s.camera_from_table_marker_alt.is_none())
    {
        return Ok(());
    }
    scratch.clear();
    let sigma = noise.map(|n| n.table_sigma_px);
    for s in samples.iter() {
        let dchi2 = delta_chi2(s.detection.table_reprojection_px, sigma);
        let alt = s
            .camera_from_table_marker_alt
            .filter(|_| dchi2 <= MAX_ALTERNATIVE_DELTA_CHI2);
        scratch.candidates.push([
            Some(s.camera_from_table_marker.rotation),
            alt.map(|p| p.rotation),
        ]);
        scratch.reprojection.push([0.0, dchi2]);
    }
    let choice = |h: usize, s: &mut Sample| {
        if h == 1 {
            if let Some(alt) = s.camera_from_table_marker_alt {
                s.camera_from_table_marker = alt;
                s.table_noise = s.table_noise_alt;
                s.detection.table_reprojection_px.swap(0, 1);
            }
        }
        s.camera_from_table_marker_alt = None;
        s.table_noise_alt = None;
    };
    choose(samples, scratch, choice)
}

/// The head marker: compared through the correction it implies, with the
/// virtual head marker of the last sample's rig (as `world-yaw` does).
fn resolve_head(
    config: &CalibrationConfig,
    samples: &mut [Sample],
    noise: Option<&CornerNoise>,
    scratch: &mut AmbiguityScratch,
) -> Result<(), CalibrationError> {
    let Some(last) = samples.last() else {
        return Ok(());
    };
    if samples
        .iter()
        .all(|s| s.camera_from_head_marker_alt.is_none())
    {
        return Ok(());
    }
    let world_from_rig_ref: Pose = last.world_from_rig;
    scratch.clear();
    let sigma = noise.map(|n| n.head_sigma_px);
    for s in samples.iter() {
        let virt = s.world_from_virtual_head_marker(config, &world_from_rig_ref);
        let correction = |sample: &Sample| {
            sample.world_from_real_head_marker(config).rotation * virt.rotation.inverse()
        };
        let dchi2 = delta_chi2(s.detection.head_reprojection_px, sigma);
        let alternative = s
            .camera_from_head_marker_alt
            .filter(|_| dchi2 <= MAX_ALTERNATIVE_DELTA_CHI2)
            .map(|alt| Sample {
                camera_from_head_marker: alt,
                head_noise: s.head_noise_alt,
                ..*s
            });
        scratch
            .candidates
            .push([Some(correction(s)), alternative.as_ref().map(correction)]);
        scratch.reprojection.push([0.0, dchi2]);
    }
    let choice = |h: usize, s: &mut Sample| {
        if h == 1 {
            if let Some(alt) = s.camera_from_head_marker_alt {
                s.camera_from_head_marker = alt;
                s.head_noise = s.head_noise_alt;
                s.detection.head_reprojection_px.swap(0, 1);
            }
        }
        s.camera_from_head_marker_alt = None;
        s.head_noise_alt = None;
    };
    choose(samples, scratch, choice)?;
    // Evidence shared by a still view counts once: n_eff / n of it is new.
    let n = samples.len() as f64;
    let f2 = SYSTEMATIC_VARIANCE_FRACTION;
    let own = 1.0 / (n * f2 + (1.0 - f2));
    scratch.head_flip = open_flip(scratch, own)?;
    Ok(())
}

/// The consensus of the candidates, then each sample's hypothesis;
/// `apply(h, sample)` keeps hypothesis h.
///
/// A centre's cost is the evidence against it summed over the samples: each
/// sample pays the corners' Δχ² of its best hypothesis within
/// [`CONSENSUS_RADIUS_RAD`] of the centre, or [`OUTLIER_COST`] when neither
/// is that near. A still head gives two clusters that consistency alone
/// cannot rank (both are consistent); the corners' evidence, weak per frame
/// but summed over all frames, ranks them. The centre is then the mean of
/// the chosen hypotheses, and the choice is made again against it.
fn choose(
    samples: &mut [Sample],
    scratch: &mut AmbiguityScratch,
    mut apply: impl FnMut(usize, &mut Sample),
) -> Result<(), CalibrationError> {
    let n = samples.len();
    // The hypothesis sample i takes against a centre, and what it pays.
    let pick = |scratch: &AmbiguityScratch, i: usize, centre: &UnitQuaternion<f64>| {
        let c = &scratch.candidates[i];
        let mut best: Option<(usize, f64)> = None;
        for (h, q) in c.iter().enumerate() {
            let Some(q) = q else { continue };
            if q.angle_to(centre) <= CONSENSUS_RADIUS_RAD {
                let cost = scratch.reprojection[i][h];
                if best.is_none_or(|(_, b)| cost < b) {
                    best = Some((h, cost));
                }
            }
        }
        best.unwrap_or_else(|| {
            // Neither near: the nearer one, as an outlier (the robust mean
            // of the calibration then rejects it).
            let far = |h: usize| c[h].map_or(f64::INFINITY, |q| q.angle_to(centre));
            (usize::from(far(1) < far(0)), OUTLIER_COST)
        })
    };
    let step = n.div_ceil(MAX_CENTRE_CANDIDATES).max(1);
    let mut best: Option<(f64, UnitQuaternion<f64>)> = None;
    for i in (0..n).step_by(step) {
        for centre in scratch.candidates[i].iter().flatten() {
            let cost: f64 = (0..n).map(|j| pick(scratch, j, centre).1).sum();
            if best.is_none_or(|(b, _)| cost < b) {
                best = Some((cost, *centre));
            }
        }
    }
    let Some((_, mut centre)) = best else {
        return Ok(());
    };
    for _ in 0..2 {
        scratch.chosen.clear();
        for i in 0..n {
            let (h, cost) = pick(scratch, i, &centre);
            if cost < OUTLIER_COST {
                if let Some(q) = scratch.candidates[i][h] {
                    scratch.chosen.push(q);
                }
            }
        }
        if scratch.chosen.is_empty() {
            break;
        }
        centre = mean_markley(&scratch.chosen, None)?;
    }
    for (i, s) in samples.iter_mut().enumerate() {
        let (h, _) = pick(scratch, i, &centre);
        scratch.kept.push(h);
        apply(h, s);
    }
    Ok(())
}

/// The flip left open after [`choose`] (see [`FlipAmbiguity`]), given the
/// fraction of each sample's corner evidence that is its own (the rest it
/// shares with the other samples of an unchanged view).
fn open_flip(
    scratch: &mut AmbiguityScratch,
    own_evidence_fraction: f64,
) -> Result<Option<FlipAmbiguity>, CalibrationError> {
    let n = scratch.kept.len();
    scratch.chosen.clear();
    let mut evidence = 0.0;
    for i in 0..n {
        let h = scratch.kept[i];
        let Some(other) = scratch.candidates[i][1 - h] else {
            return Ok(None);
        };
        scratch.chosen.push(other);
        evidence += scratch.reprojection[i][1 - h] - scratch.reprojection[i][h];
    }
    if n == 0 {
        return Ok(None);
    }
    let other_centre = mean_markley(&scratch.chosen, None)?;
    // The other cluster is a rival when most of it agrees with itself (the
    // noise of a 480p head marker puts a few of its members outside).
    let agreeing = scratch
        .chosen
        .iter()
        .filter(|q| q.angle_to(&other_centre) <= CONSENSUS_RADIUS_RAD)
        .count();
    if 5 * agreeing < 4 * n {
        return Ok(None);
    }
    scratch.chosen.clear();
    for i in 0..n {
        if let Some(q) = scratch.candidates[i][scratch.kept[i]] {
            scratch.chosen.push(q);
        }
    }
    let kept_centre = mean_markley(&scratch.chosen, None)?;
    let offset = crate::geometry::yaw_of(&(other_centre * kept_centre.inverse()))?;
    // Likelihood ratio of the two clusters from the evidence that is
    // independent across samples.
    let e = (evidence * own_evidence_fraction).max(0.0);
    let probability = 1.0 / (1.0 + (0.5 * e).min(700.0).exp());
    Ok(Some(FlipAmbiguity {
        probability,
        yaw_offset_rad: offset,
    }))
}
