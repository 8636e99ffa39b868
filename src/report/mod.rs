//! The calibration report picture (`vrparity report`): where the real and the
//! virtual head marker were, before and after the calibration, seen from above
//! and from the side, and the per-sample residuals. Drawn with plotters and a
//! bundled font (DejaVu Sans, src/report/fonts), so text keeps its case; no
//! OpenCV for the drawing (detection runs through the same
//! [`FrameProcessor`](crate::vision::FrameProcessor) as replay).

mod canvas;

pub use canvas::Canvas;

use crate::calibration::{
    resolve_ambiguities, CalibrationConfig, CalibrationResult, RejectionCounts, Sample,
};
use crate::camera::RecordedSession;
use crate::geometry::yaw_of;
use crate::pipeline::{replay, FrameCounts, ReplayOptions};
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Picture size, pixels.
pub const REPORT_WIDTH: u32 = 1600;
pub const REPORT_HEIGHT: u32 = 1100;

const REAL: RGBColor = RGBColor(0, 0, 0);
const BEFORE: RGBColor = RGBColor(215, 40, 40);
const AFTER: RGBColor = RGBColor(40, 90, 220);
const TABLE: RGBColor = RGBColor(20, 150, 60);
const CAMERA: RGBColor = RGBColor(230, 140, 0);
const GREY: RGBColor = RGBColor(150, 150, 150);
const DX: RGBColor = RGBColor(215, 40, 40);
const DY: RGBColor = RGBColor(20, 150, 60);
const DZ: RGBColor = RGBColor(40, 90, 220);

/// The family name the bundled font is registered under.
const FONT: &str = "sans-serif";

/// Registers the bundled font with plotters once (it has no system font lookup here).
fn register_font() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(
                FONT,
                FontStyle::Normal,
                include_bytes!("fonts/DejaVuSans.ttf"),
            )
            .map_err(|_| "the bundled report font is not a valid TrueType font".to_string())
        })
        .clone()
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn drawing<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    format!("drawing the report: {e}")
}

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

/// The value range of `values`, padded by `fraction` of its span on both sides
/// and at least `min_span` wide; (-1, 1) for no values.
fn padded_range(values: impl Iterator<Item = f64>, fraction: f64, min_span: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (-1.0, 1.0);
    }
    let pad = (hi - lo) * fraction;
    let (lo, hi) = (lo - pad, hi + pad);
    let mid = (lo + hi) / 2.0;
    let half = ((hi - lo) / 2.0).max(min_span / 2.0);
    (mid - half, mid + half)
}

/// Widens one of the ranges so a metre has the same length on both axes of a
/// `w` × `h` pixel plot.
fn equal_aspect(x: (f64, f64), y: (f64, f64), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let (sx, sy) = ((x.1 - x.0) / w, (y.1 - y.0) / h);
    let widen = |r: (f64, f64), span: f64| {
        let mid = (r.0 + r.1) / 2.0;
        (mid - span / 2.0, mid + span / 2.0)
    };
    if sx > sy {
        (x, widen(y, sx * h))
    } else {
        (widen(x, sy * w), y)
    }
}

/// One view of the positions: `h` and `v` pick the world axes (0 = X, 1 = Y, 2 = Z).
fn draw_view(area: &Area, p: &Positions, h: usize, v: usize, title: &str) -> Result<(), String> {
    let names = ["x (m)", "y (m)", "z (m)"];
    let all = p.all();
    let (label_x, label_y, caption) = (45u32, 70u32, 34u32);
    let (w, ht) = area.dim_in_pixel();
    let (xr, yr) = equal_aspect(
        padded_range(all.iter().map(|q| q[h]), 0.08, 0.5),
        padded_range(all.iter().map(|q| q[v]), 0.08, 0.5),
        (w.saturating_sub(label_y + 10)) as f64,
        (ht.saturating_sub(label_x + caption)) as f64,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 24))
        .margin_right(10)
        .x_label_area_size(label_x)
        .y_label_area_size(label_y)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .label_style((FONT, 15))
        .x_desc(names[h])
        .y_desc(names[v])
        .draw()
        .map_err(drawing)?;
    let pt = |q: &Vector3<f64>| (q[h], q[v]);
    for (r, b) in p.real.iter().zip(&p.before) {
        chart
            .draw_series(DashedLineSeries::new(
                [pt(r), pt(b)],
                4,
                4,
                GREY.stroke_width(1),
            ))
            .map_err(drawing)?;
    }
    if let Some((pos, dir)) = p.camera {
        chart
            .draw_series(LineSeries::new(
                [pt(&pos), pt(&(pos + dir * 0.4))],
                CAMERA.stroke_width(2),
            ))
            .map_err(drawing)?;
    }
    let square = |q: (f64, f64), c: RGBColor| {
        EmptyElement::at(q) + Rectangle::new([(-7, -7), (7, 7)], c.filled())
    };
    if let Some((pos, _)) = p.camera {
        chart
            .draw_series([square(pt(&pos), CAMERA)])
            .map_err(drawing)?;
    }
    chart
        .draw_series([square(pt(&p.table), TABLE)])
        .map_err(drawing)?;
    let dots = |qs: &[Vector3<f64>], r: i32, c: RGBColor| {
        qs.iter()
            .map(move |q| Circle::new(pt(q), r, c.filled()))
            .collect::<Vec<_>>()
    };
    chart
        .draw_series(dots(&p.before, 3, BEFORE))
        .map_err(drawing)?;
    if let Some(after) = &p.after {
        chart.draw_series(dots(after, 4, AFTER)).map_err(drawing)?;
    }
    chart.draw_series(dots(&p.real, 2, REAL)).map_err(drawing)?;
    Ok(())
}

fn draw_residuals(area: &Area, p: &Positions) -> Result<(), String> {
    let title = "Residual per sample: real − virtual (calibrated rig)";
    let Some(after) = &p.after else {
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT, 24))
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .label_style((FONT, 15))
            .x_desc("sample")
            .y_desc("mm")
            .draw()
            .map_err(drawing)?;
        chart
            .draw_series([Text::new(
                "No calibrated rig",
                (0.03, 0.9),
                (FONT, 40).into_font().color(&BEFORE),
            )])
            .map_err(drawing)?;
        return Ok(());
    };
    let d: Vec<Vector3<f64>> = p
        .real
        .iter()
        .zip(after)
        .map(|(r, a)| (r - a) * 1e3)
        .collect();
    let n = d.len();
    let reach = d.iter().map(|v| v.norm()).fold(0.0f64, f64::max).max(1.0) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 24))
        .margin_right(10)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n.max(1) as f64 - 0.5), -reach..reach)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .label_style((FONT, 15))
        .x_desc("sample")
        .y_desc("mm")
        .draw()
        .map_err(drawing)?;
    chart
        .draw_series(LineSeries::new(
            [(-0.5, 0.0), (n as f64 - 0.5, 0.0)],
            GREY.stroke_width(1),
        ))
        .map_err(drawing)?;
    for (k, colour, name) in [(0, DX, "dx"), (1, DY, "dy"), (2, DZ, "dz")] {
        chart
            .draw_series(
                LineSeries::new(d.iter().enumerate().map(|(i, v)| (i as f64, v[k])), colour)
                    .point_size(2),
            )
            .map_err(drawing)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
    }
    chart
        .draw_series(
            d.iter()
                .enumerate()
                .map(|(i, v)| Circle::new((i as f64, v.norm()), 4, BLACK.filled())),
        )
        .map_err(drawing)?
        .label("|d|")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE)
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()
        .map_err(drawing)?;
    Ok(())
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
        format!("Session {name}"),
        format!("Method {}", trace.config.method),
        format!("Frames {}, usable {}", f.frames, f.usable),
        format!(
            "Not seen: table {}, head {}",
            j.table_marker_not_seen, j.head_marker_not_seen
        ),
        format!(
            "Rejected: moving {}, no VR pose {}",
            j.head_moving, j.no_vr_pose
        ),
        format!(
            "  too small {}, reprojection {}, duplicate id {}",
            j.marker_too_small, j.reprojection_error, j.duplicate_id
        ),
        format!("Ambiguous poses {}", f.ambiguous_pose),
        format!(
            "Before: mean |real − virtual| {:.3} m",
            mean_distance(&p.real, &p.before)
        ),
    ];
    match (&trace.result, &p.after) {
        (Some(r), Some(after)) => {
            let q = &r.quality;
            lines.push(format!(
                "After: mean |real − virtual| {:.2} mm",
                mean_distance(&p.real, after) * 1e3
            ));
            lines.push(format!(
                "Samples {} used, {} rejected",
                q.samples_used, q.samples_rejected
            ));
            lines.push(format!("Residual {:.2} mm RMS", q.position_residual_rms_mm));
            lines.push(match q.position_ci95_mm {
                Some(ci) => format!("Position ±{ci:.2} mm (95 %)"),
                None => "Position: no standard error (too few samples)".into(),
            });
            lines.push(match q.yaw_ci95_deg {
                Some(ci) => format!("Yaw ±{ci:.3}° (95 %), spread {:.3}°", q.yaw_spread_deg),
                None => format!("Yaw: no standard error, spread {:.3}°", q.yaw_spread_deg),
            });
            lines.push(format!("Head motion {:.3} m", q.head_motion_m));
            let t = r.world_from_rig.translation;
            lines.push("Calibrated rig:".into());
            lines.push(format!("  position {:+.3} {:+.3} {:+.3} m", t.x, t.y, t.z));
            lines.push(format!(
                "  yaw {:+.2}°",
                yaw_of(&r.world_from_rig.rotation)
                    .map(f64::to_degrees)
                    .unwrap_or(f64::NAN)
            ));
            if let Some(s) = trace.samples.first() {
                let correction = r.world_from_rig * s.world_from_rig.inverse();
                lines.push(format!(
                    "Correction yaw {:+.2}°",
                    yaw_of(&correction.rotation)
                        .map(f64::to_degrees)
                        .unwrap_or(f64::NAN)
                ));
            }
        }
        _ => {
            lines.push("No result:".into());
            let why = trace.failure.as_deref().unwrap_or("no usable frames");
            // Wrap the reason to the text column.
            let mut line = String::new();
            for word in why.split_whitespace() {
                if line.len() + word.len() > 40 {
                    lines.push(format!("  {line}"));
                    line.clear();
                }
                if !line.is_empty() {
                    line.push(' ');
                }
                line.push_str(word);
            }
            if !line.is_empty() {
                lines.push(format!("  {line}"));
            }
        }
    }
    lines
}

/// Draws the report picture of a trace.
pub fn render_report(trace: &CalibrationTrace) -> Result<Canvas, String> {
    register_font()?;
    let mut c = Canvas::new(REPORT_WIDTH, REPORT_HEIGHT);
    let p = Positions::of(trace);
    {
        let root = BitMapBackend::with_buffer(&mut c.pixels, (REPORT_WIDTH, REPORT_HEIGHT))
            .into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        root.draw_text(
            &format!("vrparity calibration report: {}", trace.folder.display()),
            &(FONT, 30).into_font().color(&BLACK),
            (20, 14),
        )
        .map_err(drawing)?;
        draw_view(
            &root.clone().shrink((60, 70), (740, 520)),
            &p,
            0,
            2,
            "Top down (x–z)",
        )?;
        draw_view(
            &root.clone().shrink((840, 70), (740, 520)),
            &p,
            2,
            1,
            "Side (z–y)",
        )?;
        let entries = [
            (REAL, "real head marker (camera)"),
            (BEFORE, "virtual, current rig"),
            (AFTER, "virtual, calibrated rig"),
            (TABLE, "table marker"),
            (CAMERA, "camera"),
        ];
        let style = (FONT, 20).into_font().color(&BLACK);
        let mut x = 130;
        for (rgb, text) in entries {
            root.draw(&Circle::new((x, 625), 7, rgb.filled()))
                .map_err(drawing)?;
            root.draw_text(text, &style, (x + 16, 613))
                .map_err(drawing)?;
            let (w, _) = root.estimate_text_size(text, &style).map_err(drawing)?;
            x += 16 + w as i32 + 50;
        }
        draw_residuals(&root.clone().shrink((60, 670), (1030, 400)), &p)?;
        let numbers = (FONT, 18).into_font().color(&BLACK);
        let mut y = 670;
        for line in key_numbers(trace, &p) {
            root.draw_text(&line, &numbers, (1120, y))
                .map_err(drawing)?;
            y += 21;
        }
        root.present().map_err(drawing)?;
    }
    Ok(c)
}

/// Calibrates `folder` and writes its report picture to `out` (PNG).
pub fn write_report(
    folder: &Path,
    out: &Path,
    options: ReplayOptions,
) -> Result<CalibrationTrace, String> {
    let session = RecordedSession::load(folder)?;
    let trace = trace_session(&session, options)?;
    let png = render_report(&trace)?.to_png()?;
    crate::camera::recorded::write_atomic(out, &png)?;
    Ok(trace)
}
