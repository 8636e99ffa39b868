//! Camera intrinsics from a file, for cameras that do not report their own
//! (UVC webcams, video files):
//!
//! - our `camera` JSON: a [`CameraIntrinsics`] object (`width`, `height`,
//!   `fx`, `fy`, `cx`, `cy`, `distortion`), or a file with such an object
//!   under `"camera"` (a recorded session's `session.json`);
//! - OpenCV camera files (YAML, XML or JSON through `cv::FileStorage`) as
//!   written by OpenCV's calibration sample: `image_width`, `image_height`,
//!   `camera_matrix` (3×3) and `distortion_coefficients` (k1, k2, p1, p2[, k3…]).

use crate::geometry::CameraIntrinsics;
use opencv::core::{FileNode, FileNodeTraitConst, FileStorage, FileStorageTraitConst, Mat};
use opencv::prelude::*;
use std::path::Path;

/// The largest intrinsics file read (an OpenCV calibration file is a few KiB).
pub const MAX_INTRINSICS_FILE_BYTES: u64 = 1 << 20;

/// Reads intrinsics from `path`; the error names the file and what is wrong.
pub fn load_intrinsics(path: &Path) -> Result<CameraIntrinsics, String> {
    let shown = path.display();
    // Bounded and regular: OpenCV's FileStorage below would read a FIFO or
    // /dev/zero without end. A byte-order mark is skipped for the JSON parse.
    let bytes = crate::calibration::read_limited(path, MAX_INTRINSICS_FILE_BYTES)?;
    let text = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(&bytes);
    let intrinsics = match serde_json::from_slice::<serde_json::Value>(text) {
        Ok(value) if value.get("fx").is_some() || value.get("camera").is_some() => {
            let camera = value.get("camera").cloned().unwrap_or(value);
            serde_json::from_value::<CameraIntrinsics>(camera)
                .map_err(|e| format!("{shown}: not a vrparity camera object: {e}"))?
        }
        // Anything else (YAML, XML, OpenCV's JSON) goes to FileStorage.
        _ => check_yaml_layout(text)
            .and_then(|()| load_opencv(path))
            .map_err(|e| format!("{shown}: {e}"))?,
    };
    intrinsics.validate().map_err(|e| format!("{shown}: {e}"))?;
    Ok(intrinsics)
}

/// Refuses YAML that OpenCV 5.1's parser would loop on forever, before
/// FileStorage sees it (fuzz/known-crashes/camera_json-yaml-parser-loop).
///
/// `YAMLParser::parse` (persistence_yml.cpp) skips 3 characters after a
/// top-level collection that ends before the end of the file, assuming a
/// `---` or `...` marker; if the next thing is a `-` not starting `---`, its
/// loop neither advances nor breaks. Such a collection ends at a line less
/// indented than its first key (`   rows: 3` then ` ncv-matrix`) or at a
/// `...` line. A camera file as OpenCV writes it is one document, a map whose
/// keys start in column 0: with only that layout the map runs to the end of
/// the file and the loop is never reached. XML and JSON (by OpenCV's own
/// detection, on the first bytes) are other parsers and pass unchecked.
fn check_yaml_layout(text: &[u8]) -> Result<(), String> {
    if text.starts_with(b"{") || text.starts_with(b"<?xml") {
        return Ok(());
    }
    // fgets joins the lines around a NUL byte: the columns OpenCV sees
    // would no longer be the ones checked below.
    if let Some(at) = text.iter().position(|&b| b == 0) {
        return Err(format!(
            "OpenCV YAML camera file: a NUL byte at offset {at}"
        ));
    }
    let mut in_body = false;
    let mut marker_seen = false;
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        let trimmed = line.trim_ascii();
        let first = line.first().copied();
        let ok = if trimmed.is_empty() || trimmed.starts_with(b"#") {
            true
        } else if first.is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_') {
            in_body = true;
            true
        } else if in_body {
            first == Some(b' ')
        } else if first == Some(b'%') {
            !marker_seen
        } else if trimmed == b"---" {
            !std::mem::replace(&mut marker_seen, true)
        } else {
            false
        };
        if !ok {
            let shown: String = String::from_utf8_lossy(line).chars().take(40).collect();
            return Err(format!(
                "OpenCV YAML camera file, line {}: {shown:?} is out of place: a camera file \
                 is one YAML document (an optional %YAML line and ---) whose top-level keys \
                 start in column 0 and whose other lines are indented with spaces",
                i + 1
            ));
        }
    }
    Ok(())
}

fn load_opencv(path: &Path) -> Result<CameraIntrinsics, String> {
    let cv = |what: &str, e: opencv::Error| format!("OpenCV FileStorage {what}: {e}");
    let storage =
        FileStorage::new(path, opencv::core::FileStorage_READ, "").map_err(|e| cv("open", e))?;
    if !storage.is_opened().map_err(|e| cv("open", e))? {
        return Err("not a JSON, YAML or XML camera file".into());
    }
    let node = |name: &str| -> Result<Option<FileNode>, String> {
        let n = storage.get(name).map_err(|e| cv(name, e))?;
        Ok(if n.is_none().map_err(|e| cv(name, e))? {
            None
        } else {
            Some(n)
        })
    };
    let size = |name: &str| -> Result<u32, String> {
        let n = node(name)?.ok_or_else(|| format!("no {name}"))?;
        let v = n.to_i32().map_err(|e| cv(name, e))?;
        u32::try_from(v).map_err(|_| format!("{name} = {v} is negative"))
    };
    // A matrix node declares its rows and cols; OpenCV allocates what they
    // say before reading the data (a mangled `rows:` asked for 48 GiB:
    // fuzz/known-crashes). A camera file's matrices are at most 3x3 and 1x14.
    let small = |name: &str| -> Result<(), String> {
        let Some(n) = node(name)? else {
            return Ok(());
        };
        for dim in ["rows", "cols"] {
            let d = n.get(dim).map_err(|e| cv(name, e))?;
            if !d.is_none().map_err(|e| cv(name, e))? {
                let v = d.to_i32().map_err(|e| cv(name, e))?;
                if !(0..=16).contains(&v) {
                    return Err(format!(
                        "{name}: {dim} = {v}; a camera file's matrices are at most 16 wide"
                    ));
                }
            }
        }
        Ok(())
    };
    small("camera_matrix")?;
    small("distortion_coefficients")?;
    let width = size("image_width")?;
    let height = size("image_height")?;
    let k = matrix_values(
        &node("camera_matrix")?
            .ok_or("no camera_matrix")?
            .mat()
            .map_err(|e| cv("camera_matrix", e))?,
    )
    .map_err(|e| format!("camera_matrix: {e}"))?;
    if k.len() != 9 {
        return Err(format!(
            "camera_matrix has {} values, expected 9 (3x3)",
            k.len()
        ));
    }
    if k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(format!(
            "camera_matrix {k:?} is not a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1] (skew is not supported)"
        ));
    }
    let mut distortion = [0.0; 5];
    if let Some(d) = node("distortion_coefficients")? {
        let d = matrix_values(&d.mat().map_err(|e| cv("distortion_coefficients", e))?)
            .map_err(|e| format!("distortion_coefficients: {e}"))?;
        if d.len() < 4 {
            return Err(format!(
                "distortion_coefficients has {} values, expected at least 4 (k1 k2 p1 p2)",
                d.len()
            ));
        }
        // The rational and thin-prism terms (k4… s4, τ) are not modelled: only zeros pass.
        if let Some(extra) = d.iter().skip(5).find(|&&v| v != 0.0) {
            return Err(format!(
                "distortion_coefficients beyond k3 are not supported (found {extra}); \
                 calibrate with the 5-parameter model"
            ));
        }
        for (o, v) in distortion.iter_mut().zip(&d) {
            *o = *v;
        }
    }
    Ok(CameraIntrinsics {
        width,
        height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion,
    })
}

/// All the values of a small matrix, row by row, as f64.
fn matrix_values(m: &Mat) -> Result<Vec<f64>, String> {
    if m.empty() {
        return Err("empty or not a matrix".into());
    }
    let mut converted = Mat::default();
    m.convert_to(&mut converted, opencv::core::CV_64F, 1.0, 0.0)
        .map_err(|e| e.to_string())?;
    let continuous = converted.try_clone().map_err(|e| e.to_string())?;
    let values = continuous
        .data_typed::<f64>()
        .map_err(|e| e.to_string())?
        .to_vec();
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("value {v} is not finite"));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_file(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("vrparity-intrinsics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn reads_opencv_yaml_and_json_and_our_camera_json() {
        let yaml = temp_file(
            "cam.yml",
            "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 720\n\
             camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n\
             \x20  data: [ 912.5, 0., 641.25, 0., 911.0, 361.5, 0., 0., 1. ]\n\
             distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n\
             \x20  data: [ 0.1, -0.2, 0.001, -0.002, 0.05 ]\n",
        );
        let c = load_intrinsics(&yaml).unwrap();
        assert_eq!((c.width, c.height), (1280, 720));
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (912.5, 911.0, 641.25, 361.5));
        assert_eq!(c.distortion, [0.1, -0.2, 0.001, -0.002, 0.05]);

        let cv_json = temp_file(
            "cam.json",
            r#"{"image_width": 640, "image_height": 480,
                "camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d",
                                  "data": [600.0, 0.0, 320.0, 0.0, 601.0, 240.0, 0.0, 0.0, 1.0]},
                "distortion_coefficients": {"type_id": "opencv-matrix", "rows": 1, "cols": 4,
                                  "dt": "d", "data": [0.01, 0.02, 0.0, 0.0]}}"#,
        );
        let c = load_intrinsics(&cv_json).unwrap();
        assert_eq!((c.width, c.fx, c.fy, c.cy), (640, 600.0, 601.0, 240.0));
        assert_eq!(c.distortion, [0.01, 0.02, 0.0, 0.0, 0.0]);

        let ours = CameraIntrinsics::d435i_like(1280, 720);
        let path = temp_file("ours.json", &serde_json::to_string(&ours).unwrap());
        assert_eq!(load_intrinsics(&path).unwrap(), ours);
        // Issue 16 §10: a byte-order mark (a Windows editor's) is not content.
        let bom = temp_file(
            "bom.json",
            &format!("\u{feff}{}", serde_json::to_string(&ours).unwrap()),
        );
        assert_eq!(load_intrinsics(&bom).unwrap(), ours);
        let session = temp_file(
            "session.json",
            &format!(
                r#"{{"format": "vrparity-session", "camera": {}}}"#,
                serde_json::to_string(&ours).unwrap()
            ),
        );
        assert_eq!(load_intrinsics(&session).unwrap(), ours);
    }

    #[test]
    fn bad_files_are_errors_naming_the_problem() {
        let missing = load_intrinsics(Path::new("/nonexistent/cam.yml")).unwrap_err();
        assert!(missing.contains("/nonexistent/cam.yml"), "{missing}");
        let no_matrix = temp_file(
            "nomatrix.yml",
            "%YAML:1.0\n---\nimage_width: 10\nimage_height: 10\n",
        );
        let e = load_intrinsics(&no_matrix).unwrap_err();
        assert!(e.contains("camera_matrix"), "{e}");
        let bad_ours = temp_file(
            "bad.json",
            r#"{"width": 0, "height": 720, "fx": 1, "fy": 1, "cx": 0, "cy": 0}"#,
        );
        let e = load_intrinsics(&bad_ours).unwrap_err();
        assert!(e.contains("empty"), "{e}");
        let rational = temp_file(
            "rational.yml",
            "%YAML:1.0\n---\nimage_width: 10\nimage_height: 10\n\
             camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n\
             \x20  data: [ 5., 0., 5., 0., 5., 5., 0., 0., 1. ]\n\
             distortion_coefficients: !!opencv-matrix\n   rows: 8\n   cols: 1\n   dt: d\n\
             \x20  data: [ 0., 0., 0., 0., 0., 0.3, 0., 0. ]\n",
        );
        let e = load_intrinsics(&rational).unwrap_err();
        assert!(e.contains("beyond k3"), "{e}");
    }
}

#[cfg(test)]
mod fuzz_regressions {
    #[test]
    fn a_mangled_matrix_size_is_refused_without_allocating_it() {
        // fuzz/known-crashes: `rows: <` made cv::Mat::create ask for 48 GiB.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fuzz/known-crashes/camera_json-opencv-matrix-oom");
        let err = super::load_intrinsics(&path).unwrap_err();
        println!("{err}");
        assert!(
            err.contains("camera_matrix") || err.contains("rows"),
            "{err}"
        );
    }

    fn load_text(name: &str, text: &str) -> Result<crate::geometry::CameraIntrinsics, String> {
        let dir = std::env::temp_dir().join(format!("vrparity-yaml-loop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        super::load_intrinsics(&path)
    }

    #[test]
    fn yaml_that_opencv_would_parse_forever_is_refused() {
        // fuzz/known-crashes: two camera files run together; OpenCV 5.1's
        // YAMLParser::parse never returned on it (issue 16's fuzz timeout).
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fuzz/known-crashes/camera_json-yaml-parser-loop");
        let err = super::load_intrinsics(&path).unwrap_err();
        assert!(err.contains("line 2") && err.contains("rows: 3"), "{err}");
        // The two shapes that reach the loop: a top-level map that ends at a
        // less indented line, and one that ends at `...`; then a `-`.
        let e = load_text("dedent.yml", "%YAML:1.0\n   a: 1\n abc-x\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("column 0"), "{e}");
        let e = load_text("end.yml", "a: 1\n...\n-x\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("\"...\""), "{e}");
        let e = load_text("nul.yml", "a: 1\n\0-x\n").unwrap_err();
        assert!(e.contains("NUL byte at offset 5"), "{e}");
        // The layout OpenCV writes, with comments, blank lines and CRLF, still loads.
        let ok = load_text(
            "fine.yml",
            "%YAML:1.0\r\n---\r\n# calibrated 2026-12-16\r\n\r\nimage_width: 64\r\n\
             image_height: 48\r\ncamera_matrix: !!opencv-matrix\r\n   rows: 3\r\n   cols: 3\r\n\
             \x20  dt: d\r\n   # fx 0 cx\r\n   data: [ 50., 0., 31.5,\r\n       0., 50., 23.5,\r\n\
             \x20      0., 0., 1. ]\r\n",
        )
        .unwrap();
        assert_eq!((ok.width, ok.height, ok.fx, ok.cy), (64, 48, 50.0, 23.5));
    }
}
