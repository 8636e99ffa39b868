//! A small RGB canvas: lines, dots, rectangles and bitmap text, pure Rust.

use super::font::{glyph, ADVANCE, GLYPH_H};

pub type Rgb = [u8; 3];

pub const WHITE: Rgb = [255, 255, 255];
pub const BLACK: Rgb = [0, 0, 0];
pub const GREY: Rgb = [150, 150, 150];
pub const LIGHT_GREY: Rgb = [225, 225, 225];

/// An 8-bit RGB picture, rows top-down, tightly packed (`pixels.len() == 3·w·h`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: Rgb) -> Self {
        let n = width as usize * height as usize;
        let mut pixels = Vec::with_capacity(3 * n);
        for _ in 0..n {
            pixels.extend_from_slice(&background);
        }
        Canvas {
            width,
            height,
            pixels,
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> Option<Rgb> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Some([self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]])
    }

    /// Sets one pixel; outside the canvas (or NaN) is ignored.
    pub fn put(&mut self, x: f64, y: f64, rgb: Rgb) {
        if !(x >= 0.0 && y >= 0.0 && x < self.width as f64 && y < self.height as f64) {
            return;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        self.pixels[i..i + 3].copy_from_slice(&rgb);
    }

    /// Fills [x0, x1) × [y0, y1), clipped to the canvas.
    pub fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, rgb: Rgb) {
        let (w, h) = (self.width as f64, self.height as f64);
        let clamp_x = |v: f64| v.round().clamp(0.0, w) as u32;
        let clamp_y = |v: f64| v.round().clamp(0.0, h) as u32;
        for y in clamp_y(y0)..clamp_y(y1) {
            for x in clamp_x(x0)..clamp_x(x1) {
                self.put(x as f64, y as f64, rgb);
            }
        }
    }

    pub fn rect_outline(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, rgb: Rgb) {
        self.line(x0, y0, x1, y0, rgb, 1.0);
        self.line(x1, y0, x1, y1, rgb, 1.0);
        self.line(x1, y1, x0, y1, rgb, 1.0);
        self.line(x0, y1, x0, y0, rgb, 1.0);
    }

    /// A disk of radius `r` around (x, y).
    pub fn dot(&mut self, x: f64, y: f64, r: f64, rgb: Rgb) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let reach = r.ceil() as i64;
        let (cx, cy) = (x.floor() as i64, y.floor() as i64);
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (px, py) = ((cx + dx) as f64 + 0.5, (cy + dy) as f64 + 0.5);
                if (px - x).powi(2) + (py - y).powi(2) <= r * r + 0.25 {
                    self.put(px, py, rgb);
                }
            }
        }
    }

    /// A line of the given width (a disk stamped every half pixel along it).
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, rgb: Rgb, width: f64) {
        self.dashed_line(x0, y0, x1, y1, rgb, width, None);
    }

    /// Like [`Self::line`], drawn `dash` px on, `dash` px off when given.
    #[allow(clippy::too_many_arguments)]
    pub fn dashed_line(
        &mut self,
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
        rgb: Rgb,
        width: f64,
        dash: Option<f64>,
    ) {
        let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
        // Far-off or non-finite lines (a point outside every range) are skipped.
        if !(len.is_finite() && len < 1e5) {
            return;
        }
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        let r = (width / 2.0).max(0.5);
        for k in 0..=steps {
            let s = k as f64 / steps as f64;
            if let Some(d) = dash {
                if ((s * len / d) as usize) % 2 == 1 {
                    continue;
                }
            }
            let (x, y) = (x0 + (x1 - x0) * s, y0 + (y1 - y0) * s);
            if width <= 1.0 {
                self.put(x, y, rgb);
            } else {
                self.dot(x, y, r, rgb);
            }
        }
    }

    /// Text with its top-left corner at (x, y), each font pixel `scale` px.
    pub fn text(&mut self, x: f64, y: f64, text: &str, scale: usize, rgb: Rgb) {
        let s = scale as f64;
        for (i, c) in text.chars().enumerate() {
            let gx = x + (i * ADVANCE) as f64 * s;
            for (row, bits) in glyph(c).iter().enumerate() {
                for (col, b) in bits.chars().enumerate() {
                    if b == '#' {
                        let px = gx + col as f64 * s;
                        let py = y + row as f64 * s;
                        self.fill_rect(px, py, px + s, py + s, rgb);
                    }
                }
            }
        }
    }

    /// Width in pixels of `text` at `scale`.
    pub fn text_width(text: &str, scale: usize) -> f64 {
        (text.chars().count() * ADVANCE * scale) as f64 - scale as f64
    }

    pub fn text_height(scale: usize) -> f64 {
        (GLYPH_H * scale) as f64
    }

    /// Text turned 90° anticlockwise (reading bottom to top), its glyphs'
    /// top-left at (x, y) = left edge, bottom end of the text.
    pub fn text_vertical(&mut self, x: f64, y: f64, text: &str, scale: usize, rgb: Rgb) {
        let s = scale as f64;
        for (i, c) in text.chars().enumerate() {
            let gy = y - (i * ADVANCE) as f64 * s;
            for (row, bits) in glyph(c).iter().enumerate() {
                for (col, b) in bits.chars().enumerate() {
                    if b == '#' {
                        let px = x + row as f64 * s;
                        let py = gy - (col + 1) as f64 * s;
                        self.fill_rect(px, py, px + s, py + s, rgb);
                    }
                }
            }
        }
    }

    /// Encodes as an 8-bit RGB PNG.
    pub fn to_png(&self) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc.write_header().map_err(|e| format!("PNG header: {e}"))?;
            writer
                .write_image_data(&self.pixels)
                .map_err(|e| format!("PNG data: {e}"))?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_inside_and_clips_outside() {
        let mut c = Canvas::new(20, 10, WHITE);
        c.line(-5.0, 5.0, 30.0, 5.0, BLACK, 1.0);
        assert_eq!(c.pixel(0, 5), Some(BLACK));
        assert_eq!(c.pixel(19, 5), Some(BLACK));
        assert_eq!(c.pixel(10, 2), Some(WHITE));
        c.dot(f64::NAN, 1.0, 3.0, BLACK);
        c.line(0.0, 0.0, 1e9, 1e9, BLACK, 2.0);
        assert_eq!(c.pixel(3, 3), Some(WHITE));
        c.text(1.0, 1.0, "1", 1, BLACK);
        // '1' has ink in its centre column, top row at x = 1 + 2.
        assert_eq!(c.pixel(3, 1), Some(BLACK));
        assert_eq!(c.pixel(1, 1), Some(WHITE));
        assert_eq!(Canvas::text_width("AB", 2), 22.0);
    }
}
