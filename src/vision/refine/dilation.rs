//! How far the marker's white regions look grown into its black ones, from
//! the black border's two edges.
//!
//! The area method locates an edge without bias for a symmetric blur *of a
//! linear image*. A camera's output is not linear: a colour camera encodes
//! its grey levels with a gamma curve (sRGB-like), JPEG and sharpening add
//! their own, and the print's ink may spread. Each moves every edge of the
//! marker by the same distance δ towards its dark side (for an sRGB-like
//! curve and a blur σ of 0.8 px, δ ≈ 0.3 px): the outer black square then
//! looks smaller by 2δ, and a 15 cm marker at 2 m about 1 % further away.
//!
//! The border's inner edge, where a data cell next to it is white, moves by
//! the same δ the other way (its dark side is the border). The border's
//! width as measured is then a cell minus 2δ, where the cell itself is known
//! from the marker's size in the image: that gives δ, whatever the curve.

use super::{locate_edge, Lens, RefineScratch, V2};
use crate::camera::GrayImage;
use crate::geometry::homography_of_square;
use crate::vision::MarkerPattern;
use nalgebra::Vector3;

/// Fewest inner-edge profiles for an estimate (a marker with few white cells
/// along its border keeps its edges as measured).
const MIN_PROFILES: usize = 8;
/// Smallest cell (px) with the border's two edges far enough apart; smaller
/// markers are the model fit's (`vision::template`), which sees every cell.
const MIN_CELL_PX: f64 = 3.0;

/// δ (px, positive: white grown into black) of the marker whose outer edges
/// gave `corners_u` (undistorted), or `None` where it cannot be measured.
pub(super) fn border_dilation_px(
    scratch: &mut RefineScratch,
    image: &GrayImage,
    lens: &Lens,
    corners_u: &[V2; 4],
    pattern: &MarkerPattern,
) -> Option<f64> {
    let n = pattern.cells;
    if n < 4 {
        return None;
    }
    let nf = n as f64;
    let side = (0..4)
        .map(|k| (corners_u[(k + 1) % 4] - corners_u[k]).norm())
        .fold(f64::INFINITY, f64::min);
    let cell_px = side / nf;
    if !(cell_px >= MIN_CELL_PX) {
        return None;
    }
    let h = homography_of_square(corners_u, nf / 2.0)?;
    // Cells from the black square's top-left corner: a rightwards, b down.
    let to_image = |a: f64, b: f64| -> Option<V2> {
        let p = h * Vector3::new(a - nf / 2.0, nf / 2.0 - b, 1.0);
        (p.z.abs() > 1e-12).then(|| V2::new(p.x / p.z, p.y / p.z))
    };
    // The same window as the outer edges (`fit_side`), so that both edges
    // are measured alike.
    let half_width = (0.3 * cell_px).clamp(0.8, 3.0);
    let max_shift = half_width.min(0.35 * cell_px + 1.0).max(1.0);
    // Profiles across the middle 40 % of each white cell: its neighbours
    // along the border may be black, and their edges must stay out.
    let per_cell = ((0.4 * cell_px).round() as usize).clamp(1, 5);
    let deviations = &mut scratch.values;
    deviations.clear();
    for side in 0..4 {
        for j in 1..n - 1 {
            let (col, row) = match side {
                0 => (j, 1),
                1 => (n - 2, j),
                2 => (j, n - 2),
                _ => (1, j),
            };
            if !pattern.is_white(col, row) {
                continue;
            }
            for s in 0..per_cell {
                let t = j as f64 + 0.3 + 0.4 * (s as f64 + 0.5) / per_cell as f64;
                // A point of the inner edge, the edge's direction and the
                // bright side (into the data cell), in cells.
                let (a, b, along, inward) = match side {
                    0 => (t, 1.0, (1.0, 0.0), (0.0, 1.0)),
                    1 => (nf - 1.0, t, (0.0, 1.0), (-1.0, 0.0)),
                    2 => (t, nf - 1.0, (1.0, 0.0), (0.0, -1.0)),
                    _ => (1.0, t, (0.0, 1.0), (1.0, 0.0)),
                };
                let expected = to_image(a, b)?;
                let along_px = to_image(a + 0.1 * along.0, b + 0.1 * along.1)? - expected;
                let inward_px = to_image(a + 0.1 * inward.0, b + 0.1 * inward.1)? - expected;
                let mut normal = V2::new(along_px.y, -along_px.x);
                let len = normal.norm();
                if !(len > 1e-12) {
                    continue;
                }
                normal /= len;
                if normal.dot(&inward_px) < 0.0 {
                    normal = -normal;
                }
                let p_d = lens.distort(expected);
                let n_d =
                    lens.distort(expected + normal * 0.5) - lens.distort(expected - normal * 0.5);
                let n_len = n_d.norm();
                if !(n_len > 1e-9) {
                    continue;
                }
                let n_d = n_d / n_len;
                if let Some((s, _)) = locate_edge(image, p_d, n_d, half_width, max_shift) {
                    let measured = lens.undistort(p_d + n_d * s);
                    deviations.push((measured - expected).dot(&normal));
                }
            }
        }
    }
    if deviations.len() < MIN_PROFILES {
        return None;
    }
    // Against the square the (shrunken) outer edges give, whose cells are
    // 2δ/n narrower, the inner edge lies 2δ(1 − 1/n) outwards.
    let d = super::median(deviations);
    let delta = -d / (2.0 * (1.0 - 1.0 / nf));
    (delta.abs() <= 0.25 * cell_px).then_some(delta)
}

#[cfg(test)]
mod tests {
    use super::super::{refine_corners_edge_with, RefineScratch, V2};
    use crate::geometry::{CameraIntrinsics, Pose};
    use crate::synth::rig::look_at;
    use crate::synth::SceneMarker;
    use crate::vision::tests::{gamma_encoded, one_marker_scene};
    use crate::vision::{marker_pattern, Dictionary};
    use nalgebra::Vector3;

    /// Mean corner error along the outward diagonal (negative: the square
    /// looks smaller) and RMS, px, over four views of a 15 cm marker at 2 m
    /// (cells of 8.5 px), with and without the pattern (the correction).
    fn errors(gamma: f64, corrected: bool) -> (f64, f64) {
        let cam = CameraIntrinsics::ideal(320, 240, 910.0);
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 3).unwrap();
        let (mut out, mut sq, mut n) = (0.0, 0.0, 0);
        for (i, &(yaw, pitch)) in [(0.0f64, 0.0f64), (30.0, 10.0), (-20.0, 35.0), (45.0, -25.0)]
            .iter()
            .enumerate()
        {
            let centre = Vector3::new(0.01, 0.02, 2.0);
            let (y, p) = (yaw.to_radians(), pitch.to_radians());
            let facing = look_at(centre, centre + Vector3::new(y.sin(), p.sin(), y.cos()));
            let marker =
                SceneMarker::new(pattern.clone(), 0.15, Pose::new(facing.rotation, centre));
            let scene = one_marker_scene(&cam, marker, 0.8, 2.0, i as u64);
            let truth = scene.marker_corners_px(0).unwrap();
            let image = gamma_encoded(&scene.render(), gamma);
            let seed = truth.map(|c| c + V2::new(0.3, -0.4));
            let refined = refine_corners_edge_with(
                &mut RefineScratch::default(),
                &image,
                &seed,
                pattern.cells,
                corrected.then_some(&pattern),
                None,
            )
            .unwrap()
            .corners_px;
            let centre_px = truth.iter().sum::<V2>() / 4.0;
            for k in 0..4 {
                let e = refined[k] - truth[k];
                out += e.dot(&(truth[k] - centre_px).normalize());
                sq += e.norm_squared();
                n += 1;
            }
        }
        (out / n as f64, (sq / n as f64).sqrt())
    }

    #[test]
    fn a_gamma_encoded_image_shrinks_the_square_unless_corrected() {
        // Measured: uncorrected −0.46 px along the diagonal (each side 0.33 px
        // inwards), corrected −0.004 px; RMS 0.049 px, as the curve spreads
        // the dark levels' noise (linear: 0.031 px).
        let (shrunk, _) = errors(2.2, false);
        assert!(shrunk < -0.2, "uncorrected bias {shrunk:.3} px");
        let (out, rms) = errors(2.2, true);
        println!("γ 2.2: uncorrected {shrunk:+.3} px, corrected {out:+.3} px (RMS {rms:.3})");
        assert!(out.abs() < 0.03, "corrected bias {out:.3} px");
        assert!(rms < 0.07, "corrected RMS {rms:.3} px");
    }

    #[test]
    fn a_linear_image_keeps_its_corners_with_the_correction() {
        let (plain, plain_rms) = errors(1.0, false);
        let (out, rms) = errors(1.0, true);
        println!(
            "linear: {plain:+.4} px (RMS {plain_rms:.4}), corrected {out:+.4} px (RMS {rms:.4})"
        );
        assert!(
            plain.abs() < 0.02 && out.abs() < 0.02,
            "{plain:.3} / {out:.3} px"
        );
        // The estimate of δ adds a little noise, no more.
        assert!(
            rms < plain_rms + 0.01,
            "RMS {rms:.4} against {plain_rms:.4} px"
        );
    }
}
