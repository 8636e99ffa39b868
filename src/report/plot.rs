//! Plot panels: a data range mapped onto a pixel rectangle, with a frame,
//! 1-2-5 ticks, tick labels, axis labels and a title.

use super::canvas::{Canvas, Rgb, BLACK, LIGHT_GREY};

/// A closed data interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: f64,
    pub max: f64,
}

impl Range {
    /// The smallest range holding every finite value (`None` if there is none).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Range> {
        let mut r: Option<Range> = None;
        for v in values.into_iter().filter(|v| v.is_finite()) {
            r = Some(match r {
                None => Range { min: v, max: v },
                Some(r) => Range {
                    min: r.min.min(v),
                    max: r.max.max(v),
                },
            });
        }
        r
    }

    pub fn span(&self) -> f64 {
        self.max - self.min
    }

    /// Grown by `fraction` of its span on each side, and to at least `min_span`.
    pub fn padded(&self, fraction: f64, min_span: f64) -> Range {
        let centre = 0.5 * (self.min + self.max);
        let half = (0.5 * self.span() * (1.0 + 2.0 * fraction)).max(0.5 * min_span);
        Range {
            min: centre - half,
            max: centre + half,
        }
    }

    /// Grown about its centre to `span`, if smaller.
    pub fn with_span_at_least(&self, span: f64) -> Range {
        self.padded(0.0, span)
    }
}

/// A tick step of 1, 2 or 5 × 10ⁿ giving about `target` intervals over `span`.
pub fn nice_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(1e-12);
    let magnitude = 10f64.powf(raw.log10().floor());
    let f = raw / magnitude;
    let nice = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// Decimals needed to print multiples of a 1-2-5 `step`.
pub fn decimals(step: f64) -> usize {
    (-(step.log10() + 1e-9).floor()).max(0.0) as usize
}

/// One plot: data ranges on a pixel rectangle (x0, y0)–(x1, y1), y up.
#[derive(Debug, Clone, Copy)]
pub struct Axes {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
    pub x: Range,
    pub y: Range,
}

impl Axes {
    pub fn new(rect: [f64; 4], x: Range, y: Range) -> Axes {
        Axes {
            x0: rect[0],
            y0: rect[1],
            x1: rect[2],
            y1: rect[3],
            x,
            y,
        }
    }

    /// Like [`Axes::new`], with the ranges grown so a metre is as long on both axes.
    pub fn equal_aspect(rect: [f64; 4], x: Range, y: Range) -> Axes {
        let (w, h) = (rect[2] - rect[0], rect[3] - rect[1]);
        let per_px = (x.span() / w).max(y.span() / h).max(1e-9);
        Axes::new(
            rect,
            x.with_span_at_least(per_px * w),
            y.with_span_at_least(per_px * h),
        )
    }

    /// Pixel position of data point (x, y).
    pub fn pixel_of(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.x0 + (x - self.x.min) / self.x.span() * (self.x1 - self.x0),
            self.y1 - (y - self.y.min) / self.y.span() * (self.y1 - self.y0),
        )
    }

    fn inside(&self, px: f64, py: f64) -> bool {
        px >= self.x0 && px <= self.x1 && py >= self.y0 && py <= self.y1
    }

    /// Frame, grid, ticks with labels, axis labels and title.
    pub fn draw_frame(&self, c: &mut Canvas, title: &str, x_label: &str, y_label: &str) {
        let scale = 2;
        let th = Canvas::text_height(scale);
        let x_step = nice_step(self.x.span(), 6.0);
        let y_step = nice_step(self.y.span(), 5.0);
        for (range, step, horizontal) in [(self.x, x_step, true), (self.y, y_step, false)] {
            let d = decimals(step);
            let mut k = (range.min / step).ceil() as i64;
            while (k as f64) * step <= range.max + 1e-9 * step {
                let v = k as f64 * step;
                let label = format!("{:.*}", d, if v.abs() < 0.5 * step { 0.0 } else { v });
                if horizontal {
                    let (px, _) = self.pixel_of(v, self.y.min);
                    c.line(px, self.y0, px, self.y1, LIGHT_GREY, 1.0);
                    c.line(px, self.y1, px, self.y1 + 6.0, BLACK, 1.0);
                    let w = Canvas::text_width(&label, scale);
                    c.text(px - w / 2.0, self.y1 + 10.0, &label, scale, BLACK);
                } else {
                    let (_, py) = self.pixel_of(self.x.min, v);
                    c.line(self.x0, py, self.x1, py, LIGHT_GREY, 1.0);
                    c.line(self.x0 - 6.0, py, self.x0, py, BLACK, 1.0);
                    let w = Canvas::text_width(&label, scale);
                    c.text(self.x0 - 10.0 - w, py - th / 2.0, &label, scale, BLACK);
                }
                k += 1;
            }
        }
        c.rect_outline(self.x0, self.y0, self.x1, self.y1, BLACK);
        let w = Canvas::text_width(x_label, scale);
        c.text(
            0.5 * (self.x0 + self.x1) - w / 2.0,
            self.y1 + 16.0 + th,
            x_label,
            scale,
            BLACK,
        );
        let h = Canvas::text_width(y_label, scale);
        c.text_vertical(
            self.x0 - 90.0,
            0.5 * (self.y0 + self.y1) + h / 2.0,
            y_label,
            scale,
            BLACK,
        );
        c.text(self.x0, self.y0 - th - 8.0, title, scale, BLACK);
    }

    /// A dot at a data point, if it is inside the axes.
    pub fn dot(&self, c: &mut Canvas, x: f64, y: f64, r: f64, rgb: Rgb) {
        let (px, py) = self.pixel_of(x, y);
        if self.inside(px, py) {
            c.dot(px, py, r, rgb);
        }
    }

    /// A hollow square marker.
    pub fn square(&self, c: &mut Canvas, x: f64, y: f64, half: f64, rgb: Rgb) {
        let (px, py) = self.pixel_of(x, y);
        if self.inside(px, py) {
            for k in 0..2 {
                let h = half - k as f64;
                c.rect_outline(px - h, py - h, px + h, py + h, rgb);
            }
        }
    }

    /// A line between data points, clipped to the axes rectangle.
    pub fn line(
        &self,
        c: &mut Canvas,
        a: (f64, f64),
        b: (f64, f64),
        rgb: Rgb,
        width: f64,
        dash: Option<f64>,
    ) {
        let (ax, ay) = self.pixel_of(a.0, a.1);
        let (bx, by) = self.pixel_of(b.0, b.1);
        if let Some(((ax, ay), (bx, by))) = self.clip((ax, ay), (bx, by)) {
            c.dashed_line(ax, ay, bx, by, rgb, width, dash);
        }
    }

    /// Liang–Barsky clipping of a pixel segment to the axes rectangle.
    fn clip(&self, a: (f64, f64), b: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-dx, a.0 - self.x0),
            (dx, self.x1 - a.0),
            (-dy, a.1 - self.y0),
            (dy, self.y1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if !(t0 <= t1) {
            return None;
        }
        Some((
            (a.0 + t0 * dx, a.1 + t0 * dy),
            (a.0 + t1 * dx, a.1 + t1 * dy),
        ))
    }
}

/// A legend: one row per entry, a swatch and its text; returns the height used.
pub fn legend(c: &mut Canvas, x: f64, y: f64, entries: &[(Rgb, &str)]) -> f64 {
    let scale = 2;
    let row = Canvas::text_height(scale) + 10.0;
    for (i, (rgb, text)) in entries.iter().enumerate() {
        let yy = y + i as f64 * row;
        c.dot(x + 6.0, yy + 7.0, 5.0, *rgb);
        c.text(x + 20.0, yy, text, scale, BLACK);
    }
    entries.len() as f64 * row
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_1_2_5_and_labels_have_the_right_decimals() {
        assert_eq!(nice_step(10.0, 5.0), 2.0);
        assert_eq!(nice_step(1.0, 5.0), 0.2);
        assert_eq!(nice_step(3.0, 6.0), 0.5);
        assert!((nice_step(0.07, 5.0) - 0.01).abs() < 1e-15);
        assert_eq!(decimals(2.0), 0);
        assert_eq!(decimals(0.5), 1);
        assert_eq!(decimals(0.2), 1);
        assert_eq!(decimals(0.01), 2);
    }

    #[test]
    fn equal_aspect_keeps_a_metre_the_same_length() {
        let a = Axes::equal_aspect(
            [0.0, 0.0, 400.0, 200.0],
            Range { min: 0.0, max: 1.0 },
            Range { min: 0.0, max: 1.0 },
        );
        let (x0, y0) = a.pixel_of(0.0, 0.0);
        let (x1, _) = a.pixel_of(0.5, 0.0);
        let (_, y1) = a.pixel_of(0.0, 0.5);
        assert!(((x1 - x0) - (y0 - y1)).abs() < 1e-9);
        assert_eq!(
            Range::of([f64::NAN, 2.0, -1.0]),
            Some(Range {
                min: -1.0,
                max: 2.0
            })
        );
    }
}
