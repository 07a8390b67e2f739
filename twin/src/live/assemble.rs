//! From NatNet frames to twin frames: drones by name, the stream's clock mapped onto wall-clock
//! nanoseconds, late and duplicate frames dropped, gaps and clock jumps counted.
//!
//! Time: a frame's time is Motive's frame timestamp (its camera clock, free of network jitter),
//! anchored once to the wall clock at the first frame: `time_ns = wall_ns(first) +
//! (timestamp − timestamp(first))`. The same `time_ns` is the header stamp of the raw
//! recording, so a replay of it sees exactly the frames the live run saw.
//!
//! The stream's clock may jump: Motive restarted (frame numbers and timestamps start again),
//! playback looped in Edit mode, or the timestamp is simply wrong. A frame that goes back in time
//! with a higher frame number, back more than [`RESTART_BACKWARD_S`], or forward more than
//! [`MAX_FORWARD_JUMP_S`] in one frame is a clock jump: the mapping is re-based so that twin
//! time goes on one frame period after the last frame, and the jump is counted. Otherwise a
//! frame that does not advance time is late (a duplicate or reordered datagram) and dropped —
//! unless it carries the next frame number: then the stream's clock is coarser than its rate
//! (stamps quantized, a 2 kHz stream stamped in ms) and the frame is new, kept
//! [`COARSE_STAMP_STEP_S`] after the previous one, the mapping unchanged. Duplicates and
//! reordered datagrams by frame number are already dropped by the NatNet session.

use quadtwin_ingest::Nanos;
use quadtwin_ingest::natnet::LiveFrame;
use serde::Serialize;

use crate::frames::{DroneIndex, Frame, FrameBuilder, PoseCounts};

/// A backward step of the stream's clock larger than this is a restart, not a late frame, s.
pub const RESTART_BACKWARD_S: f64 = 1.0;
/// A forward step larger than this between consecutive frame numbers is a clock jump, s.
pub const MAX_FORWARD_JUMP_S: f64 = 5.0;
/// Where a frame with the next number but no later stamp is put after the previous one, s.
pub const COARSE_STAMP_STEP_S: f64 = 1e-6;

/// What the assembler counted.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AssemblyCounts {
    /// Frames offered.
    pub frames_in: u64,
    /// Frames passed on to the twin.
    pub frames_accepted: u64,
    /// Frames dropped because they did not advance time (duplicates, reordered datagrams).
    pub late_frames: u64,
    /// Frame numbers skipped between consecutive accepted frames (lost datagrams).
    pub frame_number_gaps: u64,
    /// Re-basings of the clock mapping (restart, playback loop, timestamp jump).
    pub clock_jumps: u64,
    /// Frames dropped because their timestamp was not a finite number.
    pub bad_timestamps: u64,
    /// Frames with the next frame number whose stamp did not advance (within a frame period),
    /// kept just after the previous frame.
    pub coarse_stamps: u64,
    /// Poses that went into no frame: untracked, second poses of a drone, unknown bodies.
    #[serde(flatten)]
    pub poses: PoseCounts,
}

/// Turns [`LiveFrame`]s into [`Frame`]s on the twin's clock.
#[derive(Debug, Clone)]
pub struct FrameAssembler {
    drones: DroneIndex,
    /// (stream timestamp, wall-clock time) of the first accepted frame.
    epoch: Option<(f64, Nanos)>,
    /// Added to the stream's clock after clock jumps, s.
    offset_s: f64,
    /// Frame number and mapped time of the last accepted frame.
    last: Option<(i32, f64)>,
    period_s: Option<f64>,
    counts: AssemblyCounts,
}

impl FrameAssembler {
    /// An assembler for `drones` (its renames map Motive's rigid-body names to drones).
    pub fn new(drones: DroneIndex) -> Self {
        Self {
            drones,
            epoch: None,
            offset_s: 0.0,
            last: None,
            period_s: None,
            counts: AssemblyCounts::default(),
        }
    }

    /// The counters so far.
    pub fn counts(&self) -> &AssemblyCounts {
        &self.counts
    }

    /// The twin time of a time on the stream's clock (Motive's timestamp, in ns), on the
    /// mapping in force (the live reference stream's mocap-clock samples); `None` before the
    /// first frame.
    pub fn mocap_to_twin(&self, mocap: Nanos) -> Option<Nanos> {
        let (epoch_ts, epoch_wall) = self.epoch?;
        let mapped_s = mocap.0 as f64 * 1e-9 - epoch_ts + self.offset_s;
        Some(Nanos(
            epoch_wall
                .0
                .saturating_add((mapped_s.max(0.0) * 1e9).round() as u64),
        ))
    }

    /// Maps `frame`, received at wall-clock time `received`, or drops it (counted).
    pub fn accept(&mut self, frame: &LiveFrame, received: Nanos) -> Option<Frame> {
        self.counts.frames_in += 1;
        let ts = frame.server_timestamp_s;
        if !ts.is_finite() {
            self.counts.bad_timestamps += 1;
            return None;
        }
        let (epoch_ts, epoch_wall) = *self.epoch.get_or_insert((ts, received));
        let mut mapped_s = ts - epoch_ts + self.offset_s;
        if let Some((last_number, last_s)) = self.last {
            let dt = mapped_s - last_s;
            let next_number = frame.frame_number == last_number.wrapping_add(1);
            let period = self.period_s.unwrap_or(0.01);
            let coarse = next_number && dt <= 0.0 && dt > -period;
            let jump = !coarse
                && ((dt <= 0.0 && (frame.frame_number > last_number || dt < -RESTART_BACKWARD_S))
                    || (dt > MAX_FORWARD_JUMP_S && next_number));
            if coarse {
                mapped_s = last_s + COARSE_STAMP_STEP_S;
                self.counts.coarse_stamps += 1;
            } else if jump {
                self.offset_s += last_s + period - mapped_s;
                mapped_s = last_s + period;
                self.counts.clock_jumps += 1;
            } else if dt <= 0.0 {
                self.counts.late_frames += 1;
                return None;
            } else {
                if next_number {
                    self.period_s = Some(self.period_s.map_or(dt, |p| 0.95 * p + 0.05 * dt));
                }
                if frame.frame_number > last_number {
                    let skipped = i64::from(frame.frame_number) - i64::from(last_number) - 1;
                    self.counts.frame_number_gaps += u64::try_from(skipped).unwrap_or(0);
                }
            }
        }
        self.last = Some((frame.frame_number, mapped_s));
        self.counts.frames_accepted += 1;

        let counts = std::mem::take(&mut self.counts.poses);
        let mut poses = FrameBuilder::counting_on(self.drones.len(), counts);
        for body in &frame.bodies {
            let Some(i) = self.drones.drone(&body.name) else {
                poses.unknown(&body.name);
                continue;
            };
            if !body.tracking_valid {
                poses.untracked();
                continue;
            }
            poses.put(i, body.pose);
        }
        let offset_ns = (mapped_s.max(0.0) * 1e9).round() as u64;
        let (frame, counts) = poses.finish(Nanos(epoch_wall.0.saturating_add(offset_ns)));
        self.counts.poses = counts;
        Some(frame)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use nalgebra::{Point3, UnitQuaternion};
    use quadtwin_ingest::natnet::LivePose;

    use super::*;
    use crate::engine::MeasuredPose;

    const WALL_NS: u64 = 1_800_000_000_000_000_000;
    const WALL: Nanos = Nanos(WALL_NS);

    fn pose(name: &str, tracked: bool) -> LivePose {
        LivePose {
            name: name.to_owned(),
            id: 1,
            pose: MeasuredPose::new(Point3::new(1.0, 2.0, 1.0), UnitQuaternion::identity()),
            mean_error_m: 0.0003,
            tracking_valid: tracked,
        }
    }

    fn frame(number: i32, timestamp_s: f64, bodies: Vec<LivePose>) -> LiveFrame {
        LiveFrame {
            frame_number: number,
            received_ns: WALL_NS,
            server_timestamp_s: timestamp_s,
            latency_s: None,
            bodies,
        }
    }

    fn assembler() -> FrameAssembler {
        let drones = vec!["uav1".to_owned(), "uav2".to_owned()];
        let mapping = BTreeMap::from([("Rigid Body 2".to_owned(), "uav2".to_owned())]);
        FrameAssembler::new(DroneIndex::new(drones, Some(&mapping)))
    }

    #[test]
    fn time_follows_the_stream_clock_from_the_wall_time_of_the_first_frame() {
        let mut a = assembler();
        let first = a.accept(&frame(100, 50.0, vec![]), WALL).unwrap();
        assert_eq!(first.time.0, WALL_NS);
        // Received late (network jitter): the stream clock decides, not the wall clock.
        let second = a
            .accept(&frame(101, 50.004, vec![]), Nanos(WALL_NS + 9_000_000))
            .unwrap();
        assert_eq!(second.time.0, WALL_NS + 4_000_000);
    }

    #[test]
    fn drones_by_name_or_mapping_untracked_unknown_and_duplicates_counted() {
        let mut a = assembler();
        let f = a
            .accept(
                &frame(
                    1,
                    0.0,
                    vec![
                        pose("uav1", true),
                        pose("Rigid Body 2", false),
                        pose("wand", true),
                        pose("uav1", true),
                    ],
                ),
                WALL,
            )
            .unwrap();
        assert!(f.poses[0].is_some());
        assert!(f.poses[1].is_none(), "untracked is missing");
        let c = a.counts();
        assert_eq!(c.poses.untracked_poses, 1);
        assert_eq!(c.poses.duplicate_poses, 1);
        assert_eq!(c.poses.unknown_bodies.get("wand"), Some(&1));
        let g = a
            .accept(&frame(2, 0.004, vec![pose("Rigid Body 2", true)]), WALL)
            .unwrap();
        assert!(g.poses[1].is_some(), "mapped Motive name");
    }

    #[test]
    fn late_frames_dropped_gaps_counted() {
        let mut a = assembler();
        assert!(a.accept(&frame(10, 1.0, vec![]), WALL).is_some());
        assert!(a.accept(&frame(13, 1.012, vec![]), WALL).is_some());
        assert_eq!(a.counts().frame_number_gaps, 2);
        // A duplicate and a reordered datagram do not advance time.
        assert!(a.accept(&frame(13, 1.012, vec![]), WALL).is_none());
        assert!(a.accept(&frame(12, 1.008, vec![]), WALL).is_none());
        assert_eq!(a.counts().late_frames, 2);
        assert!(a.accept(&frame(14, f64::NAN, vec![]), WALL).is_none());
        assert_eq!(a.counts().bad_timestamps, 1);
        assert_eq!(a.counts().frames_accepted, 2);
    }

    #[test]
    fn a_restarted_server_or_a_jumping_clock_rebases_time_so_it_keeps_advancing() {
        let mut a = assembler();
        let mut last = 0;
        for k in 0..10 {
            last = a
                .accept(&frame(500 + k, 20.0 + f64::from(k) * 0.004, vec![]), WALL)
                .unwrap()
                .time
                .0;
        }
        // Motive restarted: frame numbers and timestamps start over.
        let restarted = a.accept(&frame(0, 0.0, vec![]), WALL).unwrap();
        assert_eq!(a.counts().clock_jumps, 1);
        assert!(restarted.time.0 > last);
        assert!(restarted.time.0 - last < 5_000_000, "one period later");
        let next = a.accept(&frame(1, 0.004, vec![]), WALL).unwrap();
        assert_eq!(next.time.0 - restarted.time.0, 4_000_000);
        // A timestamp leaping an hour ahead between consecutive frames.
        let leap = a.accept(&frame(2, 3600.0, vec![]), WALL).unwrap();
        assert_eq!(a.counts().clock_jumps, 2);
        assert!(leap.time.0 - next.time.0 < 5_000_000);
        assert_eq!(a.counts().late_frames, 0);
    }

    #[test]
    fn a_2_khz_stream_stamped_in_milliseconds_keeps_every_frame_without_drift() {
        let mut a = assembler();
        let mut times = Vec::new();
        for k in 0..2000 {
            // Frame k at k × 0.5 ms, its stamp rounded down to the millisecond.
            let stamp_s = (f64::from(k) * 0.5).floor() * 1e-3;
            let f = a.accept(&frame(k, 100.0 + stamp_s, vec![]), WALL).unwrap();
            times.push(f.time.0);
        }
        assert!(times.windows(2).all(|w| w[1] > w[0]), "strictly increasing");
        let c = a.counts();
        assert_eq!((c.frames_accepted, c.coarse_stamps), (2000, 1000));
        assert_eq!((c.late_frames, c.clock_jumps), (0, 0));
        // No drift: the last frame is where its stamp says (999 ms), plus at most one step.
        let last_ms = (times[1999] - WALL_NS) as f64 * 1e-6;
        assert!((last_ms - 999.0).abs() < 0.01, "{last_ms} ms");
        // A real duplicate (same number) is still late.
        assert!(a.accept(&frame(1999, 100.999, vec![]), WALL).is_none());
        assert_eq!(a.counts().late_frames, 1);
    }
}
