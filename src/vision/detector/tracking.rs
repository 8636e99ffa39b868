//! Tracking: the markers of the last frame, the regions searched around them,
//! and the quad geometry both use.

use super::{Detector, MarkerDetection};
use nalgebra::Vector2;
use opencv::core::Rect;

/// A marker followed from frame to frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Track {
    /// Where it was last found.
    pub(super) last: MarkerDetection,
    /// Frames since then in which neither its region nor a full search found it.
    pub(super) missed: u32,
    /// This frame's region search found an undecoded square where the marker
    /// was (same place, same size): it has not moved away, its code just
    /// did not decode (a small marker at the limit of OpenCV's decoder).
    pub(super) square_seen: bool,
}

/// How many frames a tracked marker that neither its region nor a full
/// search found (occluded, or at the edge of what OpenCV decodes) is still
/// looked for in its region before it is forgotten.
pub(super) const MISSED_FRAMES_KEPT: u32 = 15;

impl Detector {
    /// One rectangle per tracked marker, grown for motion, clipped to the
    /// image, overlapping ones merged (so no marker is found twice).
    pub(super) fn regions_of_interest(&mut self, w: i32, h: i32) {
        self.rois.clear();
        for t in &self.tracks {
            let t = &t.last;
            let m = roi_margin(t);
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for c in &t.corners_px {
                x0 = x0.min(c.x - m);
                y0 = y0.min(c.y - m);
                x1 = x1.max(c.x + m);
                y1 = y1.max(c.y + m);
            }
            let x0 = (x0.floor().max(0.0) as i32).min(w - 1);
            let y0 = (y0.floor().max(0.0) as i32).min(h - 1);
            let x1 = (x1.ceil().min(w as f64) as i32).max(x0 + 1);
            let y1 = (y1.ceil().min(h as f64) as i32).max(y0 + 1);
            let cell_px = longest_side(t) / self.dictionary.cells() as f64;
            self.rois
                .push((Rect::new(x0, y0, x1 - x0, y1 - y0), cell_px));
        }
        // Merge until no two overlap (a handful of rectangles).
        let mut merged = true;
        while merged {
            merged = false;
            'outer: for i in 0..self.rois.len() {
                for j in i + 1..self.rois.len() {
                    let ((a, ca), (b, cb)) = (self.rois[i], self.rois[j]);
                    if a.x < b.x + b.width
                        && b.x < a.x + a.width
                        && a.y < b.y + b.height
                        && b.y < a.y + a.height
                    {
                        let x0 = a.x.min(b.x);
                        let y0 = a.y.min(b.y);
                        let x1 = (a.x + a.width).max(b.x + b.width);
                        let y1 = (a.y + a.height).max(b.y + b.height);
                        self.rois[i] = (Rect::new(x0, y0, x1 - x0, y1 - y0), ca.min(cb));
                        self.rois.swap_remove(j);
                        merged = true;
                        break 'outer;
                    }
                }
            }
        }
    }
}

impl Track {
    /// `d` is this marker: same id, centre within the reach of its region.
    pub(super) fn matches(&self, d: &MarkerDetection) -> bool {
        let reach = roi_margin(&self.last) + 0.5 * longest_side(&self.last);
        d.id == self.last.id && (centre(d) - centre(&self.last)).norm() <= reach
    }
}

pub(super) fn centre(d: &MarkerDetection) -> Vector2<f64> {
    d.corners_px.iter().sum::<Vector2<f64>>() / 4.0
}

pub(super) fn longest_side(d: &MarkerDetection) -> f64 {
    (0..4)
        .map(|k| (d.corners_px[(k + 1) % 4] - d.corners_px[k]).norm())
        .fold(0.0, f64::max)
}

/// How far a tracked marker's region reaches beyond its corners, px: half a
/// side for motion and the white quiet zone (the 30 px head marker at
/// 1280x720 moves ~12 px between frames at 1 m/s), plus half of OpenCV's
/// largest threshold window (23 px) and its border distance, so that the
/// marker's surroundings threshold as in the whole image. Larger motion is a
/// lost track: a full search of that frame.
pub(super) fn roi_margin(t: &MarkerDetection) -> f64 {
    0.5 * longest_side(t) + 20.0
}

/// Threshold window per marker cell for [`Detector::set_region_windows_from_cells`]:
/// about three cells puts black and white cells in every window (measured
/// on the rendered lab: 2 and 4 decode the small head marker less often).
pub const REGION_WINDOW_PER_CELL: f64 = 3.0;

/// The odd adaptive-threshold window for markers whose smallest cell is
/// `cell_px`, within OpenCV's usual 3 to 23 px.
pub(super) fn region_window_px(cell_px: f64) -> i32 {
    let win = (REGION_WINDOW_PER_CELL * cell_px).round();
    if !(win >= 3.0) {
        return 3;
    }
    (win.min(23.0) as i32 | 1).min(23)
}

#[cfg(test)]
mod tests {
    use super::region_window_px;

    #[test]
    fn region_windows_are_odd_three_cells_within_opencvs_range() {
        // 8 cm head marker at 640x480 (~1.9 px cells), table marker (~4.5 px).
        assert_eq!(region_window_px(1.9), 7);
        assert_eq!(region_window_px(4.5), 15);
        for cell in [
            0.0,
            0.4,
            1.0,
            2.2,
            3.0,
            6.0,
            7.6,
            50.0,
            f64::INFINITY,
            f64::NAN,
        ] {
            let w = region_window_px(cell);
            assert!(
                w % 2 == 1 && (3..=23).contains(&w),
                "cell {cell} px: window {w}"
            );
        }
        assert_eq!(region_window_px(f64::NAN), 3);
        assert_eq!(region_window_px(100.0), 23);
    }
}
