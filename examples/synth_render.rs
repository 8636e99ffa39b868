//! Renders a D435i-like 1280×720 frame with a table and a head marker, prints
//! the mean render time and optionally writes the frame as PNG.
//!
//!     cargo run --release --example synth_render [out.png]

use nalgebra::{UnitQuaternion, Vector3};
use std::time::Instant;
use vrparity::camera::write_png;
use vrparity::camera::GrayImage;
use vrparity::geometry::Pose;
use vrparity::synth::{MarkerPattern, Scene, SceneMarker};

fn pattern(seed: usize) -> MarkerPattern {
    // An 8×8 grid with a black border and pseudo-random interior bits.
    let n = 8;
    let bits = (0..n * n)
        .map(|i| {
            let (r, c) = (i / n, i % n);
            r > 0 && c > 0 && r < n - 1 && c < n - 1 && (i * 7 + seed * 13) % 5 < 2
        })
        .collect();
    MarkerPattern::from_bits(n, bits).expect("valid pattern")
}

fn main() {
    let mut scene = Scene::d435i_like(1280, 720);
    scene.intrinsics.distortion = [0.05, -0.1, 0.0005, -0.0003, 0.03];
    scene.markers.push(SceneMarker::new(
        pattern(0),
        0.15,
        Pose::new(
            UnitQuaternion::from_euler_angles(0.7, 0.2, 0.1),
            Vector3::new(-0.25, -0.3, 2.0),
        ),
    ));
    scene.markers.push(SceneMarker::new(
        pattern(1),
        0.08,
        Pose::new(
            UnitQuaternion::from_euler_angles(0.1, -0.3, 0.0),
            Vector3::new(0.2, 0.1, 1.9),
        ),
    ));
    scene.clutter.count = 40;
    scene.blur_sigma_px = 0.8;
    scene.noise_sigma = 2.0;
    let mut img = GrayImage::new(1, 1);
    scene.render_into(&mut img);
    let n = 20;
    let t = Instant::now();
    for i in 0..n {
        scene.seed = i;
        scene.render_into(&mut img);
    }
    let ms = t.elapsed().as_secs_f64() * 1000.0 / n as f64;
    println!(
        "1280x720, 2 markers, distortion, 40 clutter shapes, blur, noise: {ms:.1} ms per frame"
    );
    let mut bare = scene.clone();
    bare.clutter.count = 0;
    bare.blur_sigma_px = 0.0;
    bare.noise_sigma = 0.0;
    let t = Instant::now();
    for _ in 0..n {
        bare.render_into(&mut img);
    }
    let ms = t.elapsed().as_secs_f64() * 1000.0 / n as f64;
    println!("markers only (no clutter, blur, noise): {ms:.1} ms per frame");
    // A close marker filling much of the frame, the slow case.
    scene.markers[0].world_from_marker.translation = Vector3::new(0.0, 0.0, 0.35);
    let t = Instant::now();
    for _ in 0..5 {
        scene.render_into(&mut img);
    }
    let ms = t.elapsed().as_secs_f64() * 1000.0 / 5.0;
    println!("same with the table marker at 0.35 m (fills the frame): {ms:.1} ms per frame");
    if let Some(path) = std::env::args().nth(1) {
        scene.markers[0].world_from_marker.translation = Vector3::new(-0.25, -0.3, 2.0);
        scene.render_into(&mut img);
        if let Err(e) = write_png(&img, &path) {
            eprintln!("{e}");
            std::process::exit(1);
        }
        println!("wrote {path}");
    }
}
