//! `quadtwin replay`: a recording, read as a stream of frames, through the lockstep twin into
//! the sinks.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::{PoseMessage, PoseReader, ReadItem, TimeSource};

use crate::check::formation_report;
use crate::engine::{
    Engine, MeasuredPose, OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink,
};
use crate::onboard::{OnboardMatcher, RawOnboard};
use crate::twin_config::TwinConfig;

/// Poses closer in time than this belong to one frame, ns.
const FRAME_TOLERANCE_NS: u64 = 1_000_000;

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
    let mut poses = PoseReader::new(reader, config.reader.clone());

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
    let mut engine = Engine::new(config.scenario.clone(), config.params.clone())?;
    let mut stats = ReplayStats::default();
    let mut unknown: BTreeMap<String, u64> = BTreeMap::new();
    let mut duplicates = 0u64;

    let time_of = |p: &PoseMessage| match config.reader.time_source {
        TimeSource::HeaderStamp => p.stamp.unwrap_or(p.log_time).0,
        TimeSource::LogTime => p.log_time.0,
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
    loop {
        let next = match poses.next_item()? {
            Some(ReadItem::Pose(pose)) => Some(pose),
            Some(ReadItem::Onboard(sample)) => {
                let time_ns = match config.reader.time_source {
                    TimeSource::HeaderStamp => sample.stamp.unwrap_or(sample.log_time).0,
                    TimeSource::LogTime => sample.log_time.0,
                };
                match index.get(sample.drone.as_str()) {
                    Some(&drone) => {
                        *onboard_samples
                            .entry(format!("{} {}", sample.drone, sample.kind))
                            .or_default() += 1;
                        // Handed over once the frames before it are out (below).
                        onboard.push(RawOnboard {
                            drone,
                            kind: sample.kind,
                            time_ns,
                            rpy_rad: sample.rpy_rad,
                        });
                    }
                    None => *onboard_unknown.entry(sample.drone).or_default() += 1,
                }
                continue;
            }
            Some(ReadItem::Reference(sample)) => {
                let time_ns = match config.reader.time_source {
                    TimeSource::HeaderStamp => sample.stamp.unwrap_or(sample.log_time).0,
                    TimeSource::LogTime => sample.log_time.0,
                };
                let p = sample.position_m;
                engine.push_reference(time_ns, nalgebra::Vector2::new(p.x, p.y));
                reference_samples += 1;
                continue;
            }
            None => None,
        };
        let time = next.as_ref().map(time_of);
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
        let Some(pose) = next else { break };
        let Some(&i) = index.get(pose.body.as_str()) else {
            *unknown.entry(pose.body.clone()).or_default() += 1;
            continue;
        };
        frame_time.get_or_insert(time_of(&pose));
        if frame[i].is_some() {
            duplicates += 1;
            continue;
        }
        let p = pose.position_m;
        frame[i] = Some(MeasuredPose {
            position_m: p.coords,
            world_from_body: pose.world_from_body,
        });
        if !shown && progress && started.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
    }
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
        let why = poses.report().ignored_channels.get(&r.topic).map_or_else(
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

    let report = poses.report();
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
