//! The estimator: a latency search on rotation speeds (which do not depend on
//! the two unknown poses), a closed-form start of `camera_from_rig` (Z) and
//! `center_eye_from_head_marker` (X) from `A_i = Z·B_i·X`, then a joint
//! Levenberg–Marquardt refinement of Z, X and the latency on the head
//! marker's corner reprojection error over all views.

use super::model::{HeadMarkerView, HeadOffsetOptions};
use super::track::{project_to_rotation, HeadTrack};
use crate::geometry::{square_corners, Pose};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};

/// Z (6), X (6), latency (1, in milliseconds so that its scale is near the others').
pub const PARAMETERS: usize = 13;

/// The unknowns of the model `camera_from_head_marker_i = Z · rig_from_center_eye(t_i − τ) · X`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unknowns {
    pub camera_from_rig: Pose,
    pub center_eye_from_head_marker: Pose,
    pub latency_us: f64,
}

impl Unknowns {
    /// Left increments of both rotations (in the frame each pose maps into),
    /// translation steps, and the latency step in ms.
    fn step(&self, d: &DVector<f64>) -> Unknowns {
        let left = |p: &Pose, o: usize| {
            Pose::new(
                UnitQuaternion::from_scaled_axis(Vector3::new(d[o], d[o + 1], d[o + 2]))
                    * p.rotation,
                p.translation + Vector3::new(d[o + 3], d[o + 4], d[o + 5]),
            )
        };
        Unknowns {
            camera_from_rig: left(&self.camera_from_rig, 0),
            center_eye_from_head_marker: left(&self.center_eye_from_head_marker, 6),
            latency_us: self.latency_us + d[12] * 1000.0,
        }
    }
}

/// What the solver needs besides the views.
pub struct Problem<'a> {
    pub views: &'a [HeadMarkerView],
    pub track: &'a HeadTrack<'a>,
    pub options: &'a HeadOffsetOptions,
}

impl Problem<'_> {
    /// The VR head pose when view `i` was captured under latency `latency_us`.
    pub fn head_at(&self, i: usize, latency_us: f64) -> Option<Pose> {
        self.track
            .at(self.views[i].timestamp_us as f64 - latency_us)
    }

    /// The 8 corner residuals (px) of view `i`; `None` without a VR pose or behind the camera.
    pub fn residuals(&self, u: &Unknowns, i: usize) -> Option<[f64; 8]> {
        let head = self.head_at(i, u.latency_us)?;
        let camera_from_marker = u.camera_from_rig * head * u.center_eye_from_head_marker;
        // The corners lie at z = 0: the same points in the OpenCV and the Unity marker frame.
        let object = square_corners(self.options.marker_size_m);
        let mut r = [0.0; 8];
        for k in 0..4 {
            let p = camera_from_marker.transform_point(&object[k]);
            let px = self.options.intrinsics.project_unity(&p)?;
            let e = px - self.views[i].corners_px[k];
            r[2 * k] = e.x;
            r[2 * k + 1] = e.y;
        }
        Some(r)
    }

    /// Metres per pixel on the marker's plane in view `i` (for residuals in mm).
    pub fn metres_per_px(&self, u: &Unknowns, i: usize) -> Option<f64> {
        let head = self.head_at(i, u.latency_us)?;
        let depth = (u.camera_from_rig * head * u.center_eye_from_head_marker)
            .translation
            .z;
        let k = &self.options.intrinsics;
        Some(depth * 2.0 / (k.fx + k.fy))
    }

    fn cost(&self, u: &Unknowns, used: &[usize]) -> Option<f64> {
        let mut sum = 0.0;
        for &i in used {
            sum += self.residuals(u, i)?.iter().map(|e| e * e).sum::<f64>();
        }
        Some(sum)
    }

    /// Residuals and their Jacobian over `used` by central differences (the
    /// latency enters through the interpolated VR track, piecewise linear).
    fn linearise(&self, u: &Unknowns, used: &[usize]) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let m = 8 * used.len();
        let mut j = DMatrix::zeros(m, PARAMETERS);
        let mut r = DVector::zeros(m);
        for (row, &i) in used.iter().enumerate() {
            let e = self.residuals(u, i)?;
            r.rows_mut(8 * row, 8).copy_from_slice(&e);
        }
        for p in 0..PARAMETERS {
            // 1 µrad / 1 µm for the poses; 0.2 ms for the latency.
            let h = if p == 12 { 0.2 } else { 1e-6 };
            let mut d = DVector::zeros(PARAMETERS);
            d[p] = h;
            let plus = u.step(&d);
            d[p] = -h;
            let minus = u.step(&d);
            for (row, &i) in used.iter().enumerate() {
                // At the VR track's ends only one side exists: a one-sided difference.
                let centre = &r.as_slice()[8 * row..8 * row + 8];
                let (a, b, span) = match (self.residuals(&plus, i), self.residuals(&minus, i)) {
                    (Some(a), Some(b)) => (a, b, 2.0 * h),
                    (Some(a), None) => (a, centre.try_into().ok()?, h),
                    (None, Some(b)) => (centre.try_into().ok()?, b, h),
                    (None, None) => return None,
                };
                for k in 0..8 {
                    j[(8 * row + k, p)] = (a[k] - b[k]) / span;
                }
            }
        }
        Some((j, r))
    }

    /// Levenberg–Marquardt from `start` over the views `used`. Returns the
    /// refined unknowns and `JᵀJ` at them, or `None` when the start does not
    /// project every view.
    pub fn refine(&self, start: Unknowns, used: &[usize]) -> Option<(Unknowns, DMatrix<f64>)> {
        let mut u = start;
        let mut cost = self.cost(&u, used)?;
        let mut damping = 1e-4;
        for _ in 0..100 {
            let (j, r) = self.linearise(&u, used)?;
            let jtj = j.transpose() * &j;
            let g = j.transpose() * &r;
            let mut improved = false;
            while damping < 1e12 {
                let mut a = jtj.clone();
                for k in 0..PARAMETERS {
                    a[(k, k)] += damping * jtj[(k, k)].max(1e-12);
                }
                let Some(ch) = a.cholesky() else {
                    damping *= 10.0;
                    continue;
                };
                let step = ch.solve(&-&g);
                let next = u.step(&step);
                match self.cost(&next, used) {
                    Some(c) if c < cost => {
                        let relative = (cost - c) / cost.max(1e-300);
                        u = next;
                        cost = c;
                        damping = (damping * 0.1).max(1e-9);
                        improved = relative > 1e-12;
                        break;
                    }
                    _ => damping *= 10.0,
                }
            }
            if !improved {
                break;
            }
        }
        let (j, _) = self.linearise(&u, used)?;
        Some((u, j.transpose() * j))
    }

    /// The camera latency that best matches the marker's rotation speed to the
    /// head's: the angle between two views is the same in both (A_i⁻¹A_j =
    /// X⁻¹ B_i⁻¹B_j X), whatever Z and X are. A grid over the options' range,
    /// then a parabola through the best point and its neighbours.
    pub fn search_latency(&self) -> f64 {
        const STEP_US: f64 = 2_000.0;
        const LAG: usize = 3;
        const CAP: f64 = 0.035; // 2° in radians: a flipped pose does not dominate
        let candidates = |v: &HeadMarkerView| {
            let mut c = vec![v.camera_from_head_marker.rotation];
            c.extend(v.alternative.map(|a| a.rotation));
            c
        };
        let n = self.views.len();
        let marker_angles: Vec<Vec<f64>> = (0..n.saturating_sub(LAG))
            .map(|i| {
                let (a, b) = (candidates(&self.views[i]), candidates(&self.views[i + LAG]));
                let mut out = Vec::new();
                for qa in &a {
                    for qb in &b {
                        out.push(qa.angle_to(qb));
                    }
                }
                out
            })
            .collect();
        let opts = self.options;
        let lo = opts.latency_min_us as f64;
        let hi = opts.latency_max_us.max(opts.latency_min_us) as f64;
        let steps = ((hi - lo) / STEP_US).ceil() as usize;
        let score = |tau: f64| -> f64 {
            let (mut sum, mut count) = (0.0, 0usize);
            for (i, angles) in marker_angles.iter().enumerate() {
                let (Some(a), Some(b)) = (self.head_at(i, tau), self.head_at(i + LAG, tau)) else {
                    continue;
                };
                let head = a.rotation.angle_to(&b.rotation);
                let e = angles
                    .iter()
                    .map(|m| (m - head).abs())
                    .fold(f64::INFINITY, f64::min)
                    .min(CAP);
                sum += e * e;
                count += 1;
            }
            // Too few pairs in reach of the VR poses: not a candidate.
            if count * 2 < marker_angles.len() || count == 0 {
                f64::INFINITY
            } else {
                sum / count as f64
            }
        };
        let scores: Vec<f64> = (0..=steps)
            .map(|k| score((lo + k as f64 * STEP_US).min(hi)))
            .collect();
        let best = (0..scores.len())
            .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
            .unwrap_or(0);
        let at = (lo + best as f64 * STEP_US).min(hi);
        if best == 0 || best + 1 >= scores.len() {
            return at;
        }
        let (a, b, c) = (scores[best - 1], scores[best], scores[best + 1]);
        let curvature = a - 2.0 * b + c;
        if curvature.is_finite() && curvature > 0.0 {
            at + 0.5 * STEP_US * (a - c) / curvature
        } else {
            at
        }
    }

    /// The closed-form start at latency `latency_us`, from the views `used`
    /// with the planar solution `choice[i]` (0 best, 1 alternative).
    pub fn closed_form(&self, latency_us: f64, used: &[usize], choice: &[u8]) -> Option<Unknowns> {
        let pairs: Vec<(UnitQuaternion<f64>, Pose)> = used
            .iter()
            .filter_map(|&i| {
                let v = &self.views[i];
                let a = if choice[i] == 1 {
                    v.alternative?
                } else {
                    v.camera_from_head_marker
                };
                Some((a.rotation, self.head_at(i, latency_us)?))
            })
            .collect();
        if pairs.len() < 3 {
            return None;
        }
        // Rotation of Z: the relative rotations' axes, α = R_Z β (Kabsch).
        let mut m = Matrix3::zeros();
        for lag in [2usize, 4, 8, 16, 32] {
            for k in 0..pairs.len().saturating_sub(lag) {
                let (ai, bi) = (&pairs[k].0, &pairs[k].1.rotation);
                let (aj, bj) = (&pairs[k + lag].0, &pairs[k + lag].1.rotation);
                let beta = (bi * bj.inverse()).scaled_axis();
                if beta.norm() < 2f64.to_radians() {
                    continue;
                }
                let alpha = (ai * aj.inverse()).scaled_axis();
                m += alpha * beta.transpose();
            }
        }
        let r_z = project_to_rotation(&m)?;
        // Rotation of X: the chordal mean of (R_Z R_B)⁻¹ R_A.
        let sum: Matrix3<f64> = pairs
            .iter()
            .map(|(a, b)| {
                *((r_z * b.rotation).inverse() * a)
                    .to_rotation_matrix()
                    .matrix()
            })
            .sum();
        let r_x = project_to_rotation(&sum)?;
        // Translations: t_A = R_Z R_B t_X + R_Z t_B + t_Z, linear in (t_X, t_Z).
        let mut ata = Matrix6::<f64>::zeros();
        let mut atb = Vector6::<f64>::zeros();
        for &i in used {
            let v = &self.views[i];
            let a = if choice[i] == 1 {
                match v.alternative {
                    Some(a) => a,
                    None => continue,
                }
            } else {
                v.camera_from_head_marker
            };
            let Some(b) = self.head_at(i, latency_us) else {
                continue;
            };
            let rzrb = (r_z * b.rotation).to_rotation_matrix().into_inner();
            let rhs = a.translation - r_z * b.translation;
            let mut row = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            row.fixed_view_mut::<3, 3>(0, 0).copy_from(&rzrb);
            row.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            ata += row.transpose() * row;
            atb += row.transpose() * rhs;
        }
        let x = ata.cholesky()?.solve(&atb);
        Some(Unknowns {
            camera_from_rig: Pose::new(r_z, Vector3::new(x[3], x[4], x[5])),
            center_eye_from_head_marker: Pose::new(r_x, Vector3::new(x[0], x[1], x[2])),
            latency_us,
        })
    }

    /// Angle (rad) between view `i`'s planar solution `c` and the model's prediction.
    pub fn rotation_residual(&self, u: &Unknowns, i: usize, c: u8) -> Option<f64> {
        let v = &self.views[i];
        let a = if c == 1 {
            v.alternative?
        } else {
            v.camera_from_head_marker
        };
        let head = self.head_at(i, u.latency_us)?;
        let predicted = u.camera_from_rig * head * u.center_eye_from_head_marker;
        Some(predicted.rotation.angle_to(&a.rotation))
    }
}

/// Median of a non-empty slice (sorted in place).
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return 0.0;
    }
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}
