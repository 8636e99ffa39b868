//! `vrparity report`: the calibration picture of a recorded session.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use vrparity::calibration::{CalibrationConfig, RejectionCounts};
use vrparity::pipeline::FrameCounts;
use vrparity::report::{render_report, CalibrationTrace, REPORT_HEIGHT, REPORT_WIDTH};
use vrparity::synth::session::{Scenario, SimSession};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-report-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    dir
}

/// (width, height, RGB pixels) of a PNG file.
fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Pixels close to `rgb`.
fn count(pixels: &[u8], rgb: [u8; 3]) -> usize {
    pixels
        .chunks(3)
        .filter(|p| (0..3).all(|k| (p[k] as i32 - rgb[k] as i32).abs() < 30))
        .count()
}

#[test]
fn cli_report_writes_a_picture_of_the_calibration() {
    let dir = temp_dir("session");
    let mut sim = SimSession::new(Scenario::Sway, 1280, 720, 9).unwrap();
    sim.write(&dir, 12).unwrap();
    let out = dir.join("report.png");
    let run = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args([
            "report",
            dir.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(String::from_utf8_lossy(&run.stdout).contains("residual"));
    let (w, h, pixels) = decode(&out);
    assert_eq!((w, h), (REPORT_WIDTH, REPORT_HEIGHT));
    let n = (w * h) as usize;
    let white = count(&pixels, [255, 255, 255]);
    assert!(white < n * 97 / 100, "almost blank: {white} of {n} white");
    assert!(
        white > n / 2,
        "the picture is mostly background: {white} of {n}"
    );
    // Dots of the virtual head marker before (red) and after (blue), and the text and frames (black).
    assert!(count(&pixels, [215, 40, 40]) > 200, "no red dots");
    assert!(count(&pixels, [40, 90, 220]) > 200, "no blue dots");
    assert!(count(&pixels, [0, 0, 0]) > 5_000, "no text");
    // A missing folder is an error naming it.
    let run = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args([
            "report",
            "/nonexistent/session",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("/nonexistent/session"));
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_failed_calibration_still_draws() {
    let trace = CalibrationTrace {
        folder: PathBuf::from("empty"),
        config: CalibrationConfig::default(),
        samples: Vec::new(),
        result: None,
        failure: Some("not enough usable samples: 0 of at least 1".into()),
        frames: FrameCounts::default(),
        rejected: RejectionCounts::default(),
    };
    let picture = render_report(&trace).unwrap();
    assert_eq!(
        (picture.width, picture.height),
        (REPORT_WIDTH, REPORT_HEIGHT)
    );
    let png = picture.to_png().unwrap();
    let path = temp_dir("failed.png");
    fs::write(&path, png).unwrap();
    let (_, _, pixels) = decode(&path);
    // "NO CALIBRATED RIG" in red in the residual panel.
    assert!(count(&pixels, [215, 40, 40]) > 100);
    fs::remove_file(path).unwrap();
}
