//! Recorded sessions: writing, replaying through detection + calibration, and
//! bad input reported with the file and line.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use vrparity::calibration::Method;
use vrparity::camera::RecordedSession;
use vrparity::pipeline::{replay, ReplayOptions};
use vrparity::synth::session::{Scenario, SimSession};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-test-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    dir
}

fn write_session(name: &str, scenario: Scenario, frames: usize) -> (PathBuf, SimSession) {
    let dir = temp_dir(name);
    let mut sim = SimSession::new(scenario, 1280, 720, 3).unwrap();
    sim.write(&dir, frames).unwrap();
    (dir, sim)
}

fn copy_dir(from: &Path, to: &Path) {
    let _ = fs::remove_dir_all(to);
    fs::create_dir_all(to.join("frames")).unwrap();
    for entry in ["session.json", "frames.csv", "vr_poses.csv"] {
        fs::copy(from.join(entry), to.join(entry)).unwrap();
    }
    for f in fs::read_dir(from.join("frames")).unwrap() {
        let f = f.unwrap().path();
        fs::copy(&f, to.join("frames").join(f.file_name().unwrap())).unwrap();
    }
}

#[test]
fn replay_of_a_rendered_session_is_accurate_and_deterministic() {
    let (dir, sim) = write_session("pitched", Scenario::Pitched, 30);
    let session = RecordedSession::load(&dir).unwrap();
    assert_eq!(session.frames.len(), 30);
    let a = replay(&session, ReplayOptions::default(), |_| {}).unwrap();
    let r = a.result.expect("calibrated");
    let (head, yaw, tilt) = sim.errors(&r.world_from_rig);
    assert!(head < 0.003, "head error {} mm", head * 1e3);
    assert!(yaw.to_degrees() < 0.5, "yaw error {}°", yaw.to_degrees());
    assert!(tilt < 1e-6, "floor tilt {tilt}°");
    // The same session replays bit-identically.
    let b = replay(&session, ReplayOptions::default(), |_| {}).unwrap();
    assert_eq!(b.result.unwrap().world_from_rig, r.world_from_rig);
    // The paper method tilts the floor for this pitched head.
    let p = replay(
        &session,
        ReplayOptions {
            method: Method::Paper,
            ..Default::default()
        },
        |_| {},
    )
    .unwrap();
    let (_, _, paper_tilt) = sim.errors(&p.result.unwrap().world_from_rig);
    assert!(paper_tilt > 1.0, "paper tilt {paper_tilt}°");
    fs::remove_dir_all(dir).unwrap();
}

/// Runs `vrparity replay <dir> --json` and returns (success, stdout, stderr).
fn run_replay(dir: &Path) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args(["replay", dir.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_replay_json_and_bad_input() {
    let (dir, _) = write_session("cli", Scenario::Still, 8);
    let (ok, stdout, stderr) = run_replay(&dir);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let usable = v["frames"]["usable"].as_u64().unwrap();
    assert!(usable >= 6, "usable frames {usable} of 8");
    assert_eq!(
        v["samples_used"].as_u64().unwrap() + v["samples_rejected"].as_u64().unwrap(),
        usable
    );
    assert_eq!(v["world_from_rig"]["rotation"].as_array().unwrap().len(), 4);
    assert!(v["quality"]["position_residual_rms_mm"].as_f64().unwrap() >= 0.0);

    let bad = temp_dir("bad");
    type Corruption = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Corruption, &str)> = vec![
        (
            "missing frames.csv",
            Box::new(|d: &Path| fs::remove_file(d.join("frames.csv")).unwrap()),
            "frames.csv",
        ),
        (
            "bad row",
            Box::new(|d: &Path| {
                let p = d.join("vr_poses.csv");
                let mut t = fs::read_to_string(&p).unwrap();
                t.push_str("123,1,2,3\n");
                fs::write(p, t).unwrap();
            }),
            "vr_poses.csv:",
        ),
        (
            "NaN",
            Box::new(|d: &Path| {
                let p = d.join("vr_poses.csv");
                let t = fs::read_to_string(&p).unwrap();
                let mut lines: Vec<String> = t.lines().map(String::from).collect();
                let mut f: Vec<String> = lines[3].split(',').map(String::from).collect();
                f[2] = "NaN".into();
                lines[3] = f.join(",");
                fs::write(p, lines.join("\n")).unwrap();
            }),
            "vr_poses.csv:4: rig_py",
        ),
        (
            "unknown dictionary",
            Box::new(|d: &Path| {
                let p = d.join("session.json");
                let t = fs::read_to_string(&p)
                    .unwrap()
                    .replace("APRILTAG_36h11", "DICT_NOPE");
                fs::write(p, t).unwrap();
            }),
            "session.json",
        ),
        (
            "missing frame file",
            Box::new(|d: &Path| fs::remove_file(d.join("frames/000002.png")).unwrap()),
            "000002.png",
        ),
    ];
    for (name, corrupt, expected) in cases {
        copy_dir(&dir, &bad);
        corrupt(&bad);
        let (ok, _, stderr) = run_replay(&bad);
        assert!(!ok, "{name}: must fail");
        assert!(
            stderr.contains(expected),
            "{name}: message '{stderr}' must name '{expected}'"
        );
    }
    fs::remove_dir_all(dir).unwrap();
    fs::remove_dir_all(bad).unwrap();
}

#[test]
fn cli_detect_and_markers() {
    let (dir, _) = write_session("detect", Scenario::Still, 1);
    let session = RecordedSession::load(&dir).unwrap();
    let camera = dir.join("camera.json");
    fs::write(
        &camera,
        serde_json::to_string(&session.info.camera).unwrap(),
    )
    .unwrap();
    let overlay = dir.join("overlay.png");
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args([
            "detect",
            dir.join("frames/000000.png").to_str().unwrap(),
            "--camera",
        ])
        .arg(&camera)
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ids: Vec<i64> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["id"]
                .as_i64()
                .unwrap()
        })
        .collect();
    assert!(ids.contains(&0) && ids.contains(&1), "ids {ids:?}");
    assert!(fs::metadata(&overlay).unwrap().len() > 1000);

    let sheet = dir.join("sheet.svg");
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args([
            "markers",
            "--dictionary",
            "APRILTAG_36h11",
            "--ids",
            "0,1",
            "--size-mm",
            "150",
            "--out",
        ])
        .arg(&sheet)
        .output()
        .unwrap();
    assert!(out.status.success());
    let svg = fs::read_to_string(&sheet).unwrap();
    assert!(svg.contains("mm") && svg.starts_with("<"));
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args(["markers", "--ids", "0,x", "--out"])
        .arg(dir.join("s.svg"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn cli_demo_runs_both_methods() {
    for args in [
        &["demo", "--samples", "10"][..],
        &["demo", "--poses", "--samples", "20"][..],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let rows: Vec<&str> = text
            .lines()
            .filter(|l| l.contains(" mm ") && (l.contains("world-yaw") || l.contains("paper")))
            .collect();
        assert!(rows.len() >= 4, "{args:?}: {text}");
        // world-yaw never tilts the floor.
        for row in rows.iter().filter(|r| r.contains("world-yaw")) {
            assert!(row.contains("0.000e0°"), "{row}");
        }
    }
}

#[test]
fn replay_with_the_latency_offset_recovers_an_80_ms_session() {
    let (dir, sim) = write_session("latency", Scenario::Latency, 30);
    let session = RecordedSession::load(&dir).unwrap();
    let run = |latency_us: i64| {
        let options = ReplayOptions {
            camera_latency_us: latency_us,
            ..Default::default()
        };
        let report = replay(&session, options, |_| {}).unwrap();
        let r = report.result.expect("calibrated");
        (
            sim.errors(&r.world_from_rig),
            r.quality.position_residual_rms_mm,
        )
    };
    let ((head_on, yaw_on, _), residual_on) = run(vrparity::synth::session::LATENCY_SCENARIO_US);
    let ((head_off, _, _), residual_off) = run(0);
    // Pairing each frame with the VR pose of its capture time removes the sway's
    // timing error: the residual drops and the result meets the targets.
    assert!(
        residual_on < 0.7 * residual_off,
        "{residual_on} vs {residual_off} mm"
    );
    assert!(
        head_on < 0.003 && yaw_on.to_degrees() < 0.5,
        "{} mm {}°",
        head_on * 1e3,
        yaw_on.to_degrees()
    );
    println!(
        "head error with the offset {:.2} mm, without {:.2} mm",
        head_on * 1e3,
        head_off * 1e3
    );
    fs::remove_dir_all(dir).unwrap();
}
