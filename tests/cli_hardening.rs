//! Issue 16's reproductions against the built `vrparity` command line: each
//! exits with status 1 and a message naming what is wrong — never a panic
//! (101), an abort or a hang — where it used to fail (commit messages).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use vrparity::calibration::CalibrationConfig;
use vrparity::camera::recorded::{SessionInfo, FRAMES_HEADER, VR_POSES_HEADER};
use vrparity::camera::{write_png, GrayImage};
use vrparity::geometry::CameraIntrinsics;
use vrparity::vision::Dictionary;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-cli-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the CLI (killed after 60 s: a hang is a failure): (status, stderr).
fn vrparity(args: &[&str]) -> (i32, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("vrparity {args:?} hung");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    (status.code().unwrap_or(-1), stderr)
}

fn fails_with(args: &[&str], needle: &str) {
    let (code, stderr) = vrparity(args);
    assert_eq!(code, 1, "vrparity {args:?}: exit {code}, {stderr}");
    assert!(!stderr.contains("panicked"), "vrparity {args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "vrparity {args:?}: '{stderr}' should say '{needle}'"
    );
}

/// Finding 8: `synth --width 64 --height 48` and `demo --resolution 3x2`
/// panicked, `--width 100000 --height 100000` aborted on allocation.
#[test]
fn synth_and_demo_sizes_are_checked_up_front() {
    let dir = temp_dir("synth");
    let out = dir.join("s");
    let out = out.to_str().unwrap();
    fails_with(
        &["synth", "--out", out, "--width", "64", "--height", "48"],
        "--width 64 px is not between 120 and 4096",
    );
    fails_with(
        &[
            "synth", "--out", out, "--width", "100000", "--height", "100000",
        ],
        "--width 100000 px",
    );
    fails_with(&["demo", "--resolution", "3x2"], "--resolution: width 3 px");
    assert!(!Path::new(out).exists());
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 10: `synth` into an existing session left orphan frames.
#[test]
fn synth_refuses_a_folder_that_is_not_empty() {
    let dir = temp_dir("synth-existing");
    fs::write(dir.join("session.json"), "{}").unwrap();
    fails_with(
        &[
            "synth",
            "--out",
            dir.to_str().unwrap(),
            "--frames",
            "1",
            "--width",
            "160",
            "--height",
            "120",
        ],
        "is not empty",
    );
    fs::remove_dir_all(dir).unwrap();
}

fn camera_file(dir: &Path) -> PathBuf {
    let path = dir.join("camera.json");
    let k = CameraIntrinsics::d435i_like(64, 48);
    fs::write(&path, serde_json::to_string(&k).unwrap()).unwrap();
    path
}

/// Finding 10: `detect --sizes 0:NaN` (and 0, inf, negative, duplicate
/// ids) exited 0 with a null pose.
#[test]
fn detect_sizes_are_checked() {
    let dir = temp_dir("detect");
    let camera = camera_file(&dir);
    let image = dir.join("image.png");
    write_png(&GrayImage::new(64, 48), &image).unwrap();
    let (image, camera) = (image.to_str().unwrap(), camera.to_str().unwrap());
    for (sizes, needle) in [
        ("0:NaN", "size NaN mm"),
        ("0:0", "size 0.0 mm"),
        ("0:inf", "size inf mm"),
        ("0:-5", "size -5.0 mm"),
        ("0:150,0:80", "id 0 is given twice"),
        ("2:150,-1:150", "id -1 must not be negative"),
    ] {
        fails_with(
            &["detect", image, "--camera", camera, "--sizes", sizes],
            needle,
        );
    }
    let (code, stderr) = vrparity(&["detect", image, "--camera", camera]);
    assert_eq!(code, 0, "{stderr}");
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 4: a FIFO as the image (or camera file) of `detect` blocked forever.
#[cfg(unix)]
#[test]
fn detect_refuses_fifos() {
    let dir = temp_dir("detect-fifo");
    let camera = camera_file(&dir);
    let fifo = dir.join("fifo.png");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let fifo = fifo.to_str().unwrap();
    fails_with(
        &["detect", fifo, "--camera", camera.to_str().unwrap()],
        "not a regular file",
    );
    fails_with(&["detect", fifo, "--camera", fifo], "not a regular file");
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 3: `markers` with 587 ids took 3.5 GB and wrote a 2498x1390577 px
/// PNG; finding 10: its messages doubled "invalid input:".
#[test]
fn marker_sheets_are_bounded() {
    let dir = temp_dir("markers");
    let png = dir.join("sheet.png");
    let png = png.to_str().unwrap();
    let ids: Vec<String> = (0..587).map(|i| i.to_string()).collect();
    fails_with(
        &["markers", "--ids", &ids.join(","), "--out", png],
        "more than the 100 one sheet holds",
    );
    let ids: Vec<String> = (0..60).map(|i| i.to_string()).collect();
    fails_with(
        &[
            "markers",
            "--ids",
            &ids.join(","),
            "--size-mm",
            "1000",
            "--out",
            png,
        ],
        "megapixels",
    );
    // Sizes outside the calibration's range, printed short (1e-300 had 300 digits).
    let svg = dir.join("sheet.svg");
    for (size, needle) in [
        ("1e-300", "--size-mm 1e-300 must be a number from 1"),
        ("NaN", "--size-mm NaN must"),
        ("1e5", "--size-mm 100000.0 must"),
    ] {
        fails_with(
            &[
                "markers",
                "--ids",
                "0",
                "--size-mm",
                size,
                "--out",
                svg.to_str().unwrap(),
            ],
            needle,
        );
    }
    assert!(!svg.exists());
    let (code, stderr) = vrparity(&["markers", "--ids", "100000", "--out", png]);
    assert_eq!(code, 1, "{stderr}");
    assert!(!stderr.contains("invalid input: invalid input"), "{stderr}");
    assert!(!Path::new(png).exists());
    fs::remove_dir_all(dir).unwrap();
}

/// A one-frame session in which no marker is seen: replay fails on it.
fn failing_session(dir: &Path) {
    let info = SessionInfo::new(
        CameraIntrinsics::d435i_like(64, 48),
        Dictionary::default(),
        &CalibrationConfig::default(),
    );
    fs::create_dir_all(dir.join("frames")).unwrap();
    fs::write(
        dir.join("session.json"),
        serde_json::to_string_pretty(&info).unwrap(),
    )
    .unwrap();
    write_png(&GrayImage::new(64, 48), dir.join("frames/0.png")).unwrap();
    fs::write(
        dir.join("frames.csv"),
        format!("{FRAMES_HEADER}\n1000,frames/0.png\n"),
    )
    .unwrap();
    let pose = "0,0,0,0,0,0,1";
    fs::write(
        dir.join("vr_poses.csv"),
        format!("{VR_POSES_HEADER}\n0,{pose},{pose}\n2000,{pose},{pose}\n"),
    )
    .unwrap();
}

/// Finding 10: `--samples 0` and `2^64-1` were clamped silently; `report`
/// exited 0 where `replay` failed on the same session.
#[test]
fn replay_and_report_options_and_exit_status() {
    let dir = temp_dir("replay");
    let session = dir.join("session");
    failing_session(&session);
    let s = session.to_str().unwrap();
    fails_with(
        &["replay", s, "--samples", "0"],
        "--samples 0 must be between 1 and 1000",
    );
    fails_with(
        &["replay", s, "--samples", "18446744073709551615"],
        "--samples 18446744073709551615",
    );
    fails_with(&["replay", s], "calibration failed");
    let out = dir.join("report.png");
    fails_with(
        &["report", s, "--out", out.to_str().unwrap()],
        "calibration failed",
    );

    // Finding 5: a table marker at 1e308 m converged with null positions.
    let path = session.join("session.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    json["world_from_table_marker"]["position"] = serde_json::json!([1e308, 0.0, 0.0]);
    fs::write(&path, json.to_string()).unwrap();
    let (code, stderr) = vrparity(&["replay", s, "--json"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("world_from_table_marker.position has 1e308"),
        "{stderr}"
    );
    assert!(stderr.len() < 400, "{stderr}");
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 10: numbers in messages were printed in full (1e308 as 309
/// digits); finding 5: the CLI's thresholds, the latencies, are bounded.
#[test]
fn latency_options_are_bounded_and_printed_short() {
    let dir = temp_dir("latency");
    let session = dir.join("session");
    failing_session(&session);
    let s = session.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["replay", s, "--latency-ms", "1e308"],
            "--latency-ms 1e308 must be between 0 and 2000",
        ),
        (
            vec!["head-offset", s, "--max-latency-ms", "1e308"],
            "--max-latency-ms 1e308 must be between 0 and 2000",
        ),
    ] {
        let (code, stderr) = vrparity(&args);
        assert_eq!(code, 1, "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle) && stderr.len() < 300,
            "{args:?}: {stderr}"
        );
    }
    let out = dir.join("synth");
    fails_with(
        &[
            "synth",
            "--out",
            out.to_str().unwrap(),
            "--latency-ms",
            "1e308",
        ],
        "--latency-ms 1e308 must be between 0 and 10000",
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 2: a 57-byte PNG whose header claims 100000x100000 RGBA16 made
/// `detect` and `replay` allocate 40 GB and abort. Refused from the header.
#[test]
fn a_png_claiming_a_huge_size_is_refused_from_its_header() {
    let dir = temp_dir("bomb");
    let mut bomb = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bomb, 100_000, 100_000);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Sixteen);
        let _ = enc.write_header().unwrap();
    }
    assert!(bomb.len() < 100, "{} bytes", bomb.len());
    let image = dir.join("bomb.png");
    fs::write(&image, &bomb).unwrap();
    let camera = camera_file(&dir);
    fails_with(
        &[
            "detect",
            image.to_str().unwrap(),
            "--camera",
            camera.to_str().unwrap(),
        ],
        "bomb.png: Image size exceeds limit (at most 16384 px a side",
    );
    // The same as a session's frame.
    let session = dir.join("session");
    failing_session(&session);
    fs::write(session.join("frames/0.png"), &bomb).unwrap();
    fails_with(
        &["replay", session.to_str().unwrap()],
        "0.png: Image size exceeds limit (at most 16384 px a side",
    );
    fs::remove_dir_all(dir).unwrap();
}
