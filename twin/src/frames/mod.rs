//! One frame pipeline for replay and live: measured poses onto the configured drones, into
//! frames, through the lockstep twin, out to the sinks.
//!
//! - [`DroneIndex`]: which configured drone a body is (by its name, or a rename of the config).
//! - [`FrameBuilder`]: one frame's poses, one per drone, with the poses that do not fit counted
//!   ([`PoseCounts`]: unknown bodies, second poses of a drone, untracked bodies).
//! - [`grouping`]: a stream of single poses (a recording) grouped into frames by their capture
//!   stamps; a live NatNet frame is one frame already (its clock is
//!   [`crate::live::assemble`]'s).
//! - [`FramePipeline`]: the engine, set up once at construction, and the deviations'
//!   diagnosis in front of the sinks; the sinks' set-up at the first frame, with the flight's
//!   time origin.
//! - [`Fanout`]: several sinks as one.
//!
//! Replay ([`crate::replay`]) and live ([`crate::live`]) add only what is their own: the
//! reading thread, onboard samples and the input's verdicts; the network, the stream's clock,
//! the raw recording, stalls and the terminal.

mod fanout;
pub mod grouping;
mod pipeline;

use std::collections::{BTreeMap, HashMap};

use quadtwin_ingest::Nanos;
use serde::Serialize;

use crate::engine::MeasuredPose;
pub use fanout::Fanout;
pub use pipeline::FramePipeline;

/// One frame for the twin: a time and each configured drone's pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The frame's time on the input's clock (recording or twin time).
    pub time: Nanos,
    /// Per drone, in config order; `None` when missing or not tracked.
    pub poses: Vec<Option<MeasuredPose>>,
}

/// Which configured drone a body is: its own name, or the body a rename of the config gives
/// it (`[[drones]] source`).
#[derive(Debug, Clone)]
pub struct DroneIndex {
    names: Vec<String>,
    of_body: HashMap<String, usize>,
}

impl DroneIndex {
    /// The drones `names` (config order), bodies renamed by `renames` (body → drone name);
    /// renames to no configured drone are ignored.
    pub fn new(names: Vec<String>, renames: Option<&BTreeMap<String, String>>) -> Self {
        let mut of_body: HashMap<String, usize> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        for (body, drone) in renames.into_iter().flatten() {
            if let Some(i) = names.iter().position(|d| d == drone) {
                of_body.insert(body.clone(), i);
            }
        }
        Self { names, of_body }
    }

    /// The drone that body `name` is.
    pub fn drone(&self, name: &str) -> Option<usize> {
        self.of_body.get(name).copied()
    }

    /// The drones' names, in config order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of drones.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are no drones.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// Poses that went into no frame, counted.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PoseCounts {
    /// Poses with the tracking-valid flag clear (treated as missing).
    pub untracked_poses: u64,
    /// A second pose of one drone in a frame (ignored).
    pub duplicate_poses: u64,
    /// Poses of bodies that are no configured drone, by name.
    pub unknown_bodies: BTreeMap<String, u64>,
}

/// The frame being assembled: one slot per drone, and what did not fit.
#[derive(Debug, Clone)]
pub struct FrameBuilder {
    poses: Vec<Option<MeasuredPose>>,
    counts: PoseCounts,
}

impl FrameBuilder {
    /// An empty frame of `drones` drones.
    pub fn new(drones: usize) -> Self {
        Self {
            poses: vec![None; drones],
            counts: PoseCounts::default(),
        }
    }

    /// Puts drone `i`'s pose in the frame; a second one is counted and ignored (`false`), as
    /// is a drone index past the frame's drones.
    pub fn put(&mut self, i: usize, pose: MeasuredPose) -> bool {
        match self.poses.get_mut(i) {
            Some(slot @ None) => {
                *slot = Some(pose);
                true
            }
            Some(Some(_)) => {
                self.counts.duplicate_poses += 1;
                false
            }
            None => false,
        }
    }

    /// Counts a pose of `body`, which is no configured drone.
    pub fn unknown(&mut self, body: &str) {
        match self.counts.unknown_bodies.get_mut(body) {
            Some(n) => *n += 1,
            None => {
                self.counts.unknown_bodies.insert(body.to_owned(), 1);
            }
        }
    }

    /// Counts a pose of a drone that was not tracked (missing from the frame).
    pub fn untracked(&mut self) {
        self.counts.untracked_poses += 1;
    }

    /// An empty frame of `drones` drones, counting on from `counts` (a frame built at a time,
    /// with [`Self::finish`]).
    pub fn counting_on(drones: usize, counts: PoseCounts) -> Self {
        Self {
            poses: vec![None; drones],
            counts,
        }
    }

    /// The frame at `time`, and the counts so far.
    pub fn finish(self, time: Nanos) -> (Frame, PoseCounts) {
        let frame = Frame {
            time,
            poses: self.poses,
        };
        (frame, self.counts)
    }

    /// The frame's poses so far.
    pub fn poses(&self) -> &[Option<MeasuredPose>] {
        &self.poses
    }

    /// Empties the frame for the next one.
    pub fn clear(&mut self) {
        self.poses.iter_mut().for_each(|p| *p = None);
    }

    /// What did not fit, so far.
    pub fn counts(&self) -> &PoseCounts {
        &self.counts
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::{Point3, UnitQuaternion};

    use super::*;

    fn pose(x: f64) -> MeasuredPose {
        MeasuredPose::new(Point3::new(x, 0.0, 1.0), UnitQuaternion::identity())
    }

    #[test]
    fn bodies_by_name_or_rename_and_renames_to_no_drone_ignored() {
        let renames = BTreeMap::from([
            ("Rigid Body 2".to_owned(), "uav2".to_owned()),
            ("wand".to_owned(), "uav9".to_owned()),
        ]);
        let index = DroneIndex::new(vec!["uav1".into(), "uav2".into()], Some(&renames));
        assert_eq!(index.drone("uav1"), Some(0));
        assert_eq!(index.drone("Rigid Body 2"), Some(1));
        assert_eq!(index.drone("uav2"), Some(1));
        assert_eq!(index.drone("wand"), None);
        assert_eq!(index.len(), 2);
    }

    #[test]
    fn a_second_pose_of_a_drone_and_unknown_bodies_are_counted_not_kept() {
        let mut frame = FrameBuilder::new(2);
        assert!(frame.put(1, pose(1.0)));
        assert!(!frame.put(1, pose(2.0)));
        assert!(!frame.put(5, pose(3.0)), "no such drone");
        frame.unknown("wand");
        frame.unknown("wand");
        frame.untracked();
        assert_eq!(frame.poses(), &[None, Some(pose(1.0))]);
        let (taken, counts) = frame.finish(Nanos(42));
        assert_eq!(taken.time, Nanos(42));
        assert_eq!(taken.poses, vec![None, Some(pose(1.0))]);
        assert_eq!((counts.duplicate_poses, counts.untracked_poses), (1, 1));
        assert_eq!(counts.unknown_bodies.get("wand"), Some(&2));
        // The next frame counts on.
        let mut next = FrameBuilder::counting_on(2, counts);
        next.unknown("wand");
        next.clear();
        assert_eq!(next.counts().unknown_bodies.get("wand"), Some(&3));
    }
}
