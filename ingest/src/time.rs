//! Integer-nanosecond time, made at the ingest boundary.

use crate::error::{IngestError, Result};
use crate::ros2::Time;

const NANOS_PER_SEC: u64 = 1_000_000_000;

/// A time in integer nanoseconds, as stored in files (MCAP log time, header stamps).
///
/// Raw `u64` times from files are wrapped here so they do not leak further in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Nanos(pub u64);

impl Nanos {
    /// Rounds `secs` to the nearest nanosecond; `None` if it is negative, NaN or too large.
    pub fn from_secs_f64(secs: f64) -> Option<Self> {
        if secs.is_nan() || secs < 0.0 {
            return None;
        }
        let nanos = (secs * 1e9).round();
        // `u64::MAX as f64` rounds up to 2^64, which itself does not fit.
        if nanos >= u64::MAX as f64 {
            return None;
        }
        Some(Self(nanos as u64))
    }

    /// `sec` seconds and `nsec` nanoseconds (a message stamp); `None` if `nsec` is not below
    /// 10⁹ or the sum does not fit.
    pub fn from_sec_nsec(sec: u64, nsec: u64) -> Option<Self> {
        if nsec >= NANOS_PER_SEC {
            return None;
        }
        sec.checked_mul(NANOS_PER_SEC)?.checked_add(nsec).map(Self)
    }

    /// The time in seconds (whole and fractional parts converted apart to keep precision).
    pub fn as_secs_f64(self) -> f64 {
        (self.0 / NANOS_PER_SEC) as f64 + (self.0 % NANOS_PER_SEC) as f64 * 1e-9
    }

    /// Converts to ROS `builtin_interfaces/Time`; fails past `i32::MAX` seconds (year 2038).
    pub fn to_ros_time(self) -> Result<Time> {
        let out_of_range = IngestError::TimeOutOfRange {
            nanos: self.0,
            max_sec: i32::MAX,
        };
        let sec = i32::try_from(self.0 / NANOS_PER_SEC).map_err(|_| out_of_range)?;
        // The remainder is below 1e9, so it always fits.
        let nanosec = (self.0 % NANOS_PER_SEC) as u32;
        Ok(Time { sec, nanosec })
    }

    /// Converts from ROS `builtin_interfaces/Time`; fails for negative times or `nanosec >= 1e9`.
    pub fn from_ros_time(time: Time) -> Result<Self> {
        let invalid = IngestError::InvalidRosTime {
            sec: time.sec,
            nanosec: time.nanosec,
        };
        u64::try_from(time.sec)
            .ok()
            .and_then(|sec| Self::from_sec_nsec(sec, u64::from(time.nanosec)))
            .ok_or(invalid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_sec_nsec_rejects_a_full_second_of_nanoseconds_and_overflow() {
        assert_eq!(
            Nanos::from_sec_nsec(2, 999_999_999),
            Some(Nanos(2_999_999_999))
        );
        assert_eq!(Nanos::from_sec_nsec(2, 1_000_000_000), None);
        assert_eq!(Nanos::from_sec_nsec(u64::MAX / NANOS_PER_SEC + 1, 0), None);
        assert_eq!(
            Nanos::from_sec_nsec(u64::MAX / NANOS_PER_SEC, u64::MAX % NANOS_PER_SEC + 1),
            None
        );
    }

    #[test]
    fn from_secs_rejects_negative_nan_and_overflow() {
        assert_eq!(Nanos::from_secs_f64(-1e-12), None);
        assert_eq!(Nanos::from_secs_f64(f64::NAN), None);
        assert_eq!(Nanos::from_secs_f64(f64::INFINITY), None);
        assert_eq!(Nanos::from_secs_f64(1.9e10), None);
        assert_eq!(Nanos::from_secs_f64(0.0), Some(Nanos(0)));
        assert_eq!(Nanos::from_secs_f64(1.0 / 240.0), Some(Nanos(4_166_667)));
        assert_eq!(Nanos::from_secs_f64(1.5), Some(Nanos(1_500_000_000)));
    }

    #[test]
    fn as_secs_keeps_nanosecond_precision_of_large_times() {
        let t = Nanos(1_700_000_000_123_456_789);
        let back = Nanos::from_secs_f64(t.as_secs_f64());
        // f64 has ~16 significant digits: a time near 1.7e9 s keeps ~0.2 us.
        assert!(back.is_some_and(|b| b.0.abs_diff(t.0) < 1_000));
    }

    #[test]
    fn ros_time_roundtrip_and_limits() -> Result<()> {
        let t = Nanos(12_345_678_901);
        assert_eq!(
            t.to_ros_time()?,
            Time {
                sec: 12,
                nanosec: 345_678_901
            }
        );
        assert_eq!(Nanos::from_ros_time(t.to_ros_time()?)?, t);

        let max = Nanos(i32::MAX as u64 * NANOS_PER_SEC + 999_999_999);
        assert_eq!(Nanos::from_ros_time(max.to_ros_time()?)?, max);
        assert!(Nanos(max.0 + 1).to_ros_time().is_err());

        assert!(
            Nanos::from_ros_time(Time {
                sec: -1,
                nanosec: 0
            })
            .is_err()
        );
        assert!(
            Nanos::from_ros_time(Time {
                sec: 0,
                nanosec: 1_000_000_000
            })
            .is_err()
        );
        Ok(())
    }
}
