//! The calibration session: pairing observations with interpolated VR poses.

use nalgebra::{UnitQuaternion, Vector3};
use vrparity::calibration::{CalibrationSession, SessionState};
use vrparity::geometry::{yaw_rotation, Pose};
use vrparity::synth::rig::SimRig;

#[test]
fn collects_then_converges_to_the_truth() {
    let mut rig = SimRig::lab(5);
    let mut session = CalibrationSession::new(rig.config.clone());
    assert_eq!(session.status().state, SessionState::Idle);
    session.begin().unwrap();
    assert!(session.begin().is_err(), "begin while collecting is Busy");
    let n = rig.config.sample_count;
    let mut done = None;
    for i in 0..n + 5 {
        let f = rig.frame(i, 0);
        // VR pose first (the camera frame is older than the newest VR pose), then the observation.
        session
            .feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .unwrap();
        if let Some(r) = session
            .feed_observation(
                f.timestamp_us,
                f.camera_from_table_marker,
                f.camera_from_head_marker,
            )
            .unwrap()
        {
            assert_eq!(i + 1, n);
            done = Some(r);
        }
        if i + 1 < n {
            let st = session.status();
            assert_eq!(st.state, SessionState::Collecting);
            assert!((st.progress - (i + 1) as f64 / n as f64).abs() < 1e-12);
        }
    }
    let r = done.expect("converged");
    assert_eq!(session.status().state, SessionState::Converged);
    assert_eq!(session.status().progress, 1.0);
    assert!((r.world_from_rig.translation - rig.world_from_rig_true.translation).norm() < 1e-9);
    assert_eq!(session.result(), Some(&r));
}

#[test]
fn cancel_keeps_the_last_result() {
    let mut rig = SimRig::lab(6);
    rig.config.sample_count = 3;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    for i in 0..3 {
        let f = rig.frame(i, 0);
        s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .unwrap();
        s.feed_observation(
            f.timestamp_us,
            f.camera_from_table_marker,
            f.camera_from_head_marker,
        )
        .unwrap();
    }
    let first = *s.result().unwrap();
    s.begin().unwrap();
    let f = rig.frame(3, 0);
    s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
        .unwrap();
    s.feed_observation(
        f.timestamp_us,
        f.camera_from_table_marker,
        f.camera_from_head_marker,
    )
    .unwrap();
    s.cancel();
    assert_eq!(s.status().state, SessionState::Cancelled);
    assert_eq!(s.result(), Some(&first));
    // Observations after a cancel are counted but not used.
    let before = s.status().samples_collected;
    s.feed_observation(
        f.timestamp_us,
        f.camera_from_table_marker,
        f.camera_from_head_marker,
    )
    .unwrap();
    assert_eq!(s.status().samples_collected, before);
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
fn observations_outside_the_vr_span_give_no_sample() {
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
