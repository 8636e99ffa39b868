//! The calibration session: pairing observations with interpolated VR poses,
//! the state machine, gating, convergence, latency.

use nalgebra::{UnitQuaternion, Vector3};
use vrparity::calibration::{
    CalibrationSession, FailureReason, FinishReason, Hint, ObservedPose, Rejection, SessionState,
};
use vrparity::geometry::{yaw_rotation, Pose};
use vrparity::synth::rig::{PoseNoise, SimRig};

/// Feeds frame `i` of the rig: its VR pose, then its observation.
fn feed(
    s: &mut CalibrationSession,
    rig: &mut SimRig,
    i: usize,
) -> Option<vrparity::calibration::CalibrationResult> {
    let f = rig.frame(i, 0);
    s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
        .unwrap();
    s.feed_observation(
        f.timestamp_us,
        f.camera_from_table_marker,
        f.camera_from_head_marker,
    )
    .unwrap()
}

#[test]
fn exact_data_converges_at_min_samples() {
    let mut rig = SimRig::lab(5);
    let mut session = CalibrationSession::new(rig.config.clone());
    assert_eq!(session.status().state, SessionState::Idle);
    session.begin().unwrap();
    assert!(session.begin().is_err(), "begin while collecting is Busy");
    let min = rig.config.convergence.min_samples;
    let n = rig.config.sample_count;
    let mut done = None;
    for i in 0..n {
        if let Some(r) = feed(&mut session, &mut rig, i) {
            // The standard errors are 0 for exact data: it stops as soon as allowed.
            assert_eq!(i + 1, min);
            done = Some(r);
            break;
        }
        let st = session.status();
        assert_eq!(st.state, SessionState::Collecting);
        assert!(
            (st.progress - (i + 1) as f64 / n as f64).abs() < 1e-12,
            "{}",
            st.progress
        );
    }
    let r = done.expect("converged");
    assert_eq!(session.status().state, SessionState::Converged);
    assert_eq!(session.status().progress, 1.0);
    assert!((r.world_from_rig.translation - rig.world_from_rig_true.translation).norm() < 1e-9);
    assert_eq!(session.result(), Some(&r));
}

#[test]
fn noisy_data_runs_until_the_standard_errors_meet_the_targets() {
    let mut rig = SimRig::lab(15);
    rig.noise = PoseNoise {
        flip_probability: 0.0,
        ..PoseNoise::typical()
    };
    rig.config.sample_count = 400;
    rig.config.convergence.target_position_std_error_mm = 2.0;
    rig.config.convergence.target_yaw_std_error_deg = 0.2;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    let mut converged_at = None;
    for i in 0..400 {
        if let Some(r) = feed(&mut s, &mut rig, i) {
            assert!(r.quality.position_std_error_mm.unwrap() <= 2.0);
            assert!(r.quality.yaw_std_error_deg.unwrap() <= 0.2);
            assert_eq!(s.state(), SessionState::Converged);
            assert!(!r.quality.warnings.precision_not_reached);
            converged_at = Some(i + 1);
            break;
        }
    }
    let n = converged_at.expect("converged");
    assert!(
        n > rig.config.convergence.min_samples && n < 400,
        "converged after {n}"
    );
    let st = s.status();
    assert!(st.position_std_error_mm.unwrap() <= 2.0);
}

#[test]
fn cancel_keeps_the_last_result_and_timeout_fails_with_a_reason() {
    let mut rig = SimRig::lab(6);
    rig.config.sample_count = 3;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    for i in 0..3 {
        feed(&mut s, &mut rig, i);
    }
    let first = *s.result().unwrap();
    s.begin().unwrap();
    feed(&mut s, &mut rig, 3);
    s.cancel();
    assert_eq!(s.status().state, SessionState::Cancelled);
    assert_eq!(
        s.result(),
        Some(&first),
        "a cancel keeps the published result"
    );
    // Observations after a cancel are counted but not used.
    let before = s.status().samples_collected;
    let f = rig.frame(4, 0);
    s.feed_observation(
        f.timestamp_us,
        f.camera_from_table_marker,
        f.camera_from_head_marker,
    )
    .unwrap();
    assert_eq!(s.status().samples_collected, before);

    // Only frames without the head marker for longer than the timeout.
    s.begin().unwrap();
    let timeout = rig.config.convergence.timeout_us;
    let mut t = 10_000_000;
    let mut hinted = false;
    while s.status().state == SessionState::Collecting {
        s.reject_frame(t, Rejection::HeadMarkerNotSeen);
        hinted |= s.status().hint == Some(Hint::ShowMarkers);
        t += 33_333;
        assert!(t < 10_000_000 + 2 * timeout, "never timed out");
    }
    assert!(hinted, "the host was told to show the markers");
    let st = s.status();
    assert_eq!(st.state, SessionState::Failed);
    assert_eq!(st.hint, None);
    assert_eq!(st.failure_reason, Some(FailureReason::MarkersNotSeen));
    assert!(st.failure.unwrap().contains("head marker"));
    assert!(t - 10_000_000 > timeout);
    assert_eq!(
        s.result(),
        Some(&first),
        "a failure keeps the published result"
    );
}

#[test]
fn every_gate_counts_its_reason() {
    let mut rig = SimRig::lab(9);
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    let f = rig.frame(0, 0);
    s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
        .unwrap();
    let good = |p: Pose| ObservedPose {
        best: p,
        alternative: None,
        reprojection_error_px: 0.1,
        alternative_reprojection_error_px: f64::INFINITY,
        width_px: 60.0,
        ambiguous: false,
        noise: None,
        alternative_noise: None,
    };
    let (table, head) = (
        good(f.camera_from_table_marker),
        good(f.camera_from_head_marker),
    );
    let ts = f.timestamp_us;
    s.feed_marker_poses(
        ts,
        ObservedPose {
            reprojection_error_px: 3.0,
            ..table
        },
        head,
    )
    .unwrap();
    s.feed_marker_poses(
        ts,
        table,
        ObservedPose {
            width_px: 8.0,
            ..head
        },
    )
    .unwrap();
    let mut strict = rig.config.clone();
    strict.gates.reject_ambiguous = true;
    s.cancel();
    s.set_config(strict).unwrap();
    s.begin().unwrap();
    s.feed_marker_poses(
        ts,
        table,
        ObservedPose {
            ambiguous: true,
            ..head
        },
    )
    .unwrap();
    let r = s.status().rejected;
    assert_eq!(
        (r.reprojection_error, r.marker_too_small, r.ambiguous),
        (0, 0, 1),
        "counts reset by begin"
    );
    // A head turning at 90°/s between two VR poses 11 ms apart.
    let base = rig.rig_from_center_eye(0.0);
    let turned = Pose::new(
        base.rotation * yaw_rotation(1f64.to_radians()),
        base.translation,
    );
    s.feed_vr_pose(ts + 11_111, f.world_from_rig, turned)
        .unwrap();
    s.feed_marker_poses(ts + 11_111, table, head).unwrap();
    assert_eq!(s.status().rejected.head_moving, 1);
    // Before the first buffered VR pose: no VR pose.
    s.feed_marker_poses(ts - 1_000_000, table, head).unwrap();
    assert_eq!(s.status().samples_without_vr_pose, 1);
    s.reject_frame(ts, Rejection::TableMarkerNotSeen);
    s.reject_frame(ts, Rejection::DuplicateId);
    let r = s.status().rejected;
    assert_eq!((r.table_marker_not_seen, r.duplicate_id), (1, 1));
    assert_eq!(s.status().samples_collected, 0);
}

#[test]
fn latency_offset_pairs_frames_with_the_pose_at_capture() {
    // Frames stamped 80 ms after capture while the head sways: with the offset
    // configured the calibration is exact, without it it is not.
    let run = |latency_us: i64| {
        let mut rig = SimRig::lab(21);
        rig.head.sway_m = 0.05;
        rig.head.sway_rad = 3f64.to_radians();
        rig.config.camera_latency_us = latency_us;
        let mut s = CalibrationSession::new(rig.config.clone());
        s.begin().unwrap();
        let mut result = None;
        for i in 0..200 {
            let f = rig.frame(i, 0);
            // VR poses at 90 Hz up to the frame's arrival time.
            let arrival = f.timestamp_us + 80_000;
            let mut t = i as i64 * 33_333;
            while t < (i as i64 + 1) * 33_333 {
                let eye = rig.rig_from_center_eye(t as f64 * 1e-6);
                if let Some(r) = s.feed_vr_pose(t + 80_000, f.world_from_rig, eye).unwrap() {
                    result.get_or_insert(r);
                }
                t += 11_111;
            }
            let _ = t;
            if let Some(r) = s
                .feed_observation(
                    arrival + 80_000,
                    f.camera_from_table_marker,
                    f.camera_from_head_marker,
                )
                .unwrap()
            {
                result.get_or_insert(r);
            }
            if result.is_some() {
                break;
            }
        }
        let r = result.or_else(|| s.finish_now()).unwrap();
        rig.errors(&r.world_from_rig, 0.0).0
    };
    // VR timestamps were shifted by +80 ms and frames by +160 ms: the frame is 80 ms late.
    assert!(run(80_000) < 1e-6, "with the offset: {} m", run(80_000));
    assert!(
        run(0) > 1e-4,
        "without the offset the sway shows: {} m",
        run(0)
    );
}

#[test]
fn interpolates_at_and_between_pose_timestamps() {
    let mut s = CalibrationSession::new(Default::default());
    let eye = |x: f64, yaw: f64| Pose::new(yaw_rotation(yaw), Vector3::new(x, 1.6, 0.0));
    s.feed_vr_pose(1000, Pose::IDENTITY, eye(0.0, 0.0)).unwrap();
    s.feed_vr_pose(2000, Pose::IDENTITY, eye(1.0, 1.0)).unwrap();
    let at = s.vr_pose_at(1000).unwrap();
    assert_eq!(at.rig_from_center_eye, eye(0.0, 0.0));
    let mid = s.vr_pose_at(1250).unwrap();
    assert!((mid.rig_from_center_eye.translation.x - 0.25).abs() < 1e-12);
    let expected = UnitQuaternion::identity().slerp(&yaw_rotation(1.0), 0.25);
    assert!(mid.rig_from_center_eye.rotation.angle_to(&expected) < 1e-12);
    assert!(s.vr_pose_at(999).is_none());
    assert!(s.vr_pose_at(2001).is_none());
    assert!(
        s.feed_vr_pose(1500, Pose::IDENTITY, eye(0.0, 0.0)).is_err(),
        "time went backwards"
    );
    // A gap of more than 100 ms is not interpolated across.
    s.feed_vr_pose(200_000, Pose::IDENTITY, eye(0.0, 0.0))
        .unwrap();
    assert!(s.vr_pose_at(100_000).is_none());
}

#[test]
fn observations_wait_for_the_vr_pose_of_their_time() {
    let mut rig = SimRig::lab(8);
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    let f = rig.frame(10, 0);
    s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
        .unwrap();
    // Older than every buffered VR pose.
    let old = rig.frame(0, 0);
    s.feed_observation(
        old.timestamp_us,
        old.camera_from_table_marker,
        old.camera_from_head_marker,
    )
    .unwrap();
    assert_eq!(s.status().samples_without_vr_pose, 1);
    // Newer than the newest VR pose: waits for it, then pairs.
    let newer = rig.frame(11, 0);
    s.feed_observation(
        newer.timestamp_us,
        newer.camera_from_table_marker,
        newer.camera_from_head_marker,
    )
    .unwrap();
    assert_eq!(s.status().samples_collected, 0);
    s.feed_vr_pose(
        newer.timestamp_us,
        newer.world_from_rig,
        newer.rig_from_center_eye,
    )
    .unwrap();
    assert_eq!(s.status().samples_collected, 1);
    let nan = Pose::from_translation(Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(s.feed_observation(0, nan, Pose::IDENTITY).is_err());
}

#[test]
fn an_outlier_burst_does_not_move_the_result() {
    let mut clean_rig = SimRig::lab(31);
    clean_rig.noise = PoseNoise {
        flip_probability: 0.0,
        ..PoseNoise::typical()
    };
    let mut burst_rig = clean_rig.clone();
    let mut config = clean_rig.config.clone();
    config.sample_count = 60;
    config.convergence.min_samples = 60;
    // Pose-level noise of a few mm and 1.5°: loose targets, so both runs use all 60 samples.
    config.convergence.target_position_std_error_mm = 10.0;
    config.convergence.target_yaw_std_error_deg = 1.0;
    let run = |rig: &mut SimRig, burst: bool| {
        let mut s = CalibrationSession::new(config.clone());
        s.begin().unwrap();
        let mut out = None;
        for i in 0..60 {
            let mut f = rig.frame(i, 0);
            if burst && (20..26).contains(&i) {
                // Six frames in a row with the head marker flipped and 30 cm off.
                f.camera_from_head_marker = Pose::new(
                    f.camera_from_head_marker.rotation
                        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2.5),
                    f.camera_from_head_marker.translation + Vector3::new(0.3, 0.0, 0.0),
                );
            }
            s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
                .unwrap();
            if let Some(r) = s
                .feed_observation(
                    f.timestamp_us,
                    f.camera_from_table_marker,
                    f.camera_from_head_marker,
                )
                .unwrap()
            {
                out = Some(r);
            }
        }
        out.expect("converged")
    };
    let clean = run(&mut clean_rig, false);
    let burst = run(&mut burst_rig, true);
    assert!(burst.quality.samples_rejected >= 6);
    let moved = (clean.world_from_rig.translation - burst.world_from_rig.translation).norm();
    // The burst replaces 6 of 60 samples: what remains differs by noise only.
    assert!(moved < 0.003, "moved {} mm", moved * 1e3);
}

#[test]
fn a_still_head_with_an_imprecise_yaw_is_asked_to_step() {
    let mut rig = SimRig::lab(17);
    rig.noise = PoseNoise {
        flip_probability: 0.0,
        ..PoseNoise::typical()
    };
    rig.head.sway_m = 0.0;
    rig.head.sway_rad = 0.0;
    rig.config.sample_count = 40;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    let mut hints = Vec::new();
    for i in 0..39 {
        feed(&mut s, &mut rig, i);
        hints.push(s.status().hint);
    }
    // 1.5° of rotation noise: the yaw standard error stays far above 0.05°.
    assert!(hints[..10].iter().all(|h| h.is_none()), "{hints:?}");
    assert_eq!(hints[30], Some(Hint::StepTowardsCamera), "{hints:?}");
}

#[test]
fn a_one_sample_recording_has_no_standard_error_and_is_not_converged() {
    let mut rig = SimRig::lab(31);
    rig.noise = PoseNoise::typical();
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    assert_eq!(feed(&mut s, &mut rig, 0), None);
    // The recording ends after its only usable frame.
    let r = s.finish_now().expect("a result from one sample");
    let q = r.quality;
    assert_eq!(q.samples_used, 1);
    assert_eq!(q.yaw_std_error_deg, None);
    assert_eq!(q.position_std_error_mm, None);
    assert_eq!((q.yaw_ci95_deg, q.position_ci95_mm), (None, None));
    assert!(q.warnings.precision_not_reached);
    let st = s.status();
    assert_eq!(st.state, SessionState::Finished);
    assert_eq!(st.finish_reason, Some(FinishReason::EndedWithRecording));
    assert_eq!(
        (st.yaw_std_error_deg, st.position_std_error_mm),
        (None, None)
    );
    // In the JSON a missing standard error is null, not 0.
    let json = serde_json::to_value(q).unwrap();
    assert!(json["yaw_std_error_deg"].is_null(), "{json}");
    // Two samples fed from outside (no error model): still none (3 needed).
    s.begin().unwrap();
    for i in 1..3 {
        feed(&mut s, &mut rig, i);
    }
    let r = s.finish_now().unwrap();
    assert_eq!(r.quality.yaw_std_error_deg, None);
    assert_eq!(s.state(), SessionState::Finished);
}

#[test]
fn the_sample_limit_without_the_precision_is_finished_not_converged() {
    let mut rig = SimRig::lab(32);
    rig.noise = PoseNoise {
        flip_probability: 0.0,
        ..PoseNoise::typical()
    };
    rig.config.sample_count = 12;
    // Targets a noisy dozen samples cannot meet, within the acceptance factor.
    let probe = {
        let mut config = rig.config.clone();
        // The largest targets the configuration accepts: always met.
        config.convergence.target_position_std_error_mm = 1e6;
        config.convergence.target_yaw_std_error_deg = 180.0;
        config.convergence.min_samples = 12;
        let mut p = CalibrationSession::new(config);
        p.begin().unwrap();
        let mut r = rig.clone();
        for i in 0..12 {
            feed(&mut p, &mut r, i);
        }
        p.finish_now().or(p.result().copied()).unwrap().quality
    };
    rig.config.convergence.target_yaw_std_error_deg = probe.yaw_std_error_deg.unwrap() / 2.0;
    rig.config.convergence.target_position_std_error_mm =
        probe.position_std_error_mm.unwrap() / 2.0;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    let mut done = None;
    for i in 0..12 {
        done = done.or(feed(&mut s, &mut rig, i));
    }
    let r = done.expect("decided at the sample limit");
    assert!(r.quality.warnings.precision_not_reached);
    let st = s.status();
    assert_eq!(st.state, SessionState::Finished);
    assert_eq!(st.finish_reason, Some(FinishReason::SampleLimit));
    // Converged never comes with precision_not_reached.
    assert_ne!(st.state, SessionState::Converged);
}
