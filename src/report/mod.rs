//! The calibration report picture (`vrparity report`): where the real and the
//! virtual head marker were, before and after the calibration, seen from above
//! and from the side, and the per-sample residuals. Pure Rust (no OpenCV for
//! the drawing; detection runs through the same [`FrameProcessor`] as replay).

mod canvas;
mod font;
mod plot;

pub use canvas::Canvas;

use crate::calibration::{
    resolve_ambiguities, CalibrationConfig, CalibrationResult, RejectionCounts, Sample,
};
use crate::camera::RecordedSession;
use crate::geometry::yaw_of;
use crate::pipeline::{replay, FrameCounts, ReplayOptions};
use canvas::{Rgb, BLACK, GREY, WHITE};
use nalgebra::Vector3;
use plot::{legend, Axes, Range};
use std::path::{Path, PathBuf};

/// Picture size, pixels.
pub const REPORT_WIDTH: u32 = 1600;
pub const REPORT_HEIGHT: u32 = 1100;

const REAL: Rgb = [0, 0, 0];
const BEFORE: Rgb = [215, 40, 40];
const AFTER: Rgb = [40, 90, 220];
const TABLE: Rgb = [20, 150, 60];
const CAMERA: Rgb = [230, 140, 0];
const DX: Rgb = [215, 40, 40];
const DY: Rgb = [20, 150, 60];
const DZ: Rgb = [40, 90, 220];

/// What a calibration of a recorded session saw: its samples and its outcome.
#[derive(Debug, Clone)]
pub struct CalibrationTrace {
    pub folder: PathBuf,
    pub config: CalibrationConfig,
    /// The samples of the calibration, marker-pose ambiguities resolved as
    /// the calibration resolves them.
    pub samples: Vec<Sample>,
    pub result: Option<CalibrationResult>,
    pub failure: Option<String>,
    pub frames: FrameCounts,
    /// Frames that gave no sample, by reason.
    pub rejected: RejectionCounts,
}

/// Replays `session` (the same path as `vrparity replay`), keeping the samples
/// with their marker-pose ambiguities resolved as the calibration resolves them.
pub fn trace_session(
    session: &RecordedSession,
    options: ReplayOptions,
) -> Result<CalibrationTrace, String> {
    let report = replay(session, options, |_| {})?;
    let samples = resolve_ambiguities(&report.config, &report.samples).unwrap_or(report.samples);
    Ok(CalibrationTrace {
        folder: session.folder.clone(),
        config: report.config,
        samples,
        result: report.result,
        failure: report.failure,
        frames: report.frames,
        rejected: report.status.rejected,
    })
}

/// Per-sample head-marker positions in the world, metres.
struct Positions {
    real: Vec<Vector3<f64>>,
    before: Vec<Vector3<f64>>,
    after: Option<Vec<Vector3<f64>>>,
    table: Vector3<f64>,
    /// Camera position and viewing direction, from the first sample.
    camera: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl Positions {
    fn of(trace: &CalibrationTrace) -> Positions {
        let c = &trace.config;
        let s = &trace.samples;
        let world_from_camera = s.first().map(|s| {
            let p = c.world_from_table_marker * s.camera_from_table_marker.inverse();
            (p.translation, p.rotation * Vector3::z())
        });
        Positions {
            real: s
                .iter()
                .map(|s| s.world_from_real_head_marker(c).translation)
                .collect(),
            before: s
                .iter()
                .map(|s| {
                    s.world_from_virtual_head_marker(c, &s.world_from_rig)
                        .translation
                })
                .collect(),
            after: trace.result.map(|r| {
                s.iter()
                    .map(|s| {
                        s.world_from_virtual_head_marker(c, &r.world_from_rig)
                            .translation
                    })
                    .collect()
            }),
            table: c.world_from_table_marker.translation,
            camera: world_from_camera,
        }
    }

    fn all(&self) -> Vec<Vector3<f64>> {
        let mut v: Vec<Vector3<f64>> = self.real.iter().chain(&self.before).copied().collect();
        v.extend(self.after.iter().flatten());
        v.push(self.table);
        v.extend(self.camera.map(|c| c.0));
        v
    }
}

fn mean_distance(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    if a.is_empty() {
        return f64::NAN;
    }
    a.iter().zip(b).map(|(a, b)| (a - b).norm()).sum::<f64>() / a.len() as f64
}

/// One view of the positions: `h` and `v` pick the world axes (0 = X, 1 = Y, 2 = Z).
fn draw_view(c: &mut Canvas, rect: [f64; 4], p: &Positions, h: usize, v: usize, title: &str) {
    let names = ["X (M)", "Y (M)", "Z (M)"];
    let all = p.all();
    let range = |k: usize| {
        Range::of(all.iter().map(|q| q[k]))
            .unwrap_or(Range {
                min: -1.0,
                max: 1.0,
            })
            .padded(0.08, 0.5)
    };
    let axes = Axes::equal_aspect(rect, range(h), range(v));
    axes.draw_frame(c, title, names[h], names[v]);
    let pt = |q: &Vector3<f64>| (q[h], q[v]);
    for (r, b) in p.real.iter().zip(&p.before) {
        axes.line(c, pt(r), pt(b), GREY, 1.0, Some(4.0));
    }
    if let Some((pos, dir)) = p.camera {
        axes.line(c, pt(&pos), pt(&(pos + dir * 0.4)), CAMERA, 2.0, None);
        axes.square(c, pos[h], pos[v], 7.0, CAMERA);
    }
    axes.square(c, p.table[h], p.table[v], 7.0, TABLE);
    for q in &p.before {
        axes.dot(c, q[h], q[v], 3.0, BEFORE);
    }
    for q in p.after.iter().flatten() {
        axes.dot(c, q[h], q[v], 4.0, AFTER);
    }
    for q in &p.real {
        axes.dot(c, q[h], q[v], 1.5, REAL);
    }
}

fn draw_residuals(c: &mut Canvas, rect: [f64; 4], p: &Positions) {
    let title = "RESIDUAL PER SAMPLE: REAL - VIRTUAL (CALIBRATED RIG)";
    let Some(after) = &p.after else {
        let axes = Axes::new(
            rect,
            Range { min: 0.0, max: 1.0 },
            Range { min: 0.0, max: 1.0 },
        );
        axes.draw_frame(c, title, "SAMPLE", "MM");
        c.text(
            rect[0] + 20.0,
            rect[1] + 20.0,
            "NO CALIBRATED RIG",
            3,
            BEFORE,
        );
        return;
    };
    let d: Vec<Vector3<f64>> = p
        .real
        .iter()
        .zip(after)
        .map(|(r, a)| (r - a) * 1e3)
        .collect();
    let n = d.len();
    let reach = d.iter().map(|v| v.norm()).fold(0.0f64, f64::max).max(1.0) * 1.1;
    let axes = Axes::new(
        rect,
        Range {
            min: -0.5,
            max: n.max(1) as f64 - 0.5,
        },
        Range {
            min: -reach,
            max: reach,
        },
    );
    axes.draw_frame(c, title, "SAMPLE", "MM");
    axes.line(c, (-0.5, 0.0), (n as f64 - 0.5, 0.0), GREY, 1.0, None);
    for (k, colour) in [(0, DX), (1, DY), (2, DZ)] {
        for i in 1..n {
            axes.line(
                c,
                ((i - 1) as f64, d[i - 1][k]),
                (i as f64, d[i][k]),
                colour,
                1.0,
                None,
            );
        }
        for (i, v) in d.iter().enumerate() {
            axes.dot(c, i as f64, v[k], 2.0, colour);
        }
    }
    for (i, v) in d.iter().enumerate() {
        axes.dot(c, i as f64, v.norm(), 3.5, BLACK);
    }
    c.fill_rect(
        rect[2] - 200.0,
        rect[1] + 2.0,
        rect[2] - 2.0,
        rect[1] + 120.0,
        WHITE,
    );
    legend(
        c,
        rect[2] - 190.0,
        rect[1] + 10.0,
        &[(BLACK, "|D|"), (DX, "DX"), (DY, "DY"), (DZ, "DZ")],
    );
}

fn key_numbers(trace: &CalibrationTrace, p: &Positions) -> Vec<String> {
    let f = &trace.frames;
    let j = &trace.rejected;
    let name = trace
        .folder
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| trace.folder.display().to_string());
    let mut lines = vec![
        format!("SESSION {name}"),
        format!("METHOD {}", trace.config.method),
        format!("FRAMES {}  USABLE {}", f.frames, f.usable),
        format!(
            "NOT SEEN: TABLE {}  HEAD {}",
            j.table_marker_not_seen, j.head_marker_not_seen
        ),
        format!(
            "REJECTED: MOVING {}  NO VR POSE {}",
            j.head_moving, j.no_vr_pose
        ),
        format!(
            " SMALL {}  REPROJ {}  DUP ID {}",
            j.marker_too_small, j.reprojection_error, j.duplicate_id
        ),
        format!("AMBIGUOUS POSES {}", f.ambiguous_pose),
        format!(
            "BEFORE: MEAN |REAL-VIRTUAL| {:.3} M",
            mean_distance(&p.real, &p.before)
        ),
    ];
    match (&trace.result, &p.after) {
        (Some(r), Some(after)) => {
            let q = &r.quality;
            lines.push(format!(
                "AFTER:  MEAN |REAL-VIRTUAL| {:.2} MM",
                mean_distance(&p.real, after) * 1e3
            ));
            lines.push(format!(
                "SAMPLES {} USED, {} REJECTED",
                q.samples_used, q.samples_rejected
            ));
            lines.push(format!("RESIDUAL {:.2} MM RMS", q.position_residual_rms_mm));
            lines.push(format!("POSITION SE {:.2} MM", q.position_std_error_mm));
            lines.push(format!(
                "YAW SE {:.3}°  SPREAD {:.3}°",
                q.yaw_std_error_deg, q.yaw_spread_deg
            ));
            lines.push(format!("HEAD MOTION {:.3} M", q.head_motion_m));
            let t = r.world_from_rig.translation;
            lines.push("CALIBRATED RIG:".into());
            lines.push(format!(" POS {:+.3} {:+.3} {:+.3} M", t.x, t.y, t.z));
            lines.push(format!(
                " YAW {:+.2}°",
                yaw_of(&r.world_from_rig.rotation)
                    .map(f64::to_degrees)
                    .unwrap_or(f64::NAN)
            ));
            if let Some(s) = trace.samples.first() {
                let correction = r.world_from_rig * s.world_from_rig.inverse();
                lines.push(format!(
                    "CORRECTION YAW {:+.2}°",
                    yaw_of(&correction.rotation)
                        .map(f64::to_degrees)
                        .unwrap_or(f64::NAN)
                ));
            }
        }
        _ => {
            lines.push("NO RESULT:".into());
            let why = trace.failure.as_deref().unwrap_or("no usable frames");
            // Wrap the reason to the text column.
            let mut line = String::new();
            for word in why.split_whitespace() {
                if line.len() + word.len() > 34 {
                    lines.push(format!(" {line}"));
                    line.clear();
                }
                if !line.is_empty() {
                    line.push(' ');
                }
                line.push_str(word);
            }
            if !line.is_empty() {
                lines.push(format!(" {line}"));
            }
        }
    }
    lines
}

/// Draws the report picture of a trace.
pub fn render_report(trace: &CalibrationTrace) -> Canvas {
    let mut c = Canvas::new(REPORT_WIDTH, REPORT_HEIGHT, WHITE);
    let p = Positions::of(trace);
    c.text(
        20.0,
        14.0,
        &format!("VRPARITY CALIBRATION REPORT: {}", trace.folder.display()),
        3,
        BLACK,
    );
    draw_view(
        &mut c,
        [130.0, 90.0, 780.0, 560.0],
        &p,
        0,
        2,
        "TOP DOWN (X-Z)",
    );
    draw_view(&mut c, [930.0, 90.0, 1580.0, 560.0], &p, 2, 1, "SIDE (Z-Y)");
    let legend_y = 625.0;
    let entries: [(Rgb, &str); 5] = [
        (REAL, "REAL HEAD MARKER (CAMERA)"),
        (BEFORE, "VIRTUAL, CURRENT RIG"),
        (AFTER, "VIRTUAL, CALIBRATED RIG"),
        (TABLE, "TABLE MARKER"),
        (CAMERA, "CAMERA"),
    ];
    let mut x = 130.0;
    for (rgb, text) in entries {
        legend(&mut c, x, legend_y, &[(rgb, text)]);
        x += 20.0 + Canvas::text_width(text, 2) + 40.0;
    }
    draw_residuals(&mut c, [130.0, 700.0, 1080.0, 1030.0], &p);
    let mut y = 680.0;
    for line in key_numbers(trace, &p) {
        c.text(1130.0, y, &line, 2, BLACK);
        y += 21.0;
    }
    c
}

/// Calibrates `folder` and writes its report picture to `out` (PNG).
pub fn write_report(
    folder: &Path,
    out: &Path,
    options: ReplayOptions,
) -> Result<CalibrationTrace, String> {
    let session = RecordedSession::load(folder)?;
    let trace = trace_session(&session, options)?;
    let png = render_report(&trace).to_png()?;
    crate::camera::recorded::write_atomic(out, &png)?;
    Ok(trace)
}
