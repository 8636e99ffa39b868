//! Builds and runs the C harness `tests/c/harness.c` against the crate's cdylib,
//! and syntax-checks the header alone as C and as C++ (libimagequant style:
//! C tests driven by `cargo test`).
//!
//! Finding the library: when cargo builds this integration test it also builds
//! the library target with all its crate types, and the cdylib lands next to
//! the test binary in `target/<profile>/deps/` (cdylibs carry no hash in their
//! file name there), and is also copied up to `target/<profile>/`. The test
//! looks in its own executable's directory first, then one level up, so it
//! always links the library from the same `cargo test` build. The harness
//! links it by path with an rpath, so no install or LD_LIBRARY_PATH is needed.
//!
//! The compiler is `$CC` (default `cc`) for C and `$CXX` (default `c++`) for
//! C++. Unix-only (it links a `.so`/`.dylib` with `-Wl,-rpath`).
//!
//! For scripts/sanitize.sh: `$VRPARITY_C_FLAGS` adds compiler flags (e.g.
//! `-fsanitize=address`) and `$VRPARITY_C_RUNNER` runs the C programs through
//! a command (e.g. `valgrind --error-exitcode=1 …`).
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::process::Command;
use vrparity::calibration::{MarkerSpec, Method, VrPose};
use vrparity::camera::{GrayImage, RecordedSession, SessionInfo, SessionWriter};
use vrparity::geometry::Pose;
use vrparity::pipeline::{replay, ReplayOptions};
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::FrameProcessor;

const C_FLAGS: &[&str] = &["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic"];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn tool(var: &str, default: &str) -> String {
    std::env::var(var).unwrap_or_else(|_| default.to_owned())
}

fn cdylib() -> PathBuf {
    let name = format!(
        "{}vrparity{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    let exe = std::env::current_exe().expect("path of the test binary");
    let deps = exe.parent().expect("test binary has a directory");
    let candidates = [deps.join(&name), deps.join("..").join(&name)];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .unwrap_or_else(|| panic!("cdylib {name} not found in {candidates:?}"))
}

fn run(mut cmd: Command) -> std::process::Output {
    let shown = format!("{cmd:?}");
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {shown}: {e}"));
    if !out.status.success() {
        panic!(
            "{shown} failed ({}):\n--- stdout\n{}\n--- stderr\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    out
}

#[test]
fn header_compiles_alone_as_c() {
    let mut cmd = Command::new(tool("CC", "cc"));
    cmd.args(C_FLAGS)
        .args(["-fsyntax-only", "-x", "c"])
        .arg(root().join("include/vrparity.h"));
    run(cmd);
}

#[test]
fn header_compiles_alone_as_cpp() {
    let mut cmd = Command::new(tool("CXX", "c++"));
    cmd.args(["-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic"])
        .args(["-fsyntax-only", "-x", "c++"])
        .arg(root().join("include/vrparity.h"));
    run(cmd);
}

/// Compiles `tests/c/<source>` against the header and the cdylib.
fn compile(source: &str, name: &str) -> PathBuf {
    let lib = cdylib();
    let lib_dir = lib.parent().expect("library directory");
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_harness");
    std::fs::create_dir_all(&out_dir).expect("create the harness output directory");
    let exe = out_dir.join(name);
    let mut cc = Command::new(tool("CC", "cc"));
    cc.args(C_FLAGS)
        .arg("-g")
        .arg("-I")
        .arg(root().join("include"))
        .arg(root().join("tests/c").join(source))
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib_dir.display()))
        .arg("-lm")
        .arg("-pthread")
        .args(tool("VRPARITY_C_FLAGS", "").split_whitespace())
        .arg("-o")
        .arg(&exe);
    run(cc);
    exe
}

/// The command running a compiled C program: itself, or through `$VRPARITY_C_RUNNER`.
fn c_program(exe: &Path) -> Command {
    let runner = tool("VRPARITY_C_RUNNER", "");
    let mut words = runner.split_whitespace();
    match words.next() {
        Some(first) => {
            let mut cmd = Command::new(first);
            cmd.args(words).arg(exe);
            cmd
        }
        None => Command::new(exe),
    }
}

#[test]
fn c_harness_passes() {
    let exe = compile("harness.c", "harness");
    let out_dir = exe.parent().expect("harness directory").to_path_buf();

    // A rendered frame for the harness's vrp_feed_frame check: RGBA32 rows
    // bottom-up, as Unity's GetPixels32 returns them.
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 21).expect("simulated session");
    let mut grey = GrayImage::new(1280, 720);
    sim.render_frame(0, &mut grey);
    let mut rgba = Vec::with_capacity(grey.pixels.len() * 4);
    for row in grey.pixels.chunks_exact(1280).rev() {
        for &v in row {
            rgba.extend_from_slice(&[v, v, v, 255]);
        }
    }
    let frame = out_dir.join("frame.rgba");
    std::fs::write(&frame, &rgba).expect("write the harness frame");
    let k = sim.scene.intrinsics;
    let mut cmd = c_program(&exe);
    cmd.arg(&frame)
        .arg(k.width.to_string())
        .arg(k.height.to_string());
    for v in [k.fx, k.fy, k.cx, k.cy] {
        // `{:?}` prints the shortest string that parses back to the same double.
        cmd.arg(format!("{v:?}"));
    }

    let out = run(cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(
        stdout.contains("all C harness checks passed"),
        "harness did not finish:\n{stdout}"
    );

    // Grey R = G = B has luma v: the harness's detections must be exactly ours.
    let c = &sim.rig.config;
    let (mut table, mut head) = (c.table_marker, c.head_marker);
    // The default ABI configuration stores sizes as f32.
    table.size_m = table.size_m as f32 as f64;
    head.size_m = head.size_m as f32 as f64;
    let want = FrameProcessor::new(sim.dictionary, k, table, head)
        .and_then(|mut p| p.process(&grey))
        .expect("reference detection");
    let got: Vec<Vec<&str>> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("detection "))
        .map(|l| l.split(' ').collect())
        .collect();
    assert_eq!(got.len(), want.markers.len(), "{stdout}");
    for (g, w) in got.iter().zip(&want.markers) {
        assert_eq!(g[0].parse::<i32>().unwrap(), w.detection.id);
        assert_eq!(g[1] == "1", w.pose.is_some());
        for (k, corner) in w.detection.corners_px.iter().enumerate() {
            let x: f64 = g[2 + 2 * k].parse().unwrap();
            let y: f64 = g[3 + 2 * k].parse().unwrap();
            assert_eq!(
                (x.to_bits(), y.to_bits()),
                (corner.x.to_bits(), corner.y.to_bits())
            );
        }
    }
}

/// A pose as the ABI carries it (f32, Unity order).
fn as_f32(p: &Pose) -> [f32; 7] {
    let [x, y, z] = p.position_array().map(|v| v as f32);
    let [qx, qy, qz, qw] = p.rotation_xyzw().map(|v| v as f32);
    [x, y, z, qx, qy, qz, qw]
}

/// The pose the core sees after the ABI's f32 boundary (`VrpPose` → `Pose`).
fn through_abi(p: &Pose) -> Pose {
    let v = as_f32(p).map(f64::from);
    Pose::from_unity([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]]).expect("unit quaternion")
}

fn fields(v: &[f32]) -> String {
    // `{:?}` prints the shortest text that parses back (strtof) to the same float.
    v.iter().map(|x| format!(" {x:?}")).collect()
}

/// Two replays of a session give bit-identical results: `replay` in Rust, and
/// the C harness feeding the same frames (RGBA32 bottom-up, as Unity's
/// textures) and VR poses (f32) through the C ABI. Then the C run's own
/// recording, replayed, gives the same bits a third time.
#[test]
fn c_replay_of_a_recorded_session_matches_replay_bit_for_bit() {
    let exe = compile("replay.c", "replay");
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_replay");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let mut sim = SimSession::new(Scenario::Pitched, 1280, 720, 17).expect("simulated session");
    sim.write(&work.join("sim"), 30).expect("write the session");
    let input = RecordedSession::load(work.join("sim")).expect("load the session");
    let sample_count = input.frames.len();

    // What the core behind the ABI sees: the same session with every pose and
    // marker size through the f32 boundary. Replaying it gives the expected result.
    let info = &input.info;
    let f32_marker = |m: MarkerSpec| MarkerSpec {
        id: m.id,
        size_m: m.size_m as f32 as f64,
    };
    let abi_info = SessionInfo {
        table_marker: f32_marker(info.table_marker),
        head_marker: f32_marker(info.head_marker),
        world_from_table_marker: through_abi(&info.world_from_table_marker),
        center_eye_from_head_marker: through_abi(&info.center_eye_from_head_marker),
        ..info.clone()
    };
    let mut writer = SessionWriter::create(work.join("abi"), &abi_info).unwrap();
    let mut text = String::new();
    let k = info.camera;
    text += &format!(
        "camera {} {} {:?} {:?} {:?} {:?}",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy
    );
    for d in k.distortion {
        text += &format!(" {d:?}");
    }
    text += "\n";
    for (name, m) in [("table", info.table_marker), ("head", info.head_marker)] {
        text += &format!("{name} {} {:?}\n", m.id, m.size_m as f32);
    }
    text += &format!(
        "world_from_table_marker{}\n",
        fields(&as_f32(&info.world_from_table_marker))
    );
    text += &format!(
        "center_eye_from_head_marker{}\n",
        fields(&as_f32(&info.center_eye_from_head_marker))
    );
    text += &format!("sample_count {sample_count}\n");
    for p in &input.vr_poses {
        text += &format!(
            "pose {}{}{}\n",
            p.timestamp_us,
            fields(&as_f32(&p.world_from_rig)),
            fields(&as_f32(&p.rig_from_center_eye))
        );
        writer.add_vr_pose(&VrPose {
            timestamp_us: p.timestamp_us,
            world_from_rig: through_abi(&p.world_from_rig),
            rig_from_center_eye: through_abi(&p.rig_from_center_eye),
        });
    }
    for (i, f) in input.frames.iter().enumerate() {
        let image = input.load_frame(i).unwrap();
        let raw = work.join(format!("frame_{i:03}.grey"));
        std::fs::write(&raw, &image.pixels).unwrap();
        text += &format!("frame {} {}\n", f.timestamp_us, raw.display());
        writer.add_frame(f.timestamp_us, &image).unwrap();
    }
    writer.finish().unwrap();
    let options = ReplayOptions {
        method: Method::WorldYaw,
        sample_count: Some(sample_count),
        camera_latency_us: 0,
        level_with_gravity: false,
        // The ABI's own default: stop at the precision targets.
        min_samples: None,
    };
    let abi = RecordedSession::load(work.join("abi")).unwrap();
    let expected = replay(&abi, options, |_| {})
        .unwrap()
        .result
        .expect("replay calibrates the session");
    let want = as_f32(&expected.world_from_rig);
    text += &format!("expected{}\n", fields(&want));
    let script = work.join("replay.txt");
    std::fs::write(&script, text).unwrap();

    let recorded = work.join("recorded");
    let mut cmd = c_program(&exe);
    cmd.arg(&script).arg(&recorded);
    let out = run(cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(
        stdout.contains("C replay matches replay bit for bit"),
        "{stdout}"
    );
    let got: Vec<f32> = stdout
        .lines()
        .find_map(|l| l.strip_prefix("got "))
        .expect("the harness prints its result")
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(
        got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        want.map(f32::to_bits)
    );

    // The C run recorded what it fed: replaying that gives the same bits again.
    let again = replay(&RecordedSession::load(&recorded).unwrap(), options, |_| {})
        .unwrap()
        .result
        .expect("the C recording calibrates");
    assert_eq!(
        as_f32(&again.world_from_rig).map(f32::to_bits),
        want.map(f32::to_bits)
    );
    // And the calibration is right, not only repeatable.
    let (position_m, yaw_rad, _) = sim.errors(&expected.world_from_rig);
    assert!(
        position_m < 0.02 && yaw_rad.abs() < 1f64.to_radians(),
        "{position_m} m, {yaw_rad} rad"
    );
    let _ = std::fs::remove_dir_all(&work);
}

/// The head-offset procedure through the C ABI: a rendered head-offset session
/// (mounting ~11 mm / 2° off, camera 45 ms late) fed as grey frames and VR
/// poses; the result within 1 mm / 0.2° / 3 ms, applied, saved and loaded.
#[test]
fn c_head_offset_procedure_measures_applies_and_persists() {
    let exe = compile("head_offset.c", "head_offset");
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_head_offset");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let mut sim = SimSession::new(Scenario::HeadOffset, 1280, 720, 21).expect("simulated session");
    sim.latency_us = 45_000;
    let k = sim.scene.intrinsics;
    let head = sim.rig.config.head_marker;
    let mut text = format!(
        "camera {} {} {:?} {:?} {:?} {:?}\nhead {} {:?}\n",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy, head.id, head.size_m as f32
    );
    let truth = sim.rig.center_eye_from_real_head_marker();
    text += &format!("truth{} {}\n", fields(&as_f32(&truth)), sim.latency_us);
    let frames = 96;
    let end_us = frames as i64 * sim.rig.frame_interval_us + sim.latency_us + 20_000;
    let mut t = 0;
    while t <= end_us {
        let p = sim.vr_pose(t);
        text += &format!("pose {t}{}\n", fields(&as_f32(&p.rig_from_center_eye)));
        t += vrparity::synth::session::VR_INTERVAL_US;
    }
    let mut image = GrayImage::new(k.width, k.height);
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        let raw = work.join(format!("frame_{i:03}.grey"));
        std::fs::write(&raw, &image.pixels).unwrap();
        text += &format!("frame {ts} {}\n", raw.display());
    }
    let script = work.join("head_offset.txt");
    std::fs::write(&script, text).unwrap();
    let mut cmd = c_program(&exe);
    cmd.arg(&script).arg(work.join("saved.json"));
    let out = run(cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(
        stdout.contains("C head-offset procedure passed"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&work);
}

/// The drift watch through the C ABI: a rendered 720p session (swaying head)
/// calibrates on its first 45 frames through the worker, then the VR runtime
/// recenters by 3.6 cm / 2° at frame 75; the harness sees the drift flag with
/// kind TRACKING_JUMP within 10 frames, then acknowledges and disables it.
#[test]
fn c_drift_watch_flags_a_recenter() {
    let exe = compile("watch.c", "watch");
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_watch");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let mut sim = SimSession::new(Scenario::Recenter, 1280, 720, 3).expect("simulated session");
    sim.set_event_frame(75);
    sim.write(&work.join("sim"), 150)
        .expect("write the session");
    let input = RecordedSession::load(work.join("sim")).expect("load the session");
    let info = &input.info;
    let k = info.camera;
    let mut text = format!(
        "camera {} {} {:?} {:?} {:?} {:?}\n",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy
    );
    for (name, m) in [("table", info.table_marker), ("head", info.head_marker)] {
        text += &format!("{name} {} {:?}\n", m.id, m.size_m as f32);
    }
    text += &format!(
        "world_from_table_marker{}\n",
        fields(&as_f32(&info.world_from_table_marker))
    );
    text += &format!(
        "center_eye_from_head_marker{}\n",
        fields(&as_f32(&info.center_eye_from_head_marker))
    );
    text += "sample_count 45\n";
    let [x, y, z] = vrparity::synth::session::RECENTER_M;
    text += &format!(
        "event {} {:?} {:?}\n",
        input.frames[75].timestamp_us,
        (x * x + y * y + z * z).sqrt() * 1e3,
        vrparity::synth::session::RECENTER_DEG
    );
    for p in &input.vr_poses {
        text += &format!(
            "pose {}{}{}\n",
            p.timestamp_us,
            fields(&as_f32(&p.world_from_rig)),
            fields(&as_f32(&p.rig_from_center_eye))
        );
    }
    for (i, f) in input.frames.iter().enumerate() {
        let image = input.load_frame(i).unwrap();
        let raw = work.join(format!("frame_{i:03}.grey"));
        std::fs::write(&raw, &image.pixels).unwrap();
        text += &format!("frame {} {}\n", f.timestamp_us, raw.display());
    }
    let script = work.join("watch.txt");
    std::fs::write(&script, text).unwrap();
    let mut cmd = c_program(&exe);
    cmd.arg(&script);
    let out = run(cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(stdout.contains("C drift watch passed"), "{stdout}");
    let _ = std::fs::remove_dir_all(&work);
}
