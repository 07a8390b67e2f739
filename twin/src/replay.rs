//! `quadtwin replay`: a recording, read as a stream of frames, through the lockstep twin into
//! the sinks.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::{FlightSource, IngestReport, Nanos};

use crate::TwinError;
use crate::engine::TwinSink;
use crate::error::Context as _;
use crate::flight_input;
pub use crate::frames::Fanout;
use crate::frames::grouping::{FrameGrouping, Placement};
use crate::frames::{DroneIndex, FrameBuilder, FramePipeline};
use crate::onboard::{OnboardMatcher, RawOnboard};
use crate::twin_config::TwinConfig;

mod reading;

use reading::{BATCHES_IN_FLIGHT, Incoming};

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
    replay_flight(source, config, sink, options).map_err(TwinError::input)
}

fn replay_flight(
    source: &FlightSource,
    config: &TwinConfig,
    sink: &mut dyn TwinSink,
    options: ReplayOptions,
) -> crate::error::Result<ReplayStats> {
    let label = source.label();
    let missing = if options.allow_missing_drones {
        flight_input::scan_for_missing(source, config)?
    } else {
        Vec::new()
    };
    let config = if missing.is_empty() {
        Cow::Borrowed(config)
    } else {
        Cow::Owned(
            flight_input::without_drones(config, &missing)
                .with_context(|| format!("{label}: --allow-missing-drones"))?,
        )
    };
    let config = config.as_ref();
    let progress = Progress::new(source, options.progress);
    let (poses, recording_start_ns) = flight_input::open(
        source,
        &flight_input::reader_options(source, config),
        &progress.bar,
    )?;
    // The reader has applied the config's renames (by topic, frame id or body name).
    let index = DroneIndex::new(drone_names(config), None);
    // The log time of the first pose read, set by the reading thread before it hands it over,
    // when part of the file before it could not be read (else the first frame is the start).
    let first_log_time = OnceLock::new();
    let mut matcher = OnboardMatcher::new(sink, config.params.latency_s);
    let mut run = ReplayRun {
        pipeline: FramePipeline::new(
            config,
            config.reference_channel.as_ref().map(|r| r.window_s),
            !options.skip_diagnosis,
        )?,
        grouping: FrameGrouping::new(index.len()),
        frame: FrameBuilder::new(index.len()),
        matcher: &mut matcher,
        onboard: Vec::new(),
        counts: RunCounts::default(),
        recording_start: recording_start_ns.map(Nanos),
        first_log_time: &first_log_time,
        progress,
    };
    // The file is read and decoded on its own thread; the twin takes the poses in order.
    let (sender, receiver) = std::sync::mpsc::sync_channel(BATCHES_IN_FLIGHT);
    let time_source = config.reader.time_source;
    let report = std::thread::scope(|scope| -> crate::error::Result<IngestReport> {
        let reader = std::thread::Builder::new()
            .name("mcap-reader".to_owned())
            .spawn_scoped(scope, || {
                reading::read_all(poses, &index, time_source, &first_log_time, sender)
            })
            .context("starting the MCAP reading thread")?;
        // Owned here, so that an early return drops it and the reading thread stops.
        let mut incoming = receiver.into_iter().flatten();
        while run.take(incoming.next(), &index)? {}
        drop(incoming);
        reader
            .join()
            .map_err(|_| crate::TwinError::Sink("the MCAP reading thread panicked".to_owned()))?
            .map_err(crate::TwinError::from)
    })?;
    run.check_input(&label, config, &index, &report)?;
    if run.pipeline.is_aligning() {
        // The flight ended within the estimate's window: estimated from what there is.
        run.pipeline
            .finish(run.matcher)
            .with_context(|| format!("{label}: {}", config.origin))?;
    } else {
        run.pipeline.finish(run.matcher)?;
    }
    run.progress.bar.finish_and_clear();
    Ok(run.stats(missing, &report))
}

/// The configured drones' names, in config order.
fn drone_names(config: &TwinConfig) -> Vec<String> {
    config
        .scenario
        .drones
        .iter()
        .map(|d| d.name.clone())
        .collect()
}

/// The progress bar, hidden until the replay has taken a second; indicatif also stays silent
/// off a terminal.
struct Progress {
    bar: ProgressBar,
    enabled: bool,
    started: Instant,
    shown: bool,
}

impl Progress {
    fn new(source: &FlightSource, enabled: bool) -> Self {
        let bar = ProgressBar::with_draw_target(
            Some(source.bytes_on_disk()),
            ProgressDrawTarget::hidden(),
        );
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} replaying {bar:40} {bytes}/{total_bytes} ({eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self {
            bar,
            enabled,
            started: Instant::now(),
            shown: false,
        }
    }

    /// Shows the bar once the replay has taken a second. The clock is read once per 256
    /// frames, not per pose (it was ~1 % of the twin's CPU).
    fn tick(&mut self, frames: u64) {
        if !self.shown
            && self.enabled
            && frames.is_multiple_of(256)
            && self.started.elapsed() > Duration::from_secs(1)
        {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
    }
}

/// What the replay counted beside the frames.
#[derive(Default)]
struct RunCounts {
    onboard_samples: BTreeMap<String, u64>,
    onboard_unknown: BTreeMap<String, u64>,
    reference_samples: u64,
}

/// The replay's loop state: the pipeline, the frame being grouped, the onboard samples
/// waiting for the frames before them.
struct ReplayRun<'r, 's> {
    pipeline: FramePipeline,
    grouping: FrameGrouping,
    frame: FrameBuilder,
    matcher: &'r mut OnboardMatcher<'s>,
    /// Onboard samples read since the last pose, handed over once the frames before them are.
    onboard: Vec<RawOnboard>,
    counts: RunCounts,
    recording_start: Option<Nanos>,
    first_log_time: &'r OnceLock<Option<Nanos>>,
    progress: Progress,
}

impl ReplayRun<'_, '_> {
    /// Takes the next item (`None`: the end of the file); `Ok(false)` at the end.
    fn take(&mut self, next: Option<Incoming>, index: &DroneIndex) -> crate::error::Result<bool> {
        let (time, drone) = match &next {
            Some(Incoming::Pose { time, drone, .. }) => (*time, Some(*drone)),
            Some(Incoming::Unknown { time, .. }) => (*time, None),
            Some(Incoming::Onboard(raw)) => {
                let key = format!("{} {}", index.names()[raw.drone], raw.kind);
                *self.counts.onboard_samples.entry(key).or_default() += 1;
                self.onboard.push(*raw);
                return Ok(true);
            }
            Some(Incoming::OnboardUnknown(drone)) => {
                *self
                    .counts
                    .onboard_unknown
                    .entry(drone.clone())
                    .or_default() += 1;
                return Ok(true);
            }
            Some(Incoming::Reference { time, xy_m }) => {
                self.pipeline.push_reference(*time, *xy_m);
                self.counts.reference_samples += 1;
                return Ok(true);
            }
            None => {
                self.close_frame()?;
                self.pass_onboard()?;
                return Ok(false);
            }
        };
        // A pose of the next capture (or the end of the file) closes the current frame.
        let placement = self.grouping.place(drone, time);
        if placement == Placement::CloseThenJoin {
            self.close_frame()?;
        }
        self.pass_onboard()?;
        match next {
            Some(Incoming::Unknown { body, .. }) => self.frame.unknown(&body),
            // A duplicate (the drone's slot is taken at this time) is counted by `put`.
            Some(Incoming::Pose { drone, pose, .. }) if self.frame.put(drone, pose) => {
                self.grouping.joined(Some(drone), time);
                self.progress.tick(self.pipeline.frames());
            }
            _ => {}
        }
        Ok(true)
    }

    /// Hands the open frame to the twin (setting the sinks up at the first).
    fn close_frame(&mut self) -> crate::error::Result<()> {
        let Some(t0) = self.grouping.frame_time() else {
            return Ok(());
        };
        if !self.pipeline.is_set_up() {
            let first_log = self.first_log_time.get().copied().flatten();
            self.pipeline
                .set_time_origin(time_origin(t0, first_log, self.recording_start));
        }
        self.pipeline
            .process(t0, self.frame.poses(), self.matcher)?;
        self.frame.clear();
        self.grouping.closed();
        Ok(())
    }

    /// The onboard samples read before this point, to the matcher.
    fn pass_onboard(&mut self) -> crate::error::Result<()> {
        for raw in self.onboard.drain(..) {
            self.matcher.sample(raw)?;
        }
        Ok(())
    }

    /// The errors of a flight that gave the twin nothing to work on: no pose of a configured
    /// drone, no sample of the recorded reference, configured drones never seen.
    fn check_input(
        &self,
        label: &str,
        config: &TwinConfig,
        index: &DroneIndex,
        report: &IngestReport,
    ) -> crate::error::Result<()> {
        if !self.pipeline.is_set_up() {
            let unknown = &self.frame.counts().unknown_bodies;
            return Err(crate::TwinError::Flight(format!(
                "{label}: no pose of a configured drone ({}) found{}{}",
                index.names().join(", "),
                flight_input::why_no_pose(report),
                if unknown.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; bodies seen: {}",
                        unknown.keys().cloned().collect::<Vec<_>>().join(", ")
                    )
                }
            )));
        }
        if let Some(r) = &config.reference_channel
            && self.counts.reference_samples == 0
        {
            let why = report.ignored_channels.get(&r.topic).map_or_else(
                || "the recording has no such channel".to_owned(),
                |c| format!("its channel is not read: {}", c.reason),
            );
            return Err(crate::TwinError::Flight(format!(
                "{label}: reference.kind = \"channel\": no sample of the reference topic {:?} \
                 ({why})",
                r.topic
            )));
        }
        let never_seen = flight_input::missing_drones(config, report);
        if !never_seen.is_empty() {
            return Err(flight_input::missing_error(
                label,
                config,
                &never_seen,
                report,
            ));
        }
        Ok(())
    }

    /// What the replay read and skipped.
    fn stats(self, missing_drones: Vec<String>, report: &IngestReport) -> ReplayStats {
        let mut skips = flight_input::input_skips(report);
        let poses = self.frame.counts();
        for (body, n) in &poses.unknown_bodies {
            skips.insert(
                format!("pose of unknown body {body:?} (not a configured drone)"),
                *n,
            );
        }
        if poses.duplicate_poses > 0 {
            skips.insert(
                "second pose of a drone in one frame".to_owned(),
                poses.duplicate_poses,
            );
        }
        if self.matcher.before_first_frame > 0 {
            skips.insert(
                "onboard sample before the first frame".to_owned(),
                self.matcher.before_first_frame,
            );
        }
        for (drone, n) in self.counts.onboard_unknown {
            skips.insert(
                format!("onboard sample of unknown drone {drone:?} (not a configured drone)"),
                n,
            );
        }
        let frames = self.pipeline.frames();
        ReplayStats {
            frames,
            onboard_samples: self.counts.onboard_samples,
            skips,
            truncated_at_offset: report.truncated_at_offset,
            input_read: crate::input_status::InputRead::new(report, frames),
            missing_drones,
        }
    }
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
