//! Poses into frames by their capture stamps, at any frame rate.
//!
//! Poses come in time order. A frame is the poses of one capture: a pose joins the open frame
//! when its time is within the grouping window of the frame's first pose and its drone is not
//! in the frame yet; a second pose of a drone at a later time starts the next frame (at 2 kHz
//! the frames are 0.5 ms apart), one at the same time is a duplicate. The window is 1 ms
//! (poses of one capture stamped by different publishers), but never more than half the
//! shortest interval seen between two poses of one drone, so frames closer than 1 ms stay apart.

use quadtwin_ingest::Nanos;

/// Widest grouping window, ns: poses closer than this may belong to one frame.
pub const MAX_FRAME_WINDOW_NS: u64 = 1_000_000;

/// What to do with the next pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// It joins the open frame (or opens the first).
    Join,
    /// The open frame is complete: hand it over, then the pose opens the next.
    CloseThenJoin,
    /// The drone already has a pose at this time in the open frame: a duplicate.
    Duplicate,
}

/// The frame grouping state; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct FrameGrouping {
    /// Time of the open frame's first pose.
    frame_time: Option<Nanos>,
    /// Per drone, the time of its pose in the open frame.
    in_frame: Vec<Option<Nanos>>,
    /// Per drone, the time of its last pose.
    last: Vec<Option<Nanos>>,
    window_ns: u64,
}

impl FrameGrouping {
    /// Grouping for `drones` drones.
    pub fn new(drones: usize) -> Self {
        Self {
            frame_time: None,
            in_frame: vec![None; drones],
            last: vec![None; drones],
            window_ns: MAX_FRAME_WINDOW_NS,
        }
    }

    /// The open frame's time.
    pub fn frame_time(&self) -> Option<Nanos> {
        self.frame_time
    }

    /// Where a pose of `drone` (`None`: a body that is no configured drone) at `time` goes.
    pub fn place(&self, drone: Option<usize>, time: Nanos) -> Placement {
        let Some(t0) = self.frame_time else {
            return Placement::Join;
        };
        let in_frame = drone.and_then(|i| self.in_frame.get(i).copied().flatten());
        match in_frame {
            Some(t) if t == time => Placement::Duplicate,
            Some(_) => Placement::CloseThenJoin,
            None if time.0 > t0.0.saturating_add(self.window_ns) => Placement::CloseThenJoin,
            None => Placement::Join,
        }
    }

    /// The open frame was handed over.
    pub fn closed(&mut self) {
        self.frame_time = None;
        self.in_frame.iter_mut().for_each(|t| *t = None);
    }

    /// A pose of `drone` at `time` joined the open frame (after [`Self::place`]).
    pub fn joined(&mut self, drone: Option<usize>, time: Nanos) {
        self.frame_time.get_or_insert(time);
        let Some(i) = drone.filter(|i| *i < self.in_frame.len()) else {
            return;
        };
        self.in_frame[i] = Some(time);
        if let Some(last) = self.last[i].replace(time)
            && time > last
        {
            self.window_ns = self.window_ns.min((time.0 - last.0) / 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Groups (drone, time) poses; returns each frame's times.
    fn frames(poses: &[(usize, u64)]) -> Vec<Vec<u64>> {
        let mut grouping = FrameGrouping::new(4);
        let mut out: Vec<Vec<u64>> = Vec::new();
        for &(drone, t) in poses {
            match grouping.place(Some(drone), Nanos(t)) {
                Placement::Duplicate => continue,
                Placement::CloseThenJoin => {
                    grouping.closed();
                    out.push(Vec::new());
                }
                Placement::Join if out.is_empty() => out.push(Vec::new()),
                Placement::Join => {}
            }
            grouping.joined(Some(drone), Nanos(t));
            if let Some(frame) = out.last_mut() {
                frame.push(t);
            }
        }
        out
    }

    #[test]
    fn frames_half_a_millisecond_apart_stay_apart() {
        let poses: Vec<(usize, u64)> = (0..10u64)
            .flat_map(|k| (0..4).map(move |d| (d, k * 500_000)))
            .collect();
        let f = frames(&poses);
        assert_eq!(f.len(), 10);
        assert!(f.iter().all(|frame| frame.len() == 4));
    }

    #[test]
    fn poses_of_one_capture_stamped_apart_join_and_duplicates_do_not() {
        // 120 Hz, each drone's pose stamped up to 0.3 ms after the frame's first.
        let poses: Vec<(usize, u64)> = (0..5u64)
            .flat_map(|k| (0..4).map(move |d| (d, k * 8_333_333 + d as u64 * 100_000)))
            .chain([(3, 4 * 8_333_333 + 300_000)])
            .collect();
        let f = frames(&poses);
        assert_eq!(f.len(), 5);
        assert!(f.iter().all(|frame| frame.len() == 4), "{f:?}");
    }
}
