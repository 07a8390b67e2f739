//! The replay's reading thread: the flight's files read and decoded beside the twin, each item
//! resolved to its drone there, handed over in batches.

use std::sync::mpsc::SyncSender;
use std::sync::{Arc, OnceLock};

use quadtwin_ingest::{FlightReader, IngestReport, Nanos, ReadItem, TimeSource};

use crate::engine::MeasuredPose;
use crate::frames::DroneIndex;
use crate::onboard::RawOnboard;

/// Poses the reading thread hands over at once, and batches it may have in flight: the
/// decoding runs beside the twin, a bounded few thousand poses ahead.
pub(super) const POSE_BATCH: usize = 1024;
pub(super) const BATCHES_IN_FLIGHT: usize = 4;

/// What the reading thread hands over, in stream order: names resolved there, so that no
/// strings cross threads for the poses of configured drones (freeing another thread's
/// allocations is slow).
pub(super) enum Incoming {
    /// A pose of configured drone `drone` at `time`.
    Pose {
        time: Nanos,
        drone: usize,
        pose: MeasuredPose,
    },
    /// A pose of a body that is no configured drone.
    Unknown { time: Nanos, body: Arc<str> },
    /// An onboard attitude sample of a configured drone.
    Onboard(RawOnboard),
    /// An onboard sample of a drone that is not configured (its name, for the count).
    OnboardUnknown(String),
    /// A sample of the recorded reference channel: time, (x, y) in m.
    Reference {
        time: Nanos,
        xy_m: nalgebra::Vector2<f64>,
    },
}

/// The time of an item on the replay's time source.
fn time_of(time_source: TimeSource, stamp: Option<Nanos>, log_time: Nanos) -> Nanos {
    match time_source {
        TimeSource::HeaderStamp => stamp.unwrap_or(log_time),
        TimeSource::LogTime => log_time,
    }
}

/// One item read, resolved to its drone; `first_log_time` is set at the first pose (its log
/// time when part of the file before it could not be read).
fn incoming(
    item: ReadItem,
    poses: &FlightReader,
    index: &DroneIndex,
    time_source: TimeSource,
    first_log_time: &OnceLock<Option<Nanos>>,
) -> Incoming {
    match item {
        ReadItem::Pose(pose) => {
            first_log_time.get_or_init(|| poses.lost_data().then_some(pose.log_time));
            let time = time_of(time_source, pose.stamp, pose.log_time);
            match index.drone(&pose.body) {
                Some(drone) => Incoming::Pose {
                    time,
                    drone,
                    pose: pose.pose,
                },
                None => Incoming::Unknown {
                    time,
                    body: pose.body,
                },
            }
        }
        ReadItem::Onboard(sample) => match index.drone(&sample.drone) {
            Some(drone) => Incoming::Onboard(RawOnboard {
                drone,
                kind: sample.kind,
                time_ns: time_of(time_source, sample.stamp, sample.log_time).0,
                rpy_rad: sample.rpy_rad,
            }),
            None => Incoming::OnboardUnknown(sample.drone),
        },
        ReadItem::Reference(sample) => Incoming::Reference {
            time: time_of(time_source, sample.stamp, sample.log_time),
            xy_m: nalgebra::Vector2::new(sample.position_m.x, sample.position_m.y),
        },
    }
}

/// Reads `poses` to the end (or until the receiver is gone: the twin stopped on an error),
/// handing the items over in batches of [`POSE_BATCH`].
pub(super) fn read_all(
    mut poses: FlightReader,
    index: &DroneIndex,
    time_source: TimeSource,
    first_log_time: &OnceLock<Option<Nanos>>,
    sender: SyncSender<Vec<Incoming>>,
) -> quadtwin_ingest::Result<IngestReport> {
    loop {
        let mut batch = Vec::with_capacity(POSE_BATCH);
        while batch.len() < POSE_BATCH {
            let Some(item) = poses.next_item()? else {
                break;
            };
            batch.push(incoming(item, &poses, index, time_source, first_log_time));
        }
        let last = batch.len() < POSE_BATCH;
        if sender.send(batch).is_err() || last {
            return Ok(poses.into_report());
        }
    }
}
