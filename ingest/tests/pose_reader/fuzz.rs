//! Fuzz-style: pseudo-random bytes and mutated valid files never make the reader panic, and
//! whatever it emits is still in time order.

use quadtwin_ingest::{ChunkCompression, PoseReader, ReaderOptions, RecordingOptions, TimeSource};

use crate::common::*;

/// xorshift64: cheap, deterministic.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Reads to the end; must not panic. Checks order and the emitted count when it succeeds.
fn read_anything(bytes: &[u8], source: TimeSource) {
    let options = ReaderOptions {
        time_source: source,
        ..ReaderOptions::default()
    };
    let mut reader = PoseReader::new(bytes, options);
    let mut poses = Vec::new();
    loop {
        match reader.next_pose() {
            Ok(Some(pose)) => poses.push(pose),
            Ok(None) => break,
            Err(_) => {
                assert!(poses.is_empty(), "an Err after poses were emitted");
                assert!(
                    matches!(reader.next_pose(), Ok(None)),
                    "an Err is returned once"
                );
                return;
            }
        }
    }
    assert_sorted(&poses, source);
    assert_eq!(reader.report().poses_emitted, poses.len() as u64);
    for pose in &poses {
        assert!((pose.pose.world_from_body.norm() - 1.0).abs() < 1e-12);
        assert!(pose.pose.position_in_world_m.iter().all(|c| c.is_finite()));
    }
}

#[test]
fn pseudo_random_bytes_never_panic() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for i in 0..400 {
        let len = rng.below(3000);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        if i % 2 == 0 && bytes.len() >= 8 {
            bytes[..8].copy_from_slice(&[0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n']);
        }
        if i % 4 == 0 && bytes.len() >= 17 {
            // A plausible record prefix with a small length, to get past the first checks.
            bytes[8] = [0x01, 0x03, 0x04, 0x05, 0x06][rng.below(5)];
            let n = rng.below(bytes.len() - 17) as u64;
            bytes[9..17].copy_from_slice(&n.to_le_bytes());
        }
        read_anything(&bytes, TimeSource::LogTime);
    }
}

#[test]
fn mutated_valid_files_never_panic() {
    let samples = flight(2, 80, 240.0);
    let small = |compression| RecordingOptions {
        compression,
        chunk_size_bytes: Some(1024),
        ..RecordingOptions::default()
    };
    let bases = [
        write_recording(&samples, small(ChunkCompression::Zstd)),
        write_recording(&samples, small(ChunkCompression::Lz4)),
        write_recording(&samples, small(ChunkCompression::Uncompressed)),
        write_raw(&samples, RawWriter::unchunked()),
        crate::schemas::every_schema_file(),
    ];
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    for base in &bases {
        for round in 0..150 {
            let mut bytes = base.clone();
            match round % 6 {
                0 => {
                    for _ in 0..1 + rng.below(8) {
                        let at = rng.below(bytes.len());
                        bytes[at] ^= 1 << rng.below(8);
                    }
                }
                1 => {
                    // Overwrite 8 bytes: most likely a length or a time.
                    let at = rng.below(bytes.len() - 8);
                    let value = match rng.below(3) {
                        0 => rng.next(),
                        1 => rng.next() % 4096,
                        _ => u64::MAX - rng.next() % 16,
                    };
                    bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
                }
                2 => bytes.truncate(rng.below(bytes.len())),
                3 => {
                    let at = rng.below(bytes.len());
                    let n = rng.below(200).min(bytes.len() - at);
                    bytes.drain(at..at + n);
                }
                4 => {
                    let at = rng.below(bytes.len());
                    let n = rng.below(300).min(bytes.len() - at);
                    let copy = bytes[at..at + n].to_vec();
                    let to = rng.below(bytes.len());
                    bytes.splice(to..to, copy);
                }
                _ => {
                    let at = rng.below(bytes.len());
                    let n = rng.below(64).min(bytes.len() - at);
                    for b in &mut bytes[at..at + n] {
                        *b = rng.next() as u8;
                    }
                }
            }
            let source = if round % 2 == 0 {
                TimeSource::LogTime
            } else {
                TimeSource::HeaderStamp
            };
            read_anything(&bytes, source);
        }
    }
}
