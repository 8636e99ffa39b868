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
    Some(plugin_now - age_us.round() as i64)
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
}
