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
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::process::Command;
use vrparity::camera::GrayImage;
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

#[test]
fn c_harness_passes() {
    let lib = cdylib();
    let lib_dir = lib.parent().expect("library directory");
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_harness");
    std::fs::create_dir_all(&out_dir).expect("create the harness output directory");
    let exe = out_dir.join("harness");

    let mut cc = Command::new(tool("CC", "cc"));
    cc.args(C_FLAGS)
        .arg("-g")
        .arg("-I")
        .arg(root().join("include"))
        .arg(root().join("tests/c/harness.c"))
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib_dir.display()))
        .arg("-lm")
        .arg("-pthread")
        .arg("-o")
        .arg(&exe);
    run(cc);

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
    let mut cmd = Command::new(&exe);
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
