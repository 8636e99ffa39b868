//! The `video:` source (feature `uvc`): a video written by OpenCV's
//! VideoWriter from rendered frames plays through the production source and
//! capture thread into the same detection and calibration path as replay.

use opencv::core::{Mat, Size, CV_8UC1};
use opencv::prelude::*;
use opencv::videoio::{VideoWriter, VideoWriterTrait, VideoWriterTraitConst};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc, Mutex};
use vrparity::calibration::{CalibrationConfig, VrPose};
use vrparity::camera::{
    open_source, CaptureThread, GrayImage, SinkControl, SourceError, SourceSpec, SourceState,
};
use vrparity::pipeline::Pipeline;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};
use vrparity::vision::FrameProcessor;

const FRAMES: usize = 24;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-uvc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Written {
    sim: SimSession,
    frames: Vec<GrayImage>,
    timestamps_us: Vec<i64>,
    /// Truth corners of the table and head markers per frame.
    corners: Vec<[[nalgebra::Vector2<f64>; 4]; 2]>,
}

/// Renders `frames` frames of a still scene and writes them as lossless FFV1.
fn write_video(path: &Path, frames: usize) -> Written {
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 11).unwrap();
    let fourcc = VideoWriter::fourcc('F', 'F', 'V', '1').unwrap();
    let mut writer = VideoWriter::new(path, fourcc, 30.0, Size::new(1280, 720), false).unwrap();
    assert!(
        writer.is_opened().unwrap(),
        "VideoWriter cannot write FFV1 to {}",
        path.display()
    );
    let mut out = Written {
        sim: SimSession::new(Scenario::Still, 1280, 720, 11).unwrap(),
        frames: Vec::new(),
        timestamps_us: Vec::new(),
        corners: Vec::new(),
    };
    let mut image = GrayImage::new(1280, 720);
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        out.timestamps_us.push(ts);
        out.corners.push([
            sim.scene.marker_corners_px(0).unwrap(),
            sim.scene.marker_corners_px(1).unwrap(),
        ]);
        let mat = Mat::new_rows_cols_with_data::<u8>(720, 1280, &image.pixels).unwrap();
        assert_eq!(mat.typ(), CV_8UC1);
        writer.write(&mat).unwrap();
        out.frames.push(image.clone());
    }
    writer.release().unwrap();
    out.sim = sim;
    out
}

#[test]
fn a_lossless_video_plays_frame_exact_with_the_files_timeline() {
    let dir = temp_dir("exact");
    let path = dir.join("still.avi");
    let written = write_video(&path, 6);
    let spec = SourceSpec::parse(&format!("video:{}?pace=max", path.display())).unwrap();
    let mut source = open_source(&spec).unwrap();
    assert!(source.description().contains("still.avi"));
    let mut accel = Vec::new();
    let mut grey = GrayImage::new(0, 0);
    for i in 0..6 {
        let frame = source.next_frame(&mut accel).unwrap().expect("a frame");
        assert_eq!(frame.intrinsics, None, "no intrinsics file given");
        frame.to_gray(&mut grey).unwrap();
        assert!(
            grey == written.frames[i],
            "frame {i} differs from what was written"
        );
        // The file's 30 fps timeline: frame i at i/30 s (the renderer steps 33 333 µs).
        let expected_us = (i as f64 * 1e6 / 30.0).round() as i64;
        assert_eq!(frame.timestamp_us, expected_us, "frame {i}");
        assert!((frame.timestamp_us - written.timestamps_us[i]).abs() <= 2);
    }
    assert!(
        source.next_frame(&mut accel).unwrap().is_none(),
        "the file ends"
    );
    assert!(accel.is_empty());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_video_calibrates_through_the_capture_thread_as_accurately_as_replay() {
    let dir = temp_dir("calibrate");
    let path = dir.join("still.avi");
    let written = write_video(&path, FRAMES);
    let sim = &written.sim;
    // Our camera JSON as the intrinsics file, as a user would pass it.
    let intrinsics_path = dir.join("camera.json");
    std::fs::write(
        &intrinsics_path,
        serde_json::to_string(&sim.scene.intrinsics).unwrap(),
    )
    .unwrap();

    let info = sim.info();
    let config = info.calibration_config(&CalibrationConfig {
        sample_count: FRAMES,
        ..CalibrationConfig::default()
    });
    let pipeline = Arc::new(Mutex::new(
        Pipeline::new(config.clone(), info.dictionary, sim.scene.intrinsics).unwrap(),
    ));
    let mut processor = FrameProcessor::new(
        info.dictionary,
        sim.scene.intrinsics,
        info.table_marker,
        info.head_marker,
    )
    .unwrap();
    let end_us = *written.timestamps_us.last().unwrap() + 2 * VR_INTERVAL_US;
    let vr_poses: Vec<VrPose> = (0..)
        .map(|k| k * VR_INTERVAL_US)
        .take_while(|&t| t <= end_us)
        .map(|t| sim.vr_pose(t))
        .collect();

    let spec = SourceSpec::parse(&format!(
        "video:{}?pace=max&intrinsics={}",
        path.display(),
        intrinsics_path.display()
    ))
    .unwrap();
    let (corner_tx, corner_rx) = mpsc::channel();
    let sink_pipeline = pipeline.clone();
    let mut next_pose = 0;
    let mut grey = GrayImage::new(0, 0);
    let capture = CaptureThread::start(open_source(&spec).unwrap(), move |frame, _accel| {
        assert_eq!(frame.intrinsics, Some(sim_intrinsics()));
        frame.to_gray(&mut grey).unwrap();
        let observation = processor.process(&grey).unwrap();
        corner_tx
            .send(
                observation
                    .markers
                    .iter()
                    .map(|m| (m.detection.id, m.detection.corners_px))
                    .collect::<Vec<_>>(),
            )
            .unwrap();
        let mut p = sink_pipeline.lock().unwrap();
        while next_pose < vr_poses.len()
            && (next_pose == 0 || vr_poses[next_pose - 1].timestamp_us < frame.timestamp_us)
        {
            p.feed_vr_pose(&vr_poses[next_pose]).unwrap();
            next_pose += 1;
        }
        p.feed_frame(frame.timestamp_us, &grey).unwrap();
        SinkControl::Continue
    })
    .unwrap();
    let status = capture.join();
    assert_eq!(status.state, SourceState::Ended, "{status:?}");
    assert_eq!(status.frames, FRAMES as u64);

    // The video path hands detection the very pixels that were rendered: the
    // same markers as detecting the rendered frames directly, at the same
    // corners, close to the truth.
    let mut direct = FrameProcessor::new(
        info.dictionary,
        sim.scene.intrinsics,
        info.table_marker,
        info.head_marker,
    )
    .unwrap();
    let mut worst: f64 = 0.0;
    let mut found_count = 0;
    for (i, found) in corner_rx.iter().enumerate() {
        let expected: Vec<_> = direct
            .process(&written.frames[i])
            .unwrap()
            .markers
            .iter()
            .map(|m| (m.detection.id, m.detection.corners_px))
            .collect();
        assert_eq!(found, expected, "frame {i}");
        for (k, id) in [(0, info.table_marker.id), (1, info.head_marker.id)] {
            let Some((_, corners)) = found.iter().find(|(fid, _)| *fid == id) else {
                continue;
            };
            found_count += 1;
            for (c, t) in corners.iter().zip(&written.corners[i][k]) {
                worst = worst.max((c - t).norm());
            }
        }
    }
    assert!(
        found_count >= 2 * FRAMES * 9 / 10,
        "markers found {found_count} times in {FRAMES} frames"
    );
    assert!(worst < 0.25, "worst corner error {worst} px");

    let report = Arc::try_unwrap(pipeline)
        .ok()
        .unwrap()
        .into_inner()
        .unwrap()
        .finish(config.method);
    let result = report.result.expect("calibrated");
    let (head, yaw, tilt) = sim.errors(&result.world_from_rig);
    eprintln!(
        "video: corners ≤ {worst:.3} px, head {:.2} mm, yaw {:.3}°, tilt {tilt:.1e}°",
        head * 1e3,
        yaw.to_degrees()
    );
    assert!(head < 0.003, "head error {} mm", head * 1e3);
    assert!(yaw.to_degrees() < 0.5, "yaw error {}°", yaw.to_degrees());
    assert!(tilt < 1e-6, "floor tilt {tilt}°");
    std::fs::remove_dir_all(dir).unwrap();
}

fn sim_intrinsics() -> vrparity::geometry::CameraIntrinsics {
    SimSession::new(Scenario::Still, 1280, 720, 11)
        .unwrap()
        .scene
        .intrinsics
}

#[test]
fn missing_files_and_bad_intrinsics_are_open_errors() {
    let e = open_source(&SourceSpec::parse("video:/nonexistent/a.mkv").unwrap())
        .err()
        .unwrap();
    assert!(
        matches!(e, SourceError::Open(ref m) if m.contains("/nonexistent/a.mkv")),
        "{e}"
    );
    let dir = temp_dir("bad");
    let not_video = dir.join("x.mkv");
    std::fs::write(&not_video, b"not a video").unwrap();
    let e = open_source(&SourceSpec::parse(&format!("video:{}", not_video.display())).unwrap())
        .err()
        .unwrap();
    assert!(matches!(e, SourceError::Open(_)), "{e}");
    let e = open_source(
        &SourceSpec::parse(&format!(
            "video:{}?intrinsics=/nonexistent/cam.yml",
            not_video.display()
        ))
        .unwrap(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("/nonexistent/cam.yml"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_abi_opens_a_video_as_the_contexts_own_camera() {
    use std::mem::MaybeUninit;
    use vrparity::ffi::*;
    let dir = temp_dir("abi");
    let path = dir.join("still.avi");
    let written = write_video(&path, 8);
    let intrinsics_path = dir.join("camera.json");
    std::fs::write(
        &intrinsics_path,
        serde_json::to_string(&written.sim.scene.intrinsics).unwrap(),
    )
    .unwrap();
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let source = std::ffi::CString::new(format!(
        "video:{}?intrinsics={}",
        path.display(),
        intrinsics_path.display()
    ))
    .unwrap();
    assert_eq!(
        unsafe { vrp_open_source(ctx, source.as_ptr()) },
        VrpStatus::Ok
    );
    // Real-time pace: 8 frames at 30 fps. Wait for the end (bounded by the test runner).
    let status = loop {
        let mut s = MaybeUninit::<VrpSourceStatus>::uninit();
        assert_eq!(
            unsafe { vrp_source_status(ctx, s.as_mut_ptr()) },
            VrpStatus::Ok
        );
        let s = unsafe { s.assume_init() };
        if s.state != VRP_SOURCE_STATE_STREAMING {
            break s;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert_eq!(status.state, VRP_SOURCE_STATE_ENDED);
    assert_eq!((status.frames, status.frames_rejected), (8, 0));
    let mut message = [0 as std::ffi::c_char; 64];
    let mut needed = 0usize;
    assert_eq!(
        unsafe { vrp_source_message(ctx, message.as_mut_ptr(), message.len(), &mut needed) },
        VrpStatus::Ok
    );
    assert_eq!(needed, 1, "a file that ended normally leaves no message");
    assert_eq!(unsafe { vrp_flush(ctx, 10_000) }, VrpStatus::Ok);
    let mut stats = MaybeUninit::<VrpFrameStats>::uninit();
    assert_eq!(
        unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let stats = unsafe { stats.assume_init() };
    // Every frame took vrp_feed_frame's path: queued, then processed or dropped.
    assert_eq!(stats.frames_received, 8);
    assert_eq!(stats.frames_processed + stats.frames_dropped, 8);
    assert!(stats.frames_usable >= 1, "{stats:?}");
    // The last processed frame's detections: both markers, on the file's timeline.
    let mut found = [MaybeUninit::<VrpDetection>::uninit(); 8];
    let (mut count, mut ts) = (0usize, 0i64);
    assert_eq!(
        unsafe { vrp_get_detections(ctx, found[0].as_mut_ptr(), found.len(), &mut count, &mut ts) },
        VrpStatus::Ok
    );
    let ids: Vec<i32> = found[..count]
        .iter()
        .map(|d| unsafe { d.assume_init() }.id)
        .collect();
    assert!(ids.contains(&0) && ids.contains(&1), "{ids:?}");
    assert!(
        written.timestamps_us.iter().any(|t| (t - ts).abs() <= 2),
        "{ts}"
    );
    assert_eq!(unsafe { vrp_close_source(ctx) }, VrpStatus::Ok);
    let mut s = MaybeUninit::<VrpSourceStatus>::uninit();
    assert_eq!(
        unsafe { vrp_source_status(ctx, s.as_mut_ptr()) },
        VrpStatus::Ok
    );
    assert_eq!(unsafe { s.assume_init() }.state, VRP_SOURCE_STATE_NONE);
    unsafe { vrp_context_destroy(ctx) };
    std::fs::remove_dir_all(dir).unwrap();
}
