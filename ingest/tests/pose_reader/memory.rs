//! The reader streams: bounded reads, incremental consumption, a reorder buffer of one window.

use std::cell::Cell;
use std::io::Read;
use std::rc::Rc;

use quadtwin_ingest::pose_reader::READ_SIZE;
use quadtwin_ingest::{PoseReader, ReaderOptions, RecordingOptions};

use crate::common::*;

/// Counts what is taken from the inner reader; optionally hands out at most `cap` bytes a read.
struct Counting<R> {
    inner: R,
    pulled: Rc<Cell<u64>>,
    largest_request: Rc<Cell<usize>>,
    cap: Option<usize>,
    calls: u64,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.largest_request
            .set(self.largest_request.get().max(buf.len()));
        self.calls += 1;
        let n = match self.cap {
            // 1..=cap bytes, varying, to cut records everywhere.
            Some(cap) => buf.len().min(1 + (self.calls as usize * 7) % cap),
            None => buf.len(),
        };
        let read = self.inner.read(&mut buf[..n])?;
        self.pulled.set(self.pulled.get() + read as u64);
        Ok(read)
    }
}

#[test]
fn reads_are_bounded_and_consumption_is_incremental() {
    // 4 drones at 240 Hz for 20 s: 19 200 poses, many 64 KiB chunks.
    let samples = flight(4, 240 * 20, 240.0);
    let options = RecordingOptions {
        chunk_size_bytes: Some(64 * 1024),
        ..RecordingOptions::default()
    };
    let bytes = write_recording(&samples, options);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let first_chunk = &summary.chunk_indexes[0];
    let first_chunk_end = first_chunk.chunk_start_offset + first_chunk.chunk_length;
    assert!(
        bytes.len() as u64 > 8 * first_chunk_end,
        "the file spans many chunks"
    );

    let pulled = Rc::new(Cell::new(0));
    let largest_request = Rc::new(Cell::new(0));
    let input = Counting {
        inner: bytes.as_slice(),
        pulled: pulled.clone(),
        largest_request: largest_request.clone(),
        cap: None,
        calls: 0,
    };
    let mut reader = PoseReader::new(input, ReaderOptions::default());

    // Poses within the window: 4 drones × (0.1 s × 240 Hz + 1).
    let in_window = 4 * (24 + 1);
    let mut count = 0;
    while let Some(_pose) = reader.next_pose().unwrap() {
        if count == 0 {
            // The first pose needs the first chunk, not the file.
            assert!(
                pulled.get() <= first_chunk_end + READ_SIZE as u64,
                "{} bytes read for the first pose (first chunk ends at {first_chunk_end})",
                pulled.get()
            );
        }
        assert!(
            reader.buffered_len() <= in_window,
            "{} poses buffered at pose {count}",
            reader.buffered_len()
        );
        count += 1;
    }
    assert_eq!(count, samples.len());
    assert!(largest_request.get() <= READ_SIZE);
    assert_eq!(pulled.get(), bytes.len() as u64);
    let high_water = reader.report().max_buffered_poses;
    assert!(
        (in_window - 8..=in_window + 1).contains(&high_water),
        "high water {high_water}: the buffer holds one window, no more"
    );
}

#[test]
fn tiny_reads_give_the_same_poses() {
    let samples = flight(3, 100, 240.0);
    let options = RecordingOptions {
        chunk_size_bytes: Some(4096),
        ..RecordingOptions::default()
    };
    for bytes in [
        write_recording(&samples, options),
        write_raw(&samples, RawWriter::unchunked()),
    ] {
        let input = Counting {
            inner: bytes.as_slice(),
            pulled: Rc::new(Cell::new(0)),
            largest_request: Rc::new(Cell::new(0)),
            cap: Some(13),
            calls: 0,
        };
        let mut reader = PoseReader::new(input, ReaderOptions::default());
        let poses: Vec<_> = reader.by_ref().map(|p| p.unwrap()).collect();
        assert_same_poses(&poses, &samples);
        assert!(reader.report().is_complete());
    }
}

#[test]
fn the_buffer_cap_bounds_memory_whatever_the_window() {
    let samples = flight(2, 300, 240.0);
    let bytes = write_raw(&samples, RawWriter::unchunked());
    let options = ReaderOptions {
        reorder_window_ns: u64::MAX / 4,
        max_buffered_poses: 50,
        ..ReaderOptions::default()
    };
    let mut reader = PoseReader::new(bytes.as_slice(), options);
    let mut poses = Vec::new();
    while let Some(pose) = reader.next_pose().unwrap() {
        assert!(reader.buffered_len() <= 50);
        poses.push(pose);
    }
    assert_same_poses(&poses, &samples);
    assert_eq!(
        reader.report().max_buffered_poses,
        51,
        "cap + the pose being admitted"
    );
}
