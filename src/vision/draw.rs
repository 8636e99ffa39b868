//! Pictures for people: a detection overlay and a print-ready marker sheet.

use super::{marker_pattern, Dictionary, MarkerDetection, MarkerPose, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::{Vector2, Vector3};
use opencv::boxed_ref::BoxedRefMut;
use opencv::core::{Mat, Point, Scalar, Vec3b};
use opencv::imgproc;
use std::fmt::Write as _;

/// An 8-bit RGB image, rows top-down, tightly packed (`pixels.len() == 3·w·h`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// Encodes as an 8-bit RGB PNG.
    pub fn to_png(&self) -> Result<Vec<u8>, VisionError> {
        encode_png(
            self.width,
            self.height,
            png::ColorType::Rgb,
            &self.pixels,
            None,
        )
    }
}

fn encode_png(
    width: u32,
    height: u32,
    color: png::ColorType,
    data: &[u8],
    pixels_per_metre: Option<u32>,
) -> Result<Vec<u8>, VisionError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        if let Some(ppm) = pixels_per_metre {
            enc.set_pixel_dims(Some(png::PixelDimensions {
                xppu: ppm,
                yppu: ppm,
                unit: png::Unit::Meter,
            }));
        }
        let mut writer = enc
            .write_header()
            .map_err(|e| VisionError::InvalidInput(format!("PNG header: {e}")))?;
        writer
            .write_image_data(data)
            .map_err(|e| VisionError::InvalidInput(format!("PNG data: {e}")))?;
    }
    Ok(out)
}

/// Draws on an RGB buffer with OpenCV, sub-pixel accurate (fixed point, 4 bits).
struct Canvas {
    width: u32,
    height: u32,
    pixels: Vec<u8>,
}

const SHIFT: i32 = 4;

fn fixed(p: Vector2<f64>) -> Option<Point> {
    let s = (1 << SHIFT) as f64;
    let (x, y) = (p.x * s, p.y * s);
    // Far-off points (a projected axis behind the camera) are skipped, not clamped.
    if x.abs() < 1e8 && y.abs() < 1e8 {
        Some(Point::new(x.round() as i32, y.round() as i32))
    } else {
        None
    }
}

impl Canvas {
    fn with_mat<F>(&mut self, f: F) -> Result<(), VisionError>
    where
        F: FnOnce(&mut BoxedRefMut<'_, Mat>) -> opencv::Result<()>,
    {
        let mut mat = Mat::new_rows_cols_with_bytes_mut::<Vec3b>(
            self.height as i32,
            self.width as i32,
            &mut self.pixels,
        )
        .map_err(|e| VisionError::opencv("Mat over RGB buffer", e))?;
        f(&mut mat).map_err(|e| VisionError::opencv("imgproc drawing", e))
    }

    fn line(
        &mut self,
        a: Vector2<f64>,
        b: Vector2<f64>,
        rgb: [u8; 3],
        thickness: i32,
    ) -> Result<(), VisionError> {
        let (Some(pa), Some(pb)) = (fixed(a), fixed(b)) else {
            return Ok(());
        };
        let color = Scalar::new(rgb[0] as f64, rgb[1] as f64, rgb[2] as f64, 0.0);
        self.with_mat(|m| imgproc::line(m, pa, pb, color, thickness, imgproc::LINE_AA, SHIFT))
    }

    fn circle(&mut self, c: Vector2<f64>, radius: f64, rgb: [u8; 3]) -> Result<(), VisionError> {
        let Some(pc) = fixed(c) else { return Ok(()) };
        let color = Scalar::new(rgb[0] as f64, rgb[1] as f64, rgb[2] as f64, 0.0);
        let r = (radius * (1 << SHIFT) as f64).round() as i32;
        self.with_mat(|m| imgproc::circle(m, pc, r, color, 1, imgproc::LINE_AA, SHIFT))
    }

    fn text(
        &mut self,
        at: Vector2<f64>,
        text: &str,
        scale: f64,
        rgb: [u8; 3],
        thickness: i32,
    ) -> Result<(), VisionError> {
        if !(at.x.abs() < 1e7 && at.y.abs() < 1e7) {
            return Ok(());
        }
        let org = Point::new(at.x.round() as i32, at.y.round() as i32);
        let color = Scalar::new(rgb[0] as f64, rgb[1] as f64, rgb[2] as f64, 0.0);
        self.with_mat(|m| {
            imgproc::put_text(
                m,
                text,
                org,
                imgproc::FONT_HERSHEY_SIMPLEX,
                scale,
                color,
                thickness,
                imgproc::LINE_AA,
                false,
            )
        })
    }
}

/// The frame in colour with each detection's outline, corner 0 marked, id,
/// and — where `poses[i]` is given — the marker's Unity axes
/// (X red, Y green, Z blue into the face; half the marker size long).
/// `poses` runs parallel to `detections` and may be shorter.
pub fn draw_overlay(
    image: &GrayImage,
    detections: &[MarkerDetection],
    poses: &[Option<MarkerPose>],
    intrinsics: &CameraIntrinsics,
) -> Result<RgbImage, VisionError> {
    super::refine::check_image(image)?;
    let mut canvas = Canvas {
        width: image.width,
        height: image.height,
        pixels: image.pixels.iter().flat_map(|&g| [g, g, g]).collect(),
    };
    let thick = ((image.width.max(image.height) as f64 / 800.0).round() as i32).max(1);
    for (i, det) in detections.iter().enumerate() {
        let c = &det.corners_px;
        for k in 0..4 {
            canvas.line(c[k], c[(k + 1) % 4], [0, 255, 0], thick)?;
        }
        let side = (c[1] - c[0]).norm().max(8.0);
        canvas.circle(c[0], (side * 0.08).max(3.0), [255, 0, 255])?;
        let centre = c.iter().fold(Vector2::zeros(), |s, p| s + p) / 4.0;
        let label = match poses.get(i).copied().flatten() {
            Some(p) if p.ambiguous => format!("{} ?", det.id),
            _ => det.id.to_string(),
        };
        canvas.text(
            centre + Vector2::new(-side * 0.15, side * 0.1),
            &label,
            0.5 * thick as f64,
            [255, 64, 0],
            thick,
        )?;

        if let Some(pose) = poses.get(i).copied().flatten() {
            let len = pose.size_m / 2.0;
            let to_px = |p: Vector3<f64>| {
                intrinsics.project_unity(&pose.camera_from_marker.transform_point(&p))
            };
            let Some(origin) = to_px(Vector3::zeros()) else {
                continue;
            };
            for (axis, rgb) in [
                (Vector3::x(), [255, 0, 0]),
                (Vector3::y(), [0, 255, 0]),
                (Vector3::z(), [0, 0, 255]),
            ] {
                if let Some(end) = to_px(axis * len) {
                    canvas.line(origin, end, rgb, thick + 1)?;
                }
            }
        }
    }
    Ok(RgbImage {
        width: canvas.width,
        height: canvas.height,
        pixels: canvas.pixels,
    })
}

// ---- Marker sheet ---------------------------------------------------------

const PAGE_W_MM: f64 = 210.0;
const PAGE_H_MM: f64 = 297.0;
const MARGIN_MM: f64 = 12.0;
const GAP_MM: f64 = 6.0;
const LABEL_MM: f64 = 7.0;
const RULER_MM: f64 = 100.0;
const RULER_BLOCK_MM: f64 = 18.0;

struct SheetMarker {
    id: i32,
    /// Top-left of the black square, mm.
    x: f64,
    y: f64,
    /// Top-left of the tile (quiet zone included), mm.
    tile_x: f64,
    tile_y: f64,
    bits: Vec<bool>,
}

struct Sheet {
    width_mm: f64,
    height_mm: f64,
    size_mm: f64,
    cells: usize,
    quiet_mm: f64,
    tile_mm: f64,
    markers: Vec<SheetMarker>,
    ruler_x: f64,
    ruler_y: f64,
    dict: Dictionary,
}

fn layout(dict: Dictionary, ids: &[i32], size_mm: f64) -> Result<Sheet, VisionError> {
    if !(size_mm.is_finite() && size_mm > 0.0) {
        return Err(VisionError::InvalidInput(format!(
            "marker size {size_mm:?} mm must be a positive number"
        )));
    }
    if size_mm > 2000.0 {
        return Err(VisionError::InvalidInput(format!(
            "marker size {size_mm} mm is larger than any printer"
        )));
    }
    if ids.is_empty() {
        return Err(VisionError::InvalidInput("no marker ids to print".into()));
    }
    let cells = dict.cells();
    // At least one cell of white around the black square (the detector needs
    // it), and never under 5 mm so scissors do not eat it.
    let quiet_mm = (size_mm / cells as f64).max(5.0);
    let tile_mm = size_mm + 2.0 * quiet_mm;
    let width_mm = PAGE_W_MM
        .max(tile_mm + 2.0 * MARGIN_MM)
        .max(RULER_MM + 2.0 * MARGIN_MM + 10.0);
    let cols =
        (((width_mm - 2.0 * MARGIN_MM + GAP_MM) / (tile_mm + GAP_MM)).floor() as usize).max(1);
    let mut markers = Vec::with_capacity(ids.len());
    for (i, &id) in ids.iter().enumerate() {
        let bits = marker_pattern(dict, id)
            .map_err(VisionError::InvalidInput)?
            .bits;
        let (col, row) = (i % cols, i / cols);
        let tile_x = MARGIN_MM + col as f64 * (tile_mm + GAP_MM);
        let tile_y = MARGIN_MM + row as f64 * (tile_mm + LABEL_MM + GAP_MM);
        markers.push(SheetMarker {
            id,
            x: tile_x + quiet_mm,
            y: tile_y + quiet_mm,
            tile_x,
            tile_y,
            bits,
        });
    }
    let rows = ids.len().div_ceil(cols);
    let content_h = MARGIN_MM + rows as f64 * (tile_mm + LABEL_MM + GAP_MM);
    let height_mm = PAGE_H_MM.max(content_h + RULER_BLOCK_MM + MARGIN_MM);
    Ok(Sheet {
        width_mm,
        height_mm,
        size_mm,
        cells,
        quiet_mm,
        tile_mm,
        markers,
        ruler_x: MARGIN_MM + 5.0,
        ruler_y: height_mm - MARGIN_MM - 6.0,
        dict,
    })
}

impl Sheet {
    fn label(&self, m: &SheetMarker) -> String {
        format!("{} id {} · {} mm", self.dict, m.id, fmt_mm(self.size_mm))
    }

    /// Horizontal runs of black cells per row: (row, first col, length).
    fn black_runs(&self, bits: &[bool]) -> Vec<(usize, usize, usize)> {
        let n = self.cells;
        let mut runs = Vec::new();
        for r in 0..n {
            let mut c = 0;
            while c < n {
                if !bits[r * n + c] {
                    let start = c;
                    while c < n && !bits[r * n + c] {
                        c += 1;
                    }
                    runs.push((r, start, c - start));
                } else {
                    c += 1;
                }
            }
        }
        runs
    }

    /// Ruler ticks: (x offset mm, tick length mm, label).
    fn ticks() -> impl Iterator<Item = (f64, f64, Option<String>)> {
        (0..=RULER_MM as i32).map(|mm| {
            let (len, label) = if mm % 10 == 0 {
                (5.0, Some((mm / 10).to_string()))
            } else if mm % 5 == 0 {
                (3.5, None)
            } else {
                (2.0, None)
            };
            (mm as f64, len, label)
        })
    }
}

fn fmt_mm(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A print-ready sheet of markers at true scale: an SVG in millimetre units,
/// each marker with its white quiet zone, a dashed cut outline, its id and
/// dictionary, and a 100 mm ruler with mm ticks to check the printer's scaling
/// (print at 100 %, "actual size").
pub fn marker_sheet_svg(
    dict: Dictionary,
    ids: &[i32],
    size_mm: f64,
) -> Result<String, VisionError> {
    let sheet = layout(dict, ids, size_mm)?;
    let (w, h) = (sheet.width_mm, sheet.height_mm);
    let cell = sheet.size_mm / sheet.cells as f64;
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}mm" height="{}mm" viewBox="0 0 {} {}">"#,
        fmt_mm(w),
        fmt_mm(h),
        fmt_mm(w),
        fmt_mm(h)
    );
    let _ = writeln!(
        s,
        r#"<title>vrparity markers {dict}, {} mm</title>"#,
        fmt_mm(size_mm)
    );
    let _ = writeln!(
        s,
        r#"<rect x="0" y="0" width="{}" height="{}" fill="white"/>"#,
        fmt_mm(w),
        fmt_mm(h)
    );
    for m in &sheet.markers {
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{t}" height="{t}" fill="none" stroke="#bbbbbb" stroke-width="0.2" stroke-dasharray="1 1"/>"##,
            fmt_mm(m.tile_x),
            fmt_mm(m.tile_y),
            t = fmt_mm(sheet.tile_mm)
        );
        let _ = writeln!(s, r#"<g fill="black" shape-rendering="crispEdges">"#);
        for (r, c, len) in sheet.black_runs(&m.bits) {
            // Runs overlap their neighbours below by nothing: exact cell edges,
            // so the outer square's edges are exactly size_mm apart.
            let _ = writeln!(
                s,
                r#"<rect x="{}" y="{}" width="{}" height="{}"/>"#,
                fmt_mm(m.x + c as f64 * cell),
                fmt_mm(m.y + r as f64 * cell),
                fmt_mm(len as f64 * cell),
                fmt_mm(cell)
            );
        }
        let _ = writeln!(s, "</g>");
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-family="sans-serif" font-size="3.5" fill="black">{}</text>"#,
            fmt_mm(m.tile_x),
            fmt_mm(m.tile_y + sheet.tile_mm + 4.5),
            sheet.label(m)
        );
    }
    // The ruler.
    let (rx, ry) = (sheet.ruler_x, sheet.ruler_y);
    let _ = writeln!(s, r#"<g stroke="black" stroke-width="0.2" fill="none">"#);
    let _ = writeln!(
        s,
        r#"<line x1="{}" y1="{}" x2="{}" y2="{}"/>"#,
        fmt_mm(rx),
        fmt_mm(ry),
        fmt_mm(rx + RULER_MM),
        fmt_mm(ry)
    );
    for (x, len, _) in Sheet::ticks() {
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}"/>"#,
            fmt_mm(rx + x),
            fmt_mm(ry),
            fmt_mm(rx + x),
            fmt_mm(ry - len)
        );
    }
    let _ = writeln!(s, "</g>");
    for (x, _, label) in Sheet::ticks() {
        if let Some(label) = label {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" font-family="sans-serif" font-size="2.5" text-anchor="middle">{label}</text>"#,
                fmt_mm(rx + x),
                fmt_mm(ry - 6.0)
            );
        }
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" font-family="sans-serif" font-size="3">100 mm (cm numbered): measure it; print at 100 % / actual size. Black square edge = {} mm.</text>"#,
        fmt_mm(rx),
        fmt_mm(ry + 5.0),
        fmt_mm(size_mm)
    );
    let _ = writeln!(s, "</svg>");
    Ok(s)
}

/// Dots per inch of [`marker_sheet_png`].
pub const SHEET_DPI: f64 = 300.0;

/// The same sheet as [`marker_sheet_svg`], as an 8-bit grey PNG at 300 dpi
/// (the resolution is also stored in the PNG's pHYs chunk). Cell edges are
/// placed to the nearest 1/300 inch (0.085 mm).
pub fn marker_sheet_png(
    dict: Dictionary,
    ids: &[i32],
    size_mm: f64,
) -> Result<Vec<u8>, VisionError> {
    let sheet = layout(dict, ids, size_mm)?;
    let px_per_mm = SHEET_DPI / 25.4;
    let width = (sheet.width_mm * px_per_mm).round() as u32;
    let height = (sheet.height_mm * px_per_mm).round() as u32;
    let mut grey = vec![255u8; width as usize * height as usize];
    // A pixel is black when its centre lies in a black rectangle [x0, x1) × [y0, y1) (mm).
    let mut fill = |x0: f64, y0: f64, x1: f64, y1: f64, v: u8| {
        let to_px = |mm: f64, max: u32| ((mm * px_per_mm - 0.5).ceil().max(0.0) as u32).min(max);
        let (c0, c1) = (to_px(x0, width), to_px(x1, width));
        let (r0, r1) = (to_px(y0, height), to_px(y1, height));
        for r in r0..r1 {
            let row = r as usize * width as usize;
            grey[row + c0 as usize..row + c1 as usize].fill(v);
        }
    };
    let cell = sheet.size_mm / sheet.cells as f64;
    for m in &sheet.markers {
        for (r, c, len) in sheet.black_runs(&m.bits) {
            let x0 = m.x + c as f64 * cell;
            let y0 = m.y + r as f64 * cell;
            fill(x0, y0, x0 + len as f64 * cell, y0 + cell, 0);
        }
        // Dashed cut outline, 1 mm dashes.
        let t = sheet.tile_mm;
        let (tx, ty) = (m.tile_x, m.tile_y);
        let mut d = 0.0;
        while d < t {
            let e = (d + 1.0).min(t);
            fill(tx + d, ty - 0.1, tx + e, ty + 0.1, 180);
            fill(tx + d, ty + t - 0.1, tx + e, ty + t + 0.1, 180);
            fill(tx - 0.1, ty + d, tx + 0.1, ty + e, 180);
            fill(tx + t - 0.1, ty + d, tx + t + 0.1, ty + e, 180);
            d += 2.0;
        }
    }
    let (rx, ry) = (sheet.ruler_x, sheet.ruler_y);
    fill(rx - 0.1, ry - 0.1, rx + RULER_MM + 0.1, ry + 0.1, 0);
    for (x, len, _) in Sheet::ticks() {
        fill(rx + x - 0.1, ry - len, rx + x + 0.1, ry + 0.1, 0);
    }
    // Text with OpenCV's Hershey font, on a Mat over the same buffer.
    {
        let mut mat =
            Mat::new_rows_cols_with_bytes_mut::<u8>(height as i32, width as i32, &mut grey)
                .map_err(|e| VisionError::opencv("Mat over sheet buffer", e))?;
        let mm = |v: f64| (v * px_per_mm).round() as i32;
        let black = Scalar::all(0.0);
        let mut put = |text: &str, x: f64, y: f64, height_mm: f64| -> Result<(), VisionError> {
            // Hershey simplex capitals are ~22 units tall at scale 1 (≈ 22 px).
            let scale = height_mm * px_per_mm / 22.0;
            imgproc::put_text(
                &mut mat,
                text,
                Point::new(mm(x), mm(y)),
                imgproc::FONT_HERSHEY_SIMPLEX,
                scale,
                black,
                ((scale * 1.5).round() as i32).max(1),
                imgproc::LINE_AA,
                false,
            )
            .map_err(|e| VisionError::opencv("put_text", e))
        };
        for m in &sheet.markers {
            put(
                &sheet.label(m).replace('·', "-"),
                m.tile_x,
                m.tile_y + sheet.tile_mm + 4.5,
                2.5,
            )?;
        }
        for (x, _, label) in Sheet::ticks() {
            if let Some(label) = label {
                put(&label, rx + x - 0.8, ry - 6.0, 2.0)?;
            }
        }
        put(
            &format!(
                "100 mm: measure it; print at 100 % / actual size. Black square edge = {} mm.",
                fmt_mm(sheet.size_mm)
            ),
            rx,
            ry + 5.0,
            2.2,
        )?;
    }
    let _ = sheet.quiet_mm;
    encode_png(
        width,
        height,
        png::ColorType::Grayscale,
        &grey,
        Some((SHEET_DPI / 0.0254).round() as u32),
    )
}
