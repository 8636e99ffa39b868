// Shared by the session-file targets: a valid session whose one file is
// replaced by the fuzzer's bytes, parsed as `RecordedSession::load` parses.
use vrparity::calibration::CalibrationConfig;
use vrparity::camera::recorded::{SessionInfo, ACCEL_HEADER, FRAMES_HEADER, VR_POSES_HEADER};
use vrparity::camera::{RecordedSession, SessionTexts};
use vrparity::geometry::CameraIntrinsics;
use vrparity::vision::Dictionary;

// Each target uses one variant: the others are dead code in that binary.
#[allow(dead_code)]
pub enum Replace {
    SessionJson,
    FramesCsv,
    VrPosesCsv,
    AccelCsv,
}

pub fn parse_with(which: Replace, data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return; // the readers refuse non-UTF-8 before parsing
    };
    let info = SessionInfo::new(
        CameraIntrinsics::d435i_like(64, 48),
        Dictionary::default(),
        &CalibrationConfig::default(),
    );
    let session_json = serde_json_string(&info);
    let frames = format!("{FRAMES_HEADER}\n0,frames/000000.png\n");
    let identity = "0,0,0,0,0,0,1";
    let poses = format!("{VR_POSES_HEADER}\n0,{identity},{identity}\n10,{identity},{identity}\n");
    let accel = format!("{ACCEL_HEADER}\n0,0,-9.8,0\n");
    let mut texts = SessionTexts {
        session_json: &session_json,
        frames_csv: &frames,
        vr_poses_csv: &poses,
        accel_csv: Some(&accel),
    };
    match which {
        Replace::SessionJson => texts.session_json = text,
        Replace::FramesCsv => texts.frames_csv = text,
        Replace::VrPosesCsv => texts.vr_poses_csv = text,
        Replace::AccelCsv => texts.accel_csv = Some(text),
    }
    if let Ok(session) = RecordedSession::parse("/nonexistent-fuzz-session", texts) {
        // What was accepted is within the documented bounds.
        let m = vrparity::calibration::MAX_POSITION_M;
        for p in &session.vr_poses {
            for pose in [&p.world_from_rig, &p.rig_from_center_eye] {
                assert!(pose.is_finite());
                assert!(pose.position_array().iter().all(|v| v.abs() <= m));
            }
        }
        assert!(session.frames.windows(2).all(|w| w[0].timestamp_us <= w[1].timestamp_us));
        // Frames are files: none exists here, and that is an error, not a crash.
        if !session.frames.is_empty() {
            assert!(session.load_frame(0).is_err());
        }
    }
}

fn serde_json_string(info: &SessionInfo) -> String {
    serde_json::to_string_pretty(info).expect("plain data serialises")
}
