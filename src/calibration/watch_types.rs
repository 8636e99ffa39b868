//! What the drift watch ([`super::watch`]) takes and reports: its states,
//! the kinds of change, detections, per-frame results, settings and status.

use super::change::ShiftTestConfig;
use super::ObservedPose;
use crate::geometry::Pose;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WatchState {
    /// Collecting the frames that set the baselines (a loaded calibration, or
    /// one whose samples carry no error model).
    Learning,
    /// Testing every frame.
    Watching,
    /// The alignment is off: recalibrate.
    Drifted,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriftKind {
    /// The VR runtime moved its tracking space (recenter, Guardian re-setup,
    /// tracking lost and found): the virtual head jumped, the real one did not.
    TrackingJump,
    /// The camera was moved or bumped. The alignment still holds.
    CameraMoved,
    /// The table (with its marker) was moved: the virtual table is no longer
    /// on the real one.
    TableMoved,
    /// The head residual shifted while the table marker was out of view: a
    /// tracking jump or a camera move, which the watch cannot tell apart.
    Unknown,
}

impl DriftKind {
    /// Whether the alignment is off (recalibrate) or still holds.
    pub fn breaks_alignment(self) -> bool {
        !matches!(self, DriftKind::CameraMoved)
    }
}

/// A detected change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detection {
    /// The frame (capture time) at which the watch flagged it.
    pub timestamp_us: i64,
    /// The first frame of the changed segment: the watch's estimate of when it happened.
    pub change_start_us: i64,
    pub kind: DriftKind,
    /// The estimated offset: for a tracking jump, a moved table or an unknown
    /// change the real head marker minus the virtual one (world frame); for a
    /// moved camera the table marker's shift in the camera frame.
    pub offset_mm: [f64; 3],
    pub offset_norm_mm: f64,
    pub rotation_offset_deg: f64,
    /// The test statistic (χ²₆ under no change) and its threshold.
    pub statistic: f64,
    pub threshold: f64,
    pub recalibrate: bool,
}

/// What the watch made of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WatchFrame {
    pub timestamp_us: i64,
    pub table_seen: bool,
    /// The head residual against its baseline: position (mm) and rotation (°).
    pub residual_mm: f64,
    pub residual_deg: f64,
    /// Its squared Mahalanobis distance (χ²₆ when nothing changed).
    pub mahalanobis_sq: f64,
    /// The head stream's best statistic now (A when the table is seen, else B).
    pub statistic: f64,
}

/// Frames the watch did not test, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct WatchSkips {
    /// The observation carried no error model (a pose fed from outside the detector).
    pub no_error_model: u64,
    /// The head moved faster than the calibration's gates.
    pub head_moving: u64,
    /// The head marker was seen without the table marker before a reference existed.
    pub no_table_reference: u64,
    /// The covariance was degenerate or a value not finite.
    pub degenerate: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WatchSettings {
    pub test: ShiftTestConfig,
    /// Frames (with both markers) that set the baselines when the calibration's
    /// own samples cannot.
    pub learn_frames: usize,
    /// What the per-frame model leaves out (VR jitter and drift, the marker's
    /// mount flexing): a floor under the baselines' covariance, mm and
    /// degrees. It bounds what a jump the size of the floor can score, so it
    /// costs the jumps the camera sees only through a millimetre or two
    /// across its line of sight (docs/accuracy.md measures the cost).
    pub head_floor_mm: f64,
    pub head_floor_deg: f64,
    pub table_floor_mm: f64,
    pub table_floor_deg: f64,
    /// Frames after the table stream alarmed without either head stream
    /// alarming; then the kind is decided by which head stream moved more.
    pub classify_frames: usize,
    /// The head marker's rotation variance is multiplied by this in the head
    /// streams: out of its plane the small marker's rotation error is far from
    /// Gaussian (the two planar solutions lie close), which the linearised
    /// covariance does not describe.
    pub head_rotation_inflation: f64,
    /// The same for the table marker's own rotation variance (camera frame),
    /// in the table stream and through it in stream A: seen small (the 15 cm
    /// marker at 2 m in 640×480 is 45 px), it too has a tail the linearised
    /// covariance does not describe — single-solution frames 5–8σ off.
    pub table_rotation_inflation: f64,
    /// Flag a tracking jump from stream B (the head through the reference
    /// table pose) when the table stream is still: B's noise is the head
    /// marker's alone. Off: only stream A (through each frame's table pose)
    /// flags one, as before issue 17's measurements (kept for comparison).
    pub tracking_jump_from_reference: bool,
}

impl Default for WatchSettings {
    fn default() -> Self {
        WatchSettings {
            test: ShiftTestConfig::default(),
            learn_frames: 30,
            head_floor_mm: 0.5,
            head_floor_deg: 0.05,
            table_floor_mm: 1.0,
            table_floor_deg: 0.1,
            classify_frames: 30,
            head_rotation_inflation: 9.0,
            table_rotation_inflation: 4.0,
            tracking_jump_from_reference: true,
        }
    }
}

/// The status for hosts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WatchStatus {
    pub state: WatchState,
    pub frames_tested: u64,
    pub skipped: WatchSkips,
    pub last_frame: Option<WatchFrame>,
    /// The windowed estimate of the head offset now (mm, °), once testing.
    pub current_offset_mm: Option<f64>,
    pub current_offset_deg: Option<f64>,
    /// The latest detection, and how many there were.
    pub detection: Option<Detection>,
    pub detections: u32,
}

/// One frame for the watch, paired with the VR tracking at its capture time.
#[derive(Debug, Clone, Copy)]
pub struct WatchInput {
    /// Capture time (the frame's timestamp minus the camera latency).
    pub timestamp_us: i64,
    pub rig_from_center_eye: Pose,
    /// Head speed (m/s, °/s) from the VR poses, when known.
    pub head_speed: Option<(f64, f64)>,
    pub table: Option<ObservedPose>,
    pub head: ObservedPose,
}
