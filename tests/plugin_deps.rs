//! The Linux plugin is one file (issue 12): the cdylib that `cargo test`
//! builds beside this test needs no OpenCV and no libstdc++ at run time, and
//! no glibc symbol newer than 2.35 (Ubuntu 22.04), checked by the same
//! script as `scripts/build-unity-plugin.sh` runs on the release build.
#![cfg(target_os = "linux")]

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn cdylib() -> PathBuf {
    let exe = std::env::current_exe().expect("path of the test binary");
    let deps = exe.parent().expect("test binary has a directory");
    [deps.join("libvrparity.so"), deps.join("../libvrparity.so")]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("libvrparity.so not found beside {}", exe.display()))
}

fn check(file: &Path) -> std::process::Output {
    Command::new("bash")
        .arg(root().join("scripts/check-plugin-deps.sh"))
        .arg(file)
        .output()
        .expect("run scripts/check-plugin-deps.sh")
}

#[test]
fn the_plugin_needs_only_the_c_runtime_and_old_enough_glibc() {
    let so = cdylib();
    let out = check(&so);
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    println!("{text}");
    assert!(
        out.status.success(),
        "{} is not self-contained:\n{text}",
        so.display()
    );
    assert!(
        !text.contains("opencv") && !text.contains("stdc++"),
        "{text}"
    );
}

#[test]
fn the_check_catches_a_library_that_needs_libstdcxx() {
    // A C++ shared library linked the default way needs libstdc++.so.6: the
    // check must name it (so a passing check above means something).
    let dir = std::env::temp_dir().join(format!("vrparity-deps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("x.cpp");
    std::fs::write(
        &src,
        "#include <string>\nextern \"C\" int f(int n) { return (int)std::to_string(n).size(); }\n",
    )
    .unwrap();
    let lib = dir.join("libx.so");
    let status = Command::new(std::env::var("CXX").unwrap_or_else(|_| "g++".into()))
        .args(["-shared", "-fPIC", "-o"])
        .arg(&lib)
        .arg(&src)
        .status()
        .expect("run g++");
    assert!(status.success());
    let out = check(&lib);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("libstdc++"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
