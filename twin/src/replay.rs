//! `quadtwin replay`: a recording, read as a stream of frames, through the lockstep twin into
//! the sinks.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::{FlightSource, IngestReport, Nanos, ReadItem, TimeSource};

use crate::TwinError;
use crate::check::formation_report;
use crate::diagnosis::sink::{Diagnoser, DiagnosisState};
use crate::engine::{
    Engine, MeasuredPose, OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink,
};
use crate::flight_input;
use crate::onboard::{OnboardMatcher, RawOnboard};
use crate::twin_config::TwinConfig;

mod frames;

use frames::{FrameGrouping, Placement};

/// Poses the reading thread hands over at once, and batches it may have in flight: the
/// decoding runs beside the twin, a bounded few thousand poses ahead.
const POSE_BATCH: usize = 1024;
const BATCHES_IN_FLIGHT: usize = 4;

/// What the reading thread hands over, in stream order: names resolved there, so that no
/// strings cross threads for the poses of configured drones (freeing another thread's
/// allocations is slow).
enum Incoming {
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
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> anyhow::Result<()> {
        self.0.iter_mut().try_for_each(|s| s.aligned(alignment))
    }

    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> anyhow::Result<()> {
        self.0
            .iter_mut()
            .try_for_each(|s| s.diagnosis(event, diagnosis))
    }

    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> anyhow::Result<()> {
        self.0
            .iter_mut()
            .try_for_each(|s| s.monitor_note(time_s, text, warning))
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
    /// How much of the file was read: complete or partial, and what was not.
    pub input_read: crate::input_status::InputRead,
    /// Configured drones without a pose in the recording, left out of the twin
    /// (`--allow-missing-drones`).
    pub missing_drones: Vec<String>,
}

impl ReplayStats {
    /// Adds what the replay learnt of its input to `report` (made by the report sink): the
    /// skips, a cut-off file, how much was read, the drones left out and the bag's description.
    pub fn fill_report(&self, report: &mut crate::report::Report, source: &FlightSource) {
        report.input_skips = self.skips.clone();
        if let Some(offset) = self.truncated_at_offset {
            report.input_skips.insert(
                format!("truncated file: the last record, at byte {offset}, is cut off"),
                1,
            );
        }
        report.missing_drones = self.missing_drones.clone();
        report.recording = flight_input::recording_info(source);
        report.input_read = Some(self.input_read.clone());
    }
}

/// How a replay treats its input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Show a progress bar (on a terminal, once the replay takes a second).
    pub progress: bool,
    /// Leave configured drones without a pose out of the twin instead of failing
    /// (see [`crate::flight_input`]).
    pub allow_missing_drones: bool,
    /// Leave the deviations undiagnosed (see [`crate::diagnosis`]): for replays that only
    /// collect frames, such as the calibration's.
    pub skip_diagnosis: bool,
}

/// Replays the flight of `source` (one MCAP file, several, or a rosbag2 bag) through the twin
/// of `config` into `sink`; what fails is the input's ([`TwinError::Input`]).
pub fn replay(
    source: &FlightSource,
    config: &TwinConfig,
    sink: &mut dyn TwinSink,
    options: ReplayOptions,
) -> Result<ReplayStats, TwinError> {
    replay_flight(source, config, sink, options).map_err(|e| TwinError::input(&*e))
}

fn replay_flight(
    source: &FlightSource,
    config: &TwinConfig,
    sink: &mut dyn TwinSink,
    options: ReplayOptions,
) -> anyhow::Result<ReplayStats> {
    let label = source.label();
    let missing = if options.allow_missing_drones {
        flight_input::scan_for_missing(source, config)?
    } else {
        Vec::new()
    };
    let reduced;
    let config = if missing.is_empty() {
        config
    } else {
        reduced = flight_input::without_drones(config, &missing)
            .with_context(|| format!("{label}: --allow-missing-drones"))?;
        &reduced
    };
    let progress = options.progress;
    let mut diagnosis = DiagnosisState::new(&config.scenario, &config.params);
    let mut diagnoser = Diagnoser {
        inner: sink,
        state: &mut diagnosis,
    };
    let sink: &mut dyn TwinSink = if options.skip_diagnosis {
        diagnoser.inner
    } else {
        &mut diagnoser
    };
    let mut matcher = OnboardMatcher::new(sink, config.params.latency_s);
    // Hidden until the replay has taken a second; indicatif also stays silent off a terminal.
    let bar =
        ProgressBar::with_draw_target(Some(source.bytes_on_disk()), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{spinner} replaying {bar:40} {bytes}/{total_bytes} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut shown = false;
    let (poses, recording_start_ns) =
        flight_input::open(source, &flight_input::reader_options(source, config), &bar)?;
    // The log time of the first pose read, set by the reading thread before it hands it over,
    // when part of the file before it could not be read (else the first frame is the start).
    let first_log_time = std::sync::OnceLock::new();
    let first_log_time = &first_log_time;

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
    let mut engine = Engine::new(config.scenario.clone(), config.params.clone())?;
    if config.auto_start {
        engine.align_start_automatically();
    }
    let mut unknown: BTreeMap<Arc<str>, u64> = BTreeMap::new();
    let mut duplicates = 0u64;

    let time_source = config.reader.time_source;
    let time_of = move |stamp: Option<Nanos>, log_time: Nanos| match time_source {
        TimeSource::HeaderStamp => stamp.unwrap_or(log_time),
        TimeSource::LogTime => log_time,
    };
    let mut frame: Vec<Option<MeasuredPose>> = vec![None; names.len()];
    let mut grouping = FrameGrouping::new(names.len());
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
                        first_log_time.get_or_init(|| poses.lost_data().then_some(pose.log_time));
                        let time = time_of(pose.stamp, pose.log_time);
                        match index.get(&*pose.body) {
                            Some(&drone) => Incoming::Pose {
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
                    Some(ReadItem::Onboard(sample)) => match index.get(sample.drone.as_str()) {
                        Some(&drone) => Incoming::Onboard(RawOnboard {
                            drone,
                            kind: sample.kind,
                            time_ns: time_of(sample.stamp, sample.log_time).0,
                            rpy_rad: sample.rpy_rad,
                        }),
                        None => Incoming::OnboardUnknown(sample.drone),
                    },
                    Some(ReadItem::Reference(sample)) => Incoming::Reference {
                        time: time_of(sample.stamp, sample.log_time),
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
                Some(Incoming::Pose { time, .. } | Incoming::Unknown { time, .. }) => Some(*time),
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
                Some(Incoming::Reference { time, xy_m }) => {
                    engine.push_reference(*time, *xy_m);
                    reference_samples += 1;
                    continue;
                }
                None => None,
            };
            // A pose of the next capture (or the end of the file) closes the current frame.
            let drone = match &next {
                Some(Incoming::Pose { drone, .. }) => Some(*drone),
                _ => None,
            };
            let placement = time.map_or(Placement::CloseThenJoin, |t| grouping.place(drone, t));
            if let Some(t0) = grouping.frame_time()
                && placement == Placement::CloseThenJoin
            {
                if !set_up {
                    let epoch = time_origin(
                        t0,
                        first_log_time.get().copied().flatten(),
                        recording_start_ns.map(Nanos),
                    );
                    engine.set_time_origin(epoch);
                    matcher.setup(&engine.setup(
                        config.toml.clone(),
                        formation_report(&config.scenario),
                        epoch.0,
                    ))?;
                    set_up = true;
                }
                if engine.process_frame(t0, &frame, &mut matcher)? {
                    stats.frames += 1;
                }
                frame.iter_mut().for_each(|f| *f = None);
                grouping.closed();
            }
            for raw in onboard.drain(..) {
                matcher.sample(raw)?;
            }
            let (time, i, pose) = match next {
                Some(Incoming::Unknown { body, .. }) => {
                    *unknown.entry(body).or_default() += 1;
                    continue;
                }
                Some(Incoming::Pose { time, drone, pose }) => (time, drone, pose),
                _ => break,
            };
            if placement == Placement::Duplicate {
                duplicates += 1;
                continue;
            }
            grouping.joined(Some(i), time);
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
            "{label}: no pose of a configured drone ({}) found{}{}",
            names.join(", "),
            flight_input::why_no_pose(&report),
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
            "{label}: reference.kind = \"channel\": no sample of the reference topic {:?} ({why})",
            r.topic
        );
    }
    let never_seen = flight_input::missing_drones(config, &report);
    if !never_seen.is_empty() {
        return Err(flight_input::missing_error(
            &label,
            config,
            &never_seen,
            &report,
        ));
    }
    if engine.is_aligning() {
        // The flight ended within the estimate's window: estimated from what there is.
        engine
            .finish(&mut matcher)
            .with_context(|| format!("{label}: {}", config.origin))?;
    } else {
        engine.finish(&mut matcher)?;
    }
    bar.finish_and_clear();

    stats.skips = flight_input::input_skips(&report);
    stats.missing_drones = missing;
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
    stats.input_read = crate::input_status::InputRead::new(&report, stats.frames);
    Ok(stats)
}

/// Flight time 0 on the clock of the frames: the first frame's time `first_frame`, moved back
/// by however much later than the recording's own start (the summary's statistics) the first
/// pose read was logged, when `first_log` is given (part of the file before it was lost) —
/// so that a lost first chunk does not shift flight time, and with it the reference's phase.
/// Otherwise (or without the statistics) the first frame.
fn time_origin(
    first_frame: Nanos,
    first_log: Option<Nanos>,
    recording_start: Option<Nanos>,
) -> Nanos {
    match (first_log, recording_start) {
        (Some(first), Some(start)) if first > start => {
            Nanos(first_frame.0.saturating_sub(first.0 - start.0))
        }
        _ => first_frame,
    }
}
