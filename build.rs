//! Compiles AprilTag 3's C library (fetched by scripts/fetch-apriltag.sh,
//! found through `VRPARITY_APRILTAG_SRC`, which .cargo/config.toml points at
//! the checkout's .apriltag link) into the crate as a static, position-
//! independent archive: its quad detector is the detector's fallback
//! (src/vision/apriltag.rs), and the plugin must stay one file.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=VRPARITY_APRILTAG_SRC");
    let src = PathBuf::from(
        std::env::var_os("VRPARITY_APRILTAG_SRC")
            .unwrap_or_else(|| panic!("VRPARITY_APRILTAG_SRC is not set (see .cargo/config.toml)")),
    );
    if !src.join("apriltag_quad_thresh.c").is_file() {
        panic!(
            "AprilTag 3 sources not found in {} (VRPARITY_APRILTAG_SRC): run scripts/fetch-apriltag.sh \
             (or scripts/setup.sh)",
            src.display()
        );
    }
    println!("cargo:rerun-if-changed={}", src.display());

    // The detector and the families vrparity's dictionaries have; the common/
    // helpers it needs (the image I/O and getopt ones are left out).
    let mut files: Vec<PathBuf> = [
        "apriltag.c",
        "apriltag_quad_thresh.c",
        "tag16h5.c",
        "tag25h9.c",
        "tag36h10.c",
        "tag36h11.c",
    ]
    .iter()
    .map(|f| src.join(f))
    .collect();
    for f in [
        "g2d.c",
        "homography.c",
        "image_u8.c",
        "image_u8x3.c",
        "image_u8x4.c",
        "matd.c",
        "pam.c",
        "pnm.c",
        "string_util.c",
        "svd22.c",
        "time_util.c",
        "unionfind.c",
        "workerpool.c",
        "zarray.c",
        "zhash.c",
        "zmaxheap.c",
    ] {
        files.push(src.join("common").join(f));
    }
    cc::Build::new()
        .files(&files)
        .include(&src)
        // Optimised in every profile: debug tests would otherwise run the
        // detector ten times slower.
        .opt_level(2)
        .define("NDEBUG", None)
        // Upstream's code, upstream's warnings: not ours to fix here.
        .warnings(false)
        .compile("vrparity_apriltag");
    // Windows has no pthreads: upstream ships its own shim, in C++.
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("windows") {
        cc::Build::new()
            .cpp(true)
            .file(src.join("common").join("pthreads_cross.cpp"))
            .include(&src)
            .opt_level(2)
            .warnings(false)
            .compile("vrparity_apriltag_pthreads");
    }
}
