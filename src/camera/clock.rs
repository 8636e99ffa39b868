//! The plugin's one monotonic clock (`vrp_clock_us`): microseconds since its
//! first use in this process. Frame sources stamp their frames on it so that
//! frames and VR poses can be paired.

use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// Now, on the plugin clock (µs).
pub fn now_us() -> i64 {
    // The epoch first: on the very first call it is "now", and now is 0.
    epoch();
    instant_to_us(Instant::now())
}

/// An `Instant` on the plugin clock (µs); instants before the epoch are negative.
pub fn instant_to_us(t: Instant) -> i64 {
    let epoch = epoch();
    match t.checked_duration_since(epoch) {
        Some(d) => duration_us(d),
        None => -duration_us(epoch.duration_since(t)),
    }
}

fn duration_us(d: Duration) -> i64 {
    i64::try_from(d.as_micros()).unwrap_or(i64::MAX)
}

/// Maps a wall-clock (Unix epoch) time in milliseconds — RealSense's
/// system-time and global-time domains — onto the plugin clock, by the offset
/// between the two clocks read now. Wall-clock steps (NTP) between the frame
/// and this call shift the result by the step; frames are mapped within a few
/// milliseconds of their arrival, so only a step in that window matters.
pub fn unix_ms_to_us(unix_ms: f64) -> Option<i64> {
    if !unix_ms.is_finite() {
        return None;
    }
    let plugin_now = now_us();
    let unix_now_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .ok()?
        .as_micros() as f64;
    let age_us = unix_now_us - unix_ms * 1000.0;
    // `as` saturates an absurd age at the ends of i64; the subtraction must too.
    Some(plugin_now.saturating_sub(age_us.round() as i64))
}

/// `t_us` of a clock whose origin is `from_origin_us` moved onto a clock
/// whose origin is `to_origin_us` (`to + (t − from)`): a recording's frame
/// times shifted to start now. Saturated at the ends of i64, never wrapped:
/// a file's or a driver's times can be anything.
pub fn rebase_us(t_us: i64, from_origin_us: i64, to_origin_us: i64) -> i64 {
    let moved = i128::from(to_origin_us) + i128::from(t_us) - i128::from(from_origin_us);
    moved.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64
}

/// The longest a paced file source waits for one frame: a file whose frame
/// times jump further (a broken frame rate, an absurd time stamp) plays the
/// frame after this, so closing the source never waits longer.
pub const MAX_PACE_WAIT: Duration = Duration::from_secs(1);

/// How long after `started` (when the first frame, at file time
/// `first_file_us`, was delivered) the frame at `file_us` is due in real
/// time: at most [`MAX_PACE_WAIT`] after `now`; `None` when it is due already.
pub fn pace_wait(
    started: Instant,
    first_file_us: i64,
    file_us: i64,
    now: Instant,
) -> Option<Duration> {
    let since_first = u64::try_from(i128::from(file_us) - i128::from(first_file_us)).ok()?;
    let due = started.checked_add(Duration::from_micros(since_first));
    let wait = match due {
        Some(due) => due.checked_duration_since(now)?,
        None => MAX_PACE_WAIT,
    };
    (!wait.is_zero()).then(|| wait.min(MAX_PACE_WAIT))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instants_map_in_order_and_wall_clock_now_maps_to_now() {
        let a = now_us();
        let later = Instant::now() + Duration::from_millis(250);
        let b = instant_to_us(later);
        assert!(b - a >= 250_000, "{a} {b}");
        let earlier = epoch() - Duration::from_millis(3);
        assert!(instant_to_us(earlier) <= -3000);
        let unix_now_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
            * 1000.0;
        let mapped = unix_ms_to_us(unix_now_ms - 100.0).unwrap();
        let here = now_us();
        // 100 ms ago, give or take the time between the two clock reads.
        assert!((here - mapped - 100_000).abs() < 20_000, "{here} {mapped}");
        assert_eq!(unix_ms_to_us(f64::NAN), None);
    }

    /// Issue 16 §6: times from a driver or a file are any number; mapping
    /// them saturates instead of wrapping (or panicking in debug builds).
    #[test]
    fn absurd_times_saturate() {
        for ms in [1e300, -1e300, f64::MAX, f64::MIN, 9.3e15, -9.3e15] {
            let t = unix_ms_to_us(ms).unwrap();
            assert_eq!(t.signum(), ms.signum() as i64, "{ms}: {t}");
        }
        assert_eq!(rebase_us(i64::MAX, i64::MIN, 0), i64::MAX);
        assert_eq!(rebase_us(i64::MIN, i64::MAX, 0), i64::MIN);
        assert_eq!(rebase_us(i64::MAX, 0, i64::MAX), i64::MAX);
        assert_eq!(rebase_us(i64::MIN, 0, i64::MIN), i64::MIN);
        assert_eq!(rebase_us(i64::MIN, i64::MIN, 5), 5);
        assert_eq!(rebase_us(1_500, 1_000, 10_000), 10_500);

        let start = Instant::now();
        // Due already, or before the first frame: no wait.
        assert_eq!(pace_wait(start, 0, 0, start), None);
        assert_eq!(pace_wait(start, i64::MAX, i64::MIN, start), None);
        assert_eq!(pace_wait(start, 0, -5, start), None);
        // Due in 20 ms.
        assert_eq!(
            pace_wait(start, 1_000, 21_000, start),
            Some(Duration::from_millis(20))
        );
        // Due in 292 000 years, or later than an Instant can say: one
        // bounded wait, not a hang.
        assert_eq!(
            pace_wait(start, i64::MIN, i64::MAX, start),
            Some(MAX_PACE_WAIT)
        );
        assert_eq!(pace_wait(start, 0, i64::MAX, start), Some(MAX_PACE_WAIT));
    }
}
