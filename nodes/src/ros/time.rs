//! Conversions between `builtin_interfaces/Time` and seconds on the plant clock.

use ros2_client::builtin_interfaces::Time;

/// Seconds as a ROS time.
pub fn to_time(seconds: f64) -> Time {
    Time::from_nanos((seconds * 1e9).round() as i64)
}

/// A ROS time as seconds.
pub fn to_seconds(t: &Time) -> f64 {
    t.to_nanos() as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for s in [0.0, 0.004, 12.345678, 1e5] {
            assert!((to_seconds(&to_time(s)) - s).abs() < 1e-9);
        }
    }
}
