//! Pinhole camera with OpenCV's distortion model (k1, k2, p1, p2, k3) and
//! OpenCV's pixel convention: pixel (0, 0) is the *centre* of the top-left pixel.
//!
//! Points here are in the OpenCV camera frame (+X right, +Y down, +Z forward);
//! use [`CameraIntrinsics::project_unity`] for points in a Unity camera frame.

use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// OpenCV order (k1, k2, p1, p2, k3).
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl CameraIntrinsics {
    /// A distortion-free camera with the principal point at the image centre.
    pub fn ideal(width: u32, height: u32, focal_px: f64) -> Self {
        CameraIntrinsics {
            width,
            height,
            fx: focal_px,
            fy: focal_px,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            distortion: [0.0; 5],
        }
    }

    /// D435i-like colour intrinsics for the common modes (fx ≈ 607 / 910 / 1391).
    pub fn d435i_like(width: u32, height: u32) -> Self {
        let f = match (width, height) {
            (640, 480) => 607.0,
            (1280, 720) => 910.0,
            (1920, 1080) => 1391.0,
            _ => width as f64 * 0.711,
        };
        Self::ideal(width, height, f)
    }

    /// Checks that the numbers describe a usable camera; the message names the field.
    /// Physical ranges, so that nothing absurd but finite reaches the solvers:
    /// a side of 1 to 16384 px, focal lengths in (0, 1e6] px, the principal
    /// point within one image size of the image, distortion coefficients
    /// within ±1000.
    pub fn validate(&self) -> Result<(), String> {
        const MAX_SIDE: u32 = 16_384;
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "camera size {}x{} is empty",
                self.width, self.height
            ));
        }
        if self.width > MAX_SIDE || self.height > MAX_SIDE {
            return Err(format!(
                "camera size {}x{} is larger than {MAX_SIDE} px a side",
                self.width, self.height
            ));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0 && v <= 1e6) {
                return Err(format!(
                    "camera {name} = {v:?} must be a number in (0, 1e6] px"
                ));
            }
        }
        for (name, v, side) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            let side = f64::from(side);
            if !(v.is_finite() && (-side..=2.0 * side).contains(&v)) {
                return Err(format!(
                    "camera {name} = {v:?} must be within one image size of the image ({} to {} px)",
                    -side,
                    2.0 * side
                ));
            }
        }
        if self.distortion.iter().any(|v| !v.is_finite()) {
            return Err("camera distortion contains NaN or infinity".into());
        }
        if let Some(v) = self.distortion.iter().find(|v| v.abs() > 1e3) {
            return Err(format!(
                "camera distortion coefficient {v:?} is beyond ±1000"
            ));
        }
        Ok(())
    }

    pub fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|&v| v != 0.0)
    }

    /// Applies the distortion to normalised image coordinates (x/z, y/z).
    pub fn distort_normalized(&self, p: Vector2<f64>) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        Vector2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// The Jacobian of [`Self::distort_normalized`] at `p` (rows: distorted
    /// x, y; columns: ∂/∂x, ∂/∂y).
    pub fn distortion_jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2); d(r2)/dx = 2x.
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
        Matrix2::new(
            radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x,
        )
    }

    /// Inverts [`Self::distort_normalized`] by Gauss–Newton iteration; converges to
    /// machine precision for the distortions of real lenses within the image.
    pub fn undistort_normalized(&self, distorted: Vector2<f64>) -> Vector2<f64> {
        if !self.has_distortion() {
            return distorted;
        }
        let mut p = distorted;
        for _ in 0..50 {
            let e = self.distort_normalized(p) - distorted;
            if e.norm() < 1e-15 {
                break;
            }
            // Numerical Jacobian: cheap and exact enough at this scale.
            let h = 1e-7;
            let jx = (self.distort_normalized(p + Vector2::new(h, 0.0))
                - self.distort_normalized(p))
                / h;
            let jy = (self.distort_normalized(p + Vector2::new(0.0, h))
                - self.distort_normalized(p))
                / h;
            let j = nalgebra::Matrix2::from_columns(&[jx, jy]);
            match j.try_inverse() {
                Some(inv) => p -= inv * e,
                None => break,
            }
        }
        p
    }

    /// Projects a point in the OpenCV camera frame to pixels. `None` behind the camera.
    pub fn project_cv(&self, p_cv: &Vector3<f64>) -> Option<Vector2<f64>> {
        if !(p_cv.z > 1e-9) {
            return None;
        }
        let n = self.distort_normalized(Vector2::new(p_cv.x / p_cv.z, p_cv.y / p_cv.z));
        Some(Vector2::new(
            self.fx * n.x + self.cx,
            self.fy * n.y + self.cy,
        ))
    }

    /// Projects a point in the Unity camera frame (+Y up) to pixels.
    pub fn project_unity(&self, p_unity: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project_cv(&super::unity_to_cv_vector(p_unity))
    }

    /// Normalised, undistorted ray direction (z = 1) through a pixel, OpenCV frame.
    pub fn unproject_cv(&self, pixel: &Vector2<f64>) -> Vector3<f64> {
        let d = Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        let n = self.undistort_normalized(d);
        Vector3::new(n.x, n.y, 1.0)
    }

    /// The pixel an ideal (distortion-free) camera with the same fx, fy, cx, cy
    /// would see for this distorted pixel.
    pub fn undistort_pixel(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        let r = self.unproject_cv(pixel);
        Vector2::new(self.fx * r.x + self.cx, self.fy * r.y + self.cy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_roundtrip() {
        let mut cam = CameraIntrinsics::d435i_like(1280, 720);
        cam.distortion = [0.12, -0.25, 0.001, -0.0015, 0.1];
        for &(u, v) in &[
            (0.0, 0.0),
            (1279.0, 719.0),
            (640.2, 360.7),
            (100.0, 600.0),
            (1200.0, 30.0),
        ] {
            let px = Vector2::new(u, v);
            let ray = cam.unproject_cv(&px);
            let back = cam.project_cv(&(ray * 2.3)).unwrap();
            assert!((back - px).norm() < 1e-9, "{px:?} -> {back:?}");
        }
    }

    #[test]
    fn principal_point_and_unity_flip() {
        let cam = CameraIntrinsics::ideal(640, 480, 600.0);
        let c = cam.project_cv(&Vector3::new(0.0, 0.0, 1.0)).unwrap();
        assert_eq!(c, Vector2::new(319.5, 239.5));
        // A point above the optical axis in Unity (+Y up) lands above the centre (smaller row).
        let up = cam.project_unity(&Vector3::new(0.0, 0.1, 1.0)).unwrap();
        assert!(up.y < 239.5);
        assert!(cam.project_cv(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        assert!(CameraIntrinsics { fx: 0.0, ..cam }.validate().is_err());
    }
}
