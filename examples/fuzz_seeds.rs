//! Writes the fuzzers' seed corpora (fuzz/corpus/<target>/) from a small
//! simulated session: its files, a frame as PNG and JPEG, a saved
//! calibration, a camera file and source strings. Run from the checkout:
//! `cargo run --example fuzz_seeds`. The corpora are committed.

use std::fs;
use std::path::Path;
use vrparity::calibration::CalibrationSession;
use vrparity::camera::{write_png, GrayImage};
use vrparity::synth::rig::SimRig;
use vrparity::synth::session::{Scenario, SimSession};

fn main() -> Result<(), String> {
    let corpus = Path::new("fuzz/corpus");
    let put = |target: &str, name: &str, bytes: &[u8]| -> Result<(), String> {
        let dir = corpus.join(target);
        fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        fs::write(dir.join(name), bytes).map_err(|e| e.to_string())
    };
    let tmp = std::env::temp_dir().join(format!("vrparity-fuzz-seeds-{}", std::process::id()));
    let _ = fs::remove_dir_all(&tmp);
    // Small frames keep the seeds small; the tilted table adds accel.csv.
    let mut sim = SimSession::new(Scenario::TiltedTable, 160, 120, 1)?;
    sim.accelerometer = true;
    sim.write(&tmp, 3)?;
    for (target, file) in [
        ("session_json", "session.json"),
        ("frames_csv", "frames.csv"),
        ("vr_poses_csv", "vr_poses.csv"),
        ("accel_csv", "accel.csv"),
    ] {
        put(
            target,
            file,
            &fs::read(tmp.join(file)).map_err(|e| e.to_string())?,
        )?;
    }
    let camera = serde_json::to_string_pretty(&sim.scene.intrinsics).map_err(|e| e.to_string())?;
    put("camera_json", "camera.json", camera.as_bytes())?;
    put(
        "camera_json",
        "session.json",
        &fs::read(tmp.join("session.json")).map_err(|e| e.to_string())?,
    )?;
    let k = sim.scene.intrinsics;
    let yaml = format!(
        "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {}, 0., {}, 0., {}, {}, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n",
        k.width, k.height, k.fx, k.cx, k.fy, k.cy
    );
    put("camera_json", "opencv.yml", yaml.as_bytes())?;

    let mut frame = GrayImage::new(160, 120);
    sim.render_frame(0, &mut frame);
    let png = tmp.join("frame.png");
    write_png(&frame, &png)?;
    put(
        "image_decode",
        "frame.png",
        &fs::read(&png).map_err(|e| e.to_string())?,
    )?;
    let small = GrayImage::from_pixels(64, 48, frame.pixels[..64 * 48].to_vec())?;
    write_png(&small, &png)?;
    put(
        "image_decode",
        "64x48.png",
        &fs::read(&png).map_err(|e| e.to_string())?,
    )?;
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 80)
        .encode(&small.pixels, 64, 48, image::ExtendedColorType::L8)
        .map_err(|e| e.to_string())?;
    put("image_decode", "64x48.jpg", &jpeg)?;

    let mut rig = SimRig::lab(4);
    rig.config.sample_count = 12;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().map_err(|e| e.to_string())?;
    for i in 0..12 {
        let f = rig.frame(i, 0);
        s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .map_err(|e| e.to_string())?;
        s.feed_observation(
            f.timestamp_us,
            f.camera_from_table_marker,
            f.camera_from_head_marker,
        )
        .map_err(|e| e.to_string())?;
    }
    put(
        "saved_calibration",
        "calibration.json",
        s.to_saved().to_json().as_bytes(),
    )?;
    put(
        "saved_calibration",
        "config-only.json",
        CalibrationSession::new(Default::default())
            .to_saved()
            .to_json()
            .as_bytes(),
    )?;

    for (i, source) in [
        "realsense",
        "realsense:123456789",
        "recording:/nonexistent/a.bag?pace=max&clock=live",
        "uvc:0?mode=1280x720@30&intrinsics=camera.json",
        "video:/nonexistent/a.avi?pace=realtime&clock=file",
    ]
    .iter()
    .enumerate()
    {
        put("source_string", &format!("{i}.txt"), source.as_bytes())?;
    }
    // Arbitrary-encoded call sequences: any bytes decode to some sequence.
    put("abi_sequence", "zeros", &[0u8; 64])?;
    put("abi_sequence", "counting", &(0u8..=255).collect::<Vec<_>>())?;
    fs::remove_dir_all(&tmp).map_err(|e| e.to_string())?;
    println!("seed corpora written to {}", corpus.display());
    Ok(())
}
