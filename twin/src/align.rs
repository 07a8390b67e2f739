//! `reference.start = "auto"` in replay: a first pass over the recording reads the leaders'
//! positions, and [`estimate_start`] fits when the reference started (the whole flight is used).

use std::collections::HashMap;

use anyhow::Context as _;
use nalgebra::Vector2;
use quadtwin_ingest::{FlightReader, FlightSource, ReadItem, TimeSource};
use quadtwin_model::alignment::{LeaderTrack, TimeShift, estimate_start};
use quadtwin_model::reference::Reference;
use serde::Serialize;

use crate::twin_config::TwinConfig;

/// The estimated start, as reported (`reference_alignment` of the JSON report).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlignmentReport {
    /// Flight time (from the first frame) of the reference's time 0, s.
    pub offset_s: f64,
    /// Its standard uncertainty, s.
    pub sigma_s: f64,
    /// RMS of the leaders' reference error at the estimate, m.
    pub rms_error_m: f64,
    /// Leader samples fitted.
    pub samples: usize,
    /// When the first leader started moving, s.
    pub onset_s: f64,
}

impl From<TimeShift> for AlignmentReport {
    fn from(s: TimeShift) -> Self {
        Self {
            offset_s: s.offset_s,
            sigma_s: s.sigma_s,
            rms_error_m: s.rms_error_m,
            samples: s.samples,
            onset_s: s.onset_s,
        }
    }
}

/// Reads the leaders of `config` from the flight of `source` and estimates the start of its
/// reference; returns the reference shifted accordingly and the estimate.
pub fn align_replay(
    source: &FlightSource,
    config: &TwinConfig,
) -> anyhow::Result<(Reference, AlignmentReport)> {
    let scenario = &config.scenario;
    let graph = &scenario.graph;
    let index: HashMap<&str, usize> = scenario
        .drones
        .iter()
        .enumerate()
        .map(|(i, d)| (d.name.as_str(), i))
        .collect();
    let mut tracks: Vec<LeaderTrack> = (0..graph.len())
        .filter(|&i| graph.is_leader(i))
        .map(|i| LeaderTrack {
            name: scenario.drones[i].name.clone(),
            offset_m: scenario.drones[i].offset_m,
            samples: Vec::new(),
        })
        .collect();
    let track_of: HashMap<usize, usize> = (0..graph.len())
        .filter(|&i| graph.is_leader(i))
        .enumerate()
        .map(|(k, i)| (i, k))
        .collect();
    let mut poses = FlightReader::open(source, &config.reader)?;
    let mut first_ns: Option<u64> = None;
    let mut raw: Vec<(usize, u64, Vector2<f64>)> = Vec::new();
    while let Some(item) = poses.next_item()? {
        let ReadItem::Pose(pose) = item else {
            continue;
        };
        let Some(&drone) = index.get(&*pose.body) else {
            continue;
        };
        let time_ns = match config.reader.time_source {
            TimeSource::HeaderStamp => pose.stamp.unwrap_or(pose.log_time).0,
            TimeSource::LogTime => pose.log_time.0,
        };
        // The twin's flight time starts at the first pose of a configured drone.
        first_ns.get_or_insert(time_ns);
        if let Some(&k) = track_of.get(&drone) {
            let p = pose.position_m.coords;
            raw.push((k, time_ns, Vector2::new(p.x, p.y)));
        }
    }
    let first_ns = first_ns.unwrap_or(0);
    for (k, time_ns, p) in raw {
        let t = (i128::from(time_ns) - i128::from(first_ns)) as f64 * 1e-9;
        tracks[k].samples.push((t, p));
    }
    let shift = estimate_start(&scenario.reference, &tracks, None)
        .with_context(|| format!("{}: {}", source.label(), config.origin))?;
    let shifted = Reference::Shifted {
        offset_s: shift.offset_s,
        inner: Box::new(scenario.reference.clone()),
    };
    Ok((shifted, shift.into()))
}
