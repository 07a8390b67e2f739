//! `quadtwin replay`: a recording, read as a stream of frames, through the lockstep twin into
//! the sinks.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::{IngestReport, PoseReader, ReadItem, TimeSource};

use crate::check::formation_report;
use crate::engine::{
    Engine, MeasuredPose, OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink,
};
use crate::onboard::{OnboardMatcher, RawOnboard};
use crate::twin_config::TwinConfig;

/// Poses closer in time than this belong to one frame, ns.
const FRAME_TOLERANCE_NS: u64 = 1_000_000;
/// Poses the reading thread hands over at once, and batches it may have in flight: the
/// decoding runs beside the twin, a bounded few thousand poses ahead.
const POSE_BATCH: usize = 1024;
const BATCHES_IN_FLIGHT: usize = 4;

/// What the reading thread hands over, in stream order: names resolved there, so that no
/// strings cross threads for the poses of configured drones (freeing another thread's
/// allocations is slow).
enum Incoming {
    /// A pose of configured drone `drone` at `time_ns`.
    Pose {
        time_ns: u64,
        drone: usize,
        pose: MeasuredPose,
    },
    /// A pose of a body that is no configured drone.
    Unknown { time_ns: u64, body: Arc<str> },
    /// An onboard attitude sample of a configured drone.
    Onboard(RawOnboard),
    /// An onboard sample of a drone that is not configured (its name, for the count).
    OnboardUnknown(String),
    /// A sample of the recorded reference channel: time, (x, y) in m.
    Reference {
        time_ns: u64,
        xy_m: nalgebra::Vector2<f64>,
    },
}

/// Forwards everything to several sinks, in order.
pub struct Fanout<'a>(pub Vec<&'a mut dyn TwinSink>);

impl TwinSink for Fanout<'_> {
    fn setup(&mut self, setup: &TwinSetup) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.setup(setup))
    }
    fn frame(&mut self, frame: &TwinFrame) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.frame(frame))
    }
    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.event(event))
    }
    fn finish(&mut self) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.finish())
    }
    fn onboard(&mut self, sample: &OnboardSample) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.onboard(sample))
    }
}

/// What a replay read and skipped.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayStats {
    /// Frames processed by the twin.
    pub frames: u64,
    /// Onboard samples handed to the sinks, per drone name and kind (`"uav1 setpoint"`).
    pub onboard_samples: BTreeMap<String, u64>,
    /// Skips of the input, by reason (the reader's, plus bodies that are no configured drone).
    pub skips: BTreeMap<String, u64>,
    /// Set when the file ended in the middle of a record (what came before was replayed).
    pub truncated_at_offset: Option<u64>,
    /// The estimated start of the reference (`reference.start = "auto"`).
    pub alignment: Option<crate::align::AlignmentReport>,
}

/// Counts the bytes read, for the progress bar.
struct Counting<R> {
    inner: R,
    bar: ProgressBar,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.bar.inc(n as u64);
        Ok(n)
    }
}

/// Replays the MCAP file at `path` through the twin of `config` into `sink`.
pub fn replay(
    path: &Path,
    config: &TwinConfig,
    sink: &mut dyn TwinSink,
    progress: bool,
) -> anyhow::Result<ReplayStats> {
    let mut matcher = OnboardMatcher::new(sink, config.params.latency_s);
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    // Hidden until the replay has taken a second; indicatif also stays silent off a terminal.
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{spinner} replaying {bar:40} {bytes}/{total_bytes} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut shown = false;
    let reader = Counting {
        inner: BufReader::with_capacity(1 << 16, file),
        bar: bar.clone(),
    };
    let poses = PoseReader::new(reader, config.reader.clone());

    let names: Vec<String> = config
        .scenario
        .drones
        .iter()
        .map(|d| d.name.clone())
        .collect();
    let index: HashMap<&str, usize> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    let mut stats = ReplayStats::default();
    let mut scenario = config.scenario.clone();
    if config.auto_start {
        let (shifted, alignment) = crate::align::align_replay(path, config)?;
        scenario.reference = shifted;
        stats.alignment = Some(alignment);
    }
    let mut engine = Engine::new(scenario, config.params.clone())?;
    let mut unknown: BTreeMap<Arc<str>, u64> = BTreeMap::new();
    let mut duplicates = 0u64;

    let time_source = config.reader.time_source;
    let time_of = move |stamp: Option<quadtwin_ingest::Nanos>, log_time: quadtwin_ingest::Nanos| {
        match time_source {
            TimeSource::HeaderStamp => stamp.unwrap_or(log_time).0,
            TimeSource::LogTime => log_time.0,
        }
    };
    let mut frame: Vec<Option<MeasuredPose>> = vec![None; names.len()];
    let mut frame_time: Option<u64> = None;
    let mut set_up = false;
    let mut onboard_unknown: BTreeMap<String, u64> = BTreeMap::new();
    let mut reference_samples = 0u64;
    if let Some(r) = &config.reference_channel {
        engine.use_recorded_reference(r.window_s);
    }
    let mut onboard_samples: BTreeMap<String, u64> = BTreeMap::new();
    let mut onboard: Vec<RawOnboard> = Vec::new();
    // The file is read and decoded on its own thread; the twin takes the poses in order.
    let (sender, receiver) = std::sync::mpsc::sync_channel(BATCHES_IN_FLIGHT);
    let read_poses = move || -> quadtwin_ingest::Result<IngestReport> {
        let mut poses = poses;
        loop {
            let mut batch = Vec::with_capacity(POSE_BATCH);
            while batch.len() < POSE_BATCH {
                let incoming = match poses.next_item()? {
                    None => break,
                    Some(ReadItem::Pose(pose)) => {
                        let time_ns = time_of(pose.stamp, pose.log_time);
                        match index.get(&*pose.body) {
                            Some(&drone) => Incoming::Pose {
                                time_ns,
                                drone,
                                pose: MeasuredPose {
                                    position_m: pose.position_m.coords,
                                    world_from_body: pose.world_from_body,
                                },
                            },
                            None => Incoming::Unknown {
                                time_ns,
                                body: pose.body,
                            },
                        }
                    }
                    Some(ReadItem::Onboard(sample)) => match index.get(sample.drone.as_str()) {
                        Some(&drone) => Incoming::Onboard(RawOnboard {
                            drone,
                            kind: sample.kind,
                            time_ns: time_of(sample.stamp, sample.log_time),
                            rpy_rad: sample.rpy_rad,
                        }),
                        None => Incoming::OnboardUnknown(sample.drone),
                    },
                    Some(ReadItem::Reference(sample)) => Incoming::Reference {
                        time_ns: time_of(sample.stamp, sample.log_time),
                        xy_m: nalgebra::Vector2::new(sample.position_m.x, sample.position_m.y),
                    },
                };
                batch.push(incoming);
            }
            let last = batch.len() < POSE_BATCH;
            // The receiver is gone only when the twin stopped on an error: stop reading.
            if sender.send(batch).is_err() || last {
                return Ok(poses.into_report());
            }
        }
    };
    let report = std::thread::scope(|scope| -> anyhow::Result<IngestReport> {
        let reader = std::thread::Builder::new()
            .name("mcap-reader".to_owned())
            .spawn_scoped(scope, read_poses)
            .context("starting the MCAP reading thread")?;
        // Owned here, so that an early return drops it and the reading thread stops.
        let mut incoming = receiver.into_iter().flatten();
        loop {
            let next = incoming.next();
            let time = match &next {
                Some(Incoming::Pose { time_ns, .. } | Incoming::Unknown { time_ns, .. }) => {
                    Some(*time_ns)
                }
                Some(Incoming::Onboard(raw)) => {
                    *onboard_samples
                        .entry(format!("{} {}", names[raw.drone], raw.kind))
                        .or_default() += 1;
                    // Handed over once the frames before it are out (below).
                    onboard.push(*raw);
                    continue;
                }
                Some(Incoming::OnboardUnknown(drone)) => {
                    *onboard_unknown.entry(drone.clone()).or_default() += 1;
                    continue;
                }
                Some(Incoming::Reference { time_ns, xy_m }) => {
                    engine.push_reference(*time_ns, *xy_m);
                    reference_samples += 1;
                    continue;
                }
                None => None,
            };
            // A pose beyond the tolerance (or the end of the file) closes the current frame.
            if let Some(t0) = frame_time
                && time.is_none_or(|t| t > t0 + FRAME_TOLERANCE_NS)
            {
                if !set_up {
                    let epoch_ns = t0;
                    matcher.setup(&engine.setup(
                        config.toml.clone(),
                        formation_report(&config.scenario),
                        epoch_ns,
                    ))?;
                    set_up = true;
                }
                if engine.process_frame(t0, &frame, &mut matcher)? {
                    stats.frames += 1;
                }
                frame.iter_mut().for_each(|f| *f = None);
                frame_time = None;
            }
            for raw in onboard.drain(..) {
                matcher.sample(raw)?;
            }
            let (time_ns, i, pose) = match next {
                Some(Incoming::Unknown { body, .. }) => {
                    *unknown.entry(body).or_default() += 1;
                    continue;
                }
                Some(Incoming::Pose {
                    time_ns,
                    drone,
                    pose,
                }) => (time_ns, drone, pose),
                _ => break,
            };
            frame_time.get_or_insert(time_ns);
            if frame[i].is_some() {
                duplicates += 1;
                continue;
            }
            frame[i] = Some(pose);
            // The clock is read once per 256 frames, not per pose (it was ~1 % of the twin's CPU).
            if !shown
                && progress
                && stats.frames % 256 == 0
                && started.elapsed() > Duration::from_secs(1)
            {
                bar.set_draw_target(ProgressDrawTarget::stderr());
                shown = true;
            }
        }
        drop(incoming);
        reader
            .join()
            .map_err(|_| anyhow::anyhow!("the MCAP reading thread panicked"))?
            .map_err(anyhow::Error::from)
    })?;
    if !set_up {
        anyhow::bail!(
            "{}: no pose of a configured drone ({}) found{}",
            path.display(),
            names.join(", "),
            if unknown.is_empty() {
                String::new()
            } else {
                format!(
                    "; bodies seen: {}",
                    unknown.keys().cloned().collect::<Vec<_>>().join(", ")
                )
            }
        );
    }
    if let Some(r) = &config.reference_channel
        && reference_samples == 0
    {
        let why = report.ignored_channels.get(&r.topic).map_or_else(
            || "the recording has no such channel".to_owned(),
            |c| format!("its channel is not read: {}", c.reason),
        );
        anyhow::bail!(
            "{}: reference.kind = \"channel\": no sample of the reference topic {:?} ({why})",
            path.display(),
            r.topic
        );
    }
    engine.finish(&mut matcher)?;
    bar.finish_and_clear();

    for (reason, n) in &report.skip_counts {
        stats.skips.insert(reason.to_string(), *n);
    }
    for (body, n) in unknown {
        stats.skips.insert(
            format!("pose of unknown body {body:?} (not a configured drone)"),
            n,
        );
    }
    if duplicates > 0 {
        stats
            .skips
            .insert("second pose of a drone in one frame".to_owned(), duplicates);
    }
    if matcher.before_first_frame > 0 {
        stats.skips.insert(
            "onboard sample before the first frame".to_owned(),
            matcher.before_first_frame,
        );
    }
    for (drone, n) in onboard_unknown {
        stats.skips.insert(
            format!("onboard sample of unknown drone {drone:?} (not a configured drone)"),
            n,
        );
    }
    stats.onboard_samples = onboard_samples;
    stats.truncated_at_offset = report.truncated_at_offset;
    Ok(stats)
}
