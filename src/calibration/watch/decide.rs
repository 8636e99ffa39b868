//! The watch's decision (issue 17): which streams alarm says what happened
//! (the table in the module documentation of [`super`]).

use super::super::change::ShiftEstimate;
use super::{apply, norms, Detection, DriftKind, DriftWatch, WatchState};

impl DriftWatch {
    /// The decision table of the module documentation.
    pub(super) fn decide(&mut self, timestamp_us: i64, table_seen: bool) -> Option<Detection> {
        let threshold = self.threshold();
        let armed = self.armed.as_mut()?;
        let a = armed.head_a.alarm();
        let b = armed.head_b.alarm();
        let t = armed.table.alarm();
        if t.is_some() {
            *armed.table_alarm_frames.get_or_insert(0) += 1;
        } else {
            armed.table_alarm_frames = None;
        }
        let table_moved = t.is_some() || armed.table_alarm_frames.is_some();
        // B alone is trusted for a fresh step only (its best segment at most
        // twice the shortest, where a jump is decided): over longer segments
        // its statistic is ruled by the baseline's own uncertainty, which the
        // Gaussian model understates for the small head marker's out-of-plane
        // rotation (measured: docs/accuracy.md). A covers the slow cases.
        let b_fresh = b.is_some()
            && armed
                .head_b
                .best()
                .is_some_and(|e| e.segment <= 2 * self.settings.test.min_segment);
        let detect = |kind: DriftKind, e: &ShiftEstimate| {
            let (mm, deg) = norms(&e.shift);
            let p = e.shift.fixed_rows::<3>(3) * 1e3;
            Detection {
                timestamp_us,
                change_start_us: e.start_us,
                kind,
                offset_mm: [p.x, p.y, p.z],
                offset_norm_mm: mm,
                rotation_offset_deg: deg,
                statistic: e.statistic,
                threshold,
                recalibrate: kind.breaks_alignment(),
            }
        };
        // The table stream over A's segment: well above noise (χ²₆ 0.1 %)
        // but not yet alarmed says the table is moving — A, through each
        // frame's table pose, sees a table move as soon as the table stream
        // does, and can pass its threshold first.
        let table_moving = |start_us: i64| {
            let n = armed.table.count_since(start_us);
            armed.table.statistic_over(n) > self.table_stirred
        };
        let found = match (a, b) {
            (Some(a), _) if table_moved || table_moving(a.start_us) => {
                Some(detect(DriftKind::TableMoved, &a))
            }
            (Some(a), _) => Some(detect(DriftKind::TrackingJump, &a)),
            // B alone: the camera moved (the table stream says so), or it did
            // and the table is out of view, or the VR jumped while the table
            // is hidden (A gets no frames).
            (None, Some(_)) if table_moved => {
                let tt = t.or_else(|| armed.table.change())?;
                Some(detect(DriftKind::CameraMoved, &tt))
            }
            // B alone with the table seen and still over B's segment: the camera
            // did not move (the large table marker sees any camera move that
            // shifts the head through the reference better than the head stream
            // does), so the virtual head jumped. B needs no table pose per frame:
            // its noise is the head marker's alone, where A's adds the table
            // marker's rotation noise times the lever arm from table to head.
            (None, Some(b))
                if self.settings.tracking_jump_from_reference
                    && b_fresh
                    && armed.table.count_since(b.start_us) >= self.settings.test.min_segment
                    && armed
                        .table
                        .statistic_over(armed.table.count_since(b.start_us))
                        < self.table_quiet =>
            {
                Some(detect(DriftKind::TrackingJump, &b))
            }
            (None, Some(b))
                if !table_seen
                    && armed.head_a.count_since(b.start_us) < self.settings.test.min_segment =>
            {
                Some(detect(DriftKind::Unknown, &b))
            }
            _ => None,
        };
        let found = found.or_else(|| {
            // The table moved, but by less than the head streams resolve:
            // whichever head stream moved more over the table's segment says why.
            let waited = armed.table_alarm_frames?;
            if waited < self.settings.classify_frames {
                return None;
            }
            let tt = armed.table.change()?;
            let n = tt.segment;
            let kind = if armed.head_a.statistic_over(n) > armed.head_b.statistic_over(n) {
                DriftKind::TableMoved
            } else {
                DriftKind::CameraMoved
            };
            Some(detect(kind, &tt))
        })?;
        if found.kind == DriftKind::CameraMoved {
            // The alignment holds: the new table pose is the reference now.
            let shift = armed.table.change()?.shift;
            armed.camera_from_table_ref = apply(&shift, &armed.camera_from_table_ref);
            let tb = *armed.table.baseline();
            armed.table.rebaseline(tb);
            let hb = *armed.head_b.baseline();
            armed.head_b.rebaseline(hb);
            armed.table_alarm_frames = None;
        } else {
            self.state = WatchState::Drifted;
        }
        Some(found)
    }
}
