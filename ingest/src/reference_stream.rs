//! The live reference stream: the formation reference r(t) a ground station publishes, one UDP
//! datagram per sample, for `quadtwin live --reference-udp`. Sans-IO: [`decode`] and
//! [`encode`] one datagram, [`ReferenceStream`] validates a sequence and counts what it skips.
//!
//! # Datagram (version 1, 40 bytes, little-endian)
//!
//! | offset | size | field | meaning |
//! |---|---|---|---|
//! | 0 | 4 | magic | the ASCII bytes `QTRF` |
//! | 4 | 1 | version | 1 |
//! | 5 | 1 | clock | 0: Unix time (ns since 1970, the receiving machine's clock); 1: the mocap clock (Motive's frame timestamp, in ns) |
//! | 6 | 2 | reserved | 0 |
//! | 8 | 8 | time_ns | u64, the time r is for, on `clock` |
//! | 16 | 24 | r | x, y, z as f64, m, world frame Z up |
//!
//! Only r is sent: the twin fits ṙ and r̈ from the samples (a causal cubic fit,
//! `quadtwin_model::reference::SampledReference`) as it does for a recorded reference channel,
//! which carries only the point, so that the replay of the live session's recording gives the
//! same reference.
//!
//! A datagram of another size, magic, version or clock, with a coordinate that is not finite,
//! or whose time does not advance past the last accepted one is skipped and counted by reason
//! ([`ReferenceSkip`]); nothing here panics on any input.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::Serialize;

/// The size of a version-1 datagram, bytes.
pub const REFERENCE_DATAGRAM_LEN: usize = 40;
/// The first four bytes of every datagram.
pub const REFERENCE_MAGIC: [u8; 4] = *b"QTRF";
/// The version this decoder reads.
pub const REFERENCE_VERSION: u8 = 1;

/// The clock a datagram's time is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceClock {
    /// Unix time, ns (the receiving machine's wall clock; the sender's must agree with it).
    Unix,
    /// The mocap clock: Motive's frame timestamp, ns.
    Mocap,
}

/// One sample of r(t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceDatagram {
    /// The clock of `time_ns`.
    pub clock: ReferenceClock,
    /// When r is for, ns on `clock`.
    pub time_ns: u64,
    /// r, world frame (Z up), m.
    pub position_m: Vector3<f64>,
}

/// Why a datagram was skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ReferenceSkip {
    /// Not [`REFERENCE_DATAGRAM_LEN`] bytes.
    WrongSize,
    /// Not starting with [`REFERENCE_MAGIC`].
    BadMagic,
    /// Another version.
    UnsupportedVersion,
    /// A clock byte other than 0 or 1, or reserved bytes not zero.
    BadHeader,
    /// A coordinate is NaN or infinite.
    NotFinite,
    /// Its time is not after the last accepted sample's (a reordered, repeated or backward one).
    TimeNotAdvancing,
    /// On another clock than the stream's first accepted sample.
    ClockChanged,
}

impl ReferenceSkip {
    /// The reason as counted (`"wrong-size"`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::WrongSize => "wrong-size",
            Self::BadMagic => "bad-magic",
            Self::UnsupportedVersion => "unsupported-version",
            Self::BadHeader => "bad-header",
            Self::NotFinite => "not-finite",
            Self::TimeNotAdvancing => "time-not-advancing",
            Self::ClockChanged => "clock-changed",
        }
    }
}

/// Decodes one datagram.
pub fn decode(bytes: &[u8]) -> Result<ReferenceDatagram, ReferenceSkip> {
    let bytes: &[u8; REFERENCE_DATAGRAM_LEN] =
        bytes.try_into().map_err(|_| ReferenceSkip::WrongSize)?;
    if bytes[0..4] != REFERENCE_MAGIC {
        return Err(ReferenceSkip::BadMagic);
    }
    if bytes[4] != REFERENCE_VERSION {
        return Err(ReferenceSkip::UnsupportedVersion);
    }
    let clock = match bytes[5] {
        0 => ReferenceClock::Unix,
        1 => ReferenceClock::Mocap,
        _ => return Err(ReferenceSkip::BadHeader),
    };
    if bytes[6] != 0 || bytes[7] != 0 {
        return Err(ReferenceSkip::BadHeader);
    }
    let u64_at = |at: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[at..at + 8]);
        u64::from_le_bytes(b)
    };
    let f64_at = |at: usize| f64::from_bits(u64_at(at));
    let position_m = Vector3::new(f64_at(16), f64_at(24), f64_at(32));
    if !position_m.iter().all(|c| c.is_finite()) {
        return Err(ReferenceSkip::NotFinite);
    }
    Ok(ReferenceDatagram {
        clock,
        time_ns: u64_at(8),
        position_m,
    })
}

/// Encodes one datagram (the emulator's sender, and tests).
pub fn encode(sample: &ReferenceDatagram) -> [u8; REFERENCE_DATAGRAM_LEN] {
    let mut out = [0u8; REFERENCE_DATAGRAM_LEN];
    out[0..4].copy_from_slice(&REFERENCE_MAGIC);
    out[4] = REFERENCE_VERSION;
    out[5] = match sample.clock {
        ReferenceClock::Unix => 0,
        ReferenceClock::Mocap => 1,
    };
    out[8..16].copy_from_slice(&sample.time_ns.to_le_bytes());
    for (k, c) in sample.position_m.iter().enumerate() {
        out[16 + 8 * k..24 + 8 * k].copy_from_slice(&c.to_le_bytes());
    }
    out
}

/// What a [`ReferenceStream`] took and skipped.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ReferenceStreamCounts {
    /// Datagrams accepted.
    pub accepted: u64,
    /// Datagrams skipped, by reason ([`ReferenceSkip::name`]).
    pub skipped: BTreeMap<String, u64>,
}

/// A sequence of datagrams, validated: one clock, strictly increasing times.
#[derive(Debug, Clone, Default)]
pub struct ReferenceStream {
    last: Option<(ReferenceClock, u64)>,
    counts: ReferenceStreamCounts,
}

impl ReferenceStream {
    /// A stream before its first datagram.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one datagram: the sample, or `None` when it is skipped (and counted).
    pub fn accept(&mut self, bytes: &[u8]) -> Option<ReferenceDatagram> {
        match self.check(bytes) {
            Ok(sample) => {
                self.last = Some((sample.clock, sample.time_ns));
                self.counts.accepted += 1;
                Some(sample)
            }
            Err(skip) => {
                *self
                    .counts
                    .skipped
                    .entry(skip.name().to_owned())
                    .or_insert(0) += 1;
                None
            }
        }
    }

    fn check(&self, bytes: &[u8]) -> Result<ReferenceDatagram, ReferenceSkip> {
        let sample = decode(bytes)?;
        match self.last {
            Some((clock, _)) if clock != sample.clock => Err(ReferenceSkip::ClockChanged),
            Some((_, last_ns)) if sample.time_ns <= last_ns => Err(ReferenceSkip::TimeNotAdvancing),
            _ => Ok(sample),
        }
    }

    /// What was taken and skipped so far.
    pub fn counts(&self) -> &ReferenceStreamCounts {
        &self.counts
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sample(time_ns: u64, x: f64) -> ReferenceDatagram {
        ReferenceDatagram {
            clock: ReferenceClock::Mocap,
            time_ns,
            position_m: Vector3::new(x, -2.0, 1.0),
        }
    }

    #[test]
    fn a_datagram_round_trips_and_matches_the_documented_layout() {
        let s = sample(1_234_567_890, 0.5);
        let bytes = encode(&s);
        assert_eq!(&bytes[0..4], b"QTRF");
        assert_eq!((bytes[4], bytes[5]), (1, 1));
        assert_eq!(
            u64::from_le_bytes(bytes[8..16].try_into().unwrap()),
            1_234_567_890
        );
        let y = f64::from_le_bytes(bytes[24..32].try_into().unwrap());
        assert!((y + 2.0).abs() < 1e-15, "{y}");
        assert_eq!(decode(&bytes), Ok(s));
    }

    #[test]
    fn bad_datagrams_are_counted_by_reason() {
        let mut stream = ReferenceStream::new();
        let good = encode(&sample(100, 0.0));
        assert!(stream.accept(&good).is_some());
        let mut nan = encode(&sample(200, 0.0));
        nan[16..24].copy_from_slice(&f64::NAN.to_le_bytes());
        let mut version = encode(&sample(300, 0.0));
        version[4] = 2;
        let mut magic = encode(&sample(300, 0.0));
        magic[0] = b'X';
        let mut clock = encode(&sample(300, 0.0));
        clock[5] = 7;
        let unix = encode(&ReferenceDatagram {
            clock: ReferenceClock::Unix,
            ..sample(400, 0.0)
        });
        for bad in [
            &good[..],
            &good[..39],
            &[good.as_slice(), &[0]].concat(),
            &[],
            &nan,
            &version,
            &magic,
            &clock,
            &unix,
            &encode(&sample(50, 0.0)),
        ] {
            assert!(stream.accept(bad).is_none());
        }
        assert!(stream.accept(&encode(&sample(101, 1.0))).is_some());
        let counts = stream.counts();
        assert_eq!(counts.accepted, 2);
        let skipped: Vec<(&str, u64)> = counts
            .skipped
            .iter()
            .map(|(k, v)| (k.as_str(), *v))
            .collect();
        assert_eq!(
            skipped,
            [
                ("bad-header", 1),
                ("bad-magic", 1),
                ("clock-changed", 1),
                ("not-finite", 1),
                ("time-not-advancing", 2),
                ("unsupported-version", 1),
                ("wrong-size", 3),
            ]
        );
    }

    proptest::proptest! {
        #[test]
        fn any_bytes_decode_or_skip_without_panic(bytes in proptest::collection::vec(0u8..=255, 0..64)) {
            let mut stream = ReferenceStream::new();
            let _ = stream.accept(&bytes);
            let c = stream.counts();
            proptest::prop_assert_eq!(c.accepted + c.skipped.values().sum::<u64>(), 1);
        }
    }
}
