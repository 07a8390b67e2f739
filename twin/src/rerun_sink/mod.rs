//! The twin's Rerun output: a [`TwinSink`] that logs every frame and event of a replay to a
//! `.rrd` file, a viewer it spawns, a viewer it connects to over gRPC,
//! and/or a web viewer it serves (`--serve-web`, [`web`]) — several at once — with quadtwin's
//! viewer layout (`quadtwin_blueprints`) sent along.
//!
//! The layout opens on what went wrong (the Overview, the tab of the first drone to deviate,
//! residual plots whose y range holds the threshold and the peak), so it is sent once the events
//! are known: at the end for a file; a viewer watching live gets it at the start and again each
//! time a deviation has ended, and at the end.
//!
//! Frames are buffered and each batch is sent column-wise with `send_columns`, one chunk per
//! entity, so memory stays bounded whatever the flight length and logging costs nanoseconds per
//! value instead of microseconds per `log` call. A batch is sent after [`BatchLimits::LIVE`]
//! (512 frames or 1 s of flight time) when a viewer watches (`--spawn`, `--connect`,
//! `--serve-web`), after
//! [`BatchLimits::FILE`] (4096 frames or 20 s) when only a file is written: Rerun's cost is
//! mostly per chunk, and larger chunks make a 2.5× faster and 13 % smaller file. A batch's rows
//! are in time order, so its chunks are built without Rerun's re-sort (`batch::send_in_order`).
//! The `.rrd` file is written by Rerun's encoder on a writer thread of ours behind a short
//! queue ([`file`]), whose back-pressure bounds the memory; `--save-compression off`
//! ([`SaveCompression`]) leaves its chunks uncompressed.
//!
//! Application id `quadtwin` ([`quadtwin_blueprints::APPLICATION_ID`]); the recording is named
//! after the flight. Two timelines: `flight_time` (duration, seconds from the first message)
//! and `log_time` (timestamp, the recording's clock in ns). Angles are logged in degrees,
//! everything else in SI units.
//!
//! # Entity tree
//!
//! | entity | archetype | when | what |
//! |---|---|---|---|
//! | `world` | ViewCoordinates | static | Z up, right-handed |
//! | `world/drones/<drone>` | Transform3D | per frame | translation and quaternion world_from_body (the last measurement while it is missing) |
//! | `world/drones/<drone>/body` | Boxes3D | static | the hull, labelled with the drone's name (and "leader") |
//! | `world/drones/<drone>/arms` | LineStrips3D | static | two 0.30 m diagonals (X configuration) and a nose along body +x |
//! | `world/trails/<drone>` | Points3D | per measured frame | the measured position, in world coordinates; the blueprint shows the last few seconds as a trail (it is not under `world/drones/<drone>`, whose transform would move it) |
//! | `world/reference` | Points3D | per frame | the reference r(t) |
//! | `world/desired/<drone>` | Points3D | per frame | the drone's slot r(t) + d_i0 |
//! | `world/edges` | LineStrips3D | per frame | one segment per formation edge, green at the desired distance, yellow at 5 cm off, red from [`EDGE_ERROR_RED_M`] |
//! | `plots/<drone>/pitch/measured` | Scalars | per measured frame | measured pitch, ° |
//! | `plots/<drone>/pitch/twin` | Scalars ×2 | per frame | [predicted, desired] pitch, ° |
//! | `plots/<drone>/roll/measured`, `plots/<drone>/roll/twin` | Scalars, Scalars ×2 | likewise | roll, ° |
//! | `plots/<drone>/residual` | Scalars ×2 | per measured frame | measured − predicted [pitch, roll], ° |
//! | `plots/<drone>/residual/threshold` | Scalars ×2 | first and last frame of each batch | [+, −] the deviation threshold, ° |
//! | `plots/<drone>/formation_error` | Scalars ×2 | per frame | formation error e_i (eq. 5) [x, y], m |
//! | `plots/<drone>/u` | Scalars ×2 | per frame | formation command u (eqs. 15, 23) [x, y], m/s² |
//! | `plots/<drone>/{pitch,roll}/onboard_{estimate,setpoint}` | Scalars | per onboard sample, when the recording has them | see [`crate::rerun_onboard`], ° |
//! | `plots/<drone>/disturbance_n` | Scalars | per frame | \|estimated external force\|, N |
//! | `plots/formation/distance` | Scalars × edges | per frame | distance between the drones of each edge, in `TwinSetup::edges` order, m |
//! | `overview/residual/<drone>` | Scalars | per measured frame | max(\|residual pitch\|, \|residual roll\|), ° (the threshold applies to each) |
//! | `overview/residual/threshold` | Scalars | first and last frame of each batch | the deviation threshold, ° |
//! | `overview/formation_error/<drone>` | Scalars | per frame | \|e_i\| (eq. 5), m |
//! | `overview/deviation/<drone>` | Scalars | every [`events::BAR_STEP_S`] of each deviation, logged when it ends | the drone's lane height (`quadtwin_blueprints::deviation_lane`): drawn as points in its colour, a bar while it deviated |
//! | `overview/deviation/not_judged` | Scalars | every [`events::BAR_STEP_S`] of each span a drone was not judged, logged when it ends | the drone's lane height, grey points (see `engine::judging`) |
//! | `overview/status` | TextDocument | static, re-logged when an alert ends and at the end | a line per drone: healthy, or each deviation and external force with its span and peak; mocap counts (markdown) |
//! | `events/alerts` | TextLog | at each event's start | deviations and external forces (`TwinEvent::describe`), WARN |
//! | `events/mocap` | TextLog | at each event's (or burst's) start | glitches and tracking losses one line each; dropouts less than [`events::DROPOUT_BURST_GAP_S`] apart one line per burst, INFO |
//! | `events/alerts` (live) | TextLog | when the stream stalls (WARN) and resumes (INFO) | the terminal's line |
//! | `events/judging` | TextLog | when a drone starts or stops being judged | INFO, in the drone's colour |
//! | `config` | TextDocument | static | the config TOML and the formation report (G, eigenvalues), markdown |
//!
//! "Scalars ×k" is one entity with k scalars per row (one series each): related series share a
//! row, and so one chunk and one pair of time columns, which keeps the file and the encoding
//! cost down. Every `Scalars` entity also has a static `SeriesLines` (a name, colour and width
//! per series): a drone has one colour everywhere (3D, plots, events; `style`), the twin's
//! prediction is light grey and thicker than the measurement, the desired angle thin.
//! Series that only mean something when a measurement arrived (measured angles, residuals,
//! trail) skip the frames without one, so the plots show a gap instead of a stale value.

use std::path::PathBuf;
use std::time::Duration;

use quadtwin_blueprints::paths;
use rerun::external::re_log_encoding::Compression;
use rerun::external::re_uri::RedapUri;
use rerun::sink::{GrpcSink, LogSink};
use rerun::{RecordingStream, RecordingStreamBuilder, TextLog};

use crate::engine::output::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};
use crate::error::Context as _;

mod batch;
pub mod events;
mod file;
mod judging;
mod style;
pub mod web;

use batch::{Batch, SinkLayout};
pub(crate) use style::{drone_color, secs_to_ns, series_style, shade, to_i64_ns};
pub use web::WebServe;

/// The viewer address of `--connect` without a URL (Rerun's default).
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";
/// The flight-time timeline: duration, seconds from the first message.
pub const FLIGHT_TIMELINE: &str = quadtwin_blueprints::FLIGHT_TIMELINE;
/// The recording-clock timeline: timestamp, ns.
pub const LOG_TIMELINE: &str = "log_time";
/// Edge distance error at which an edge is drawn fully red, m.
pub const EDGE_ERROR_RED_M: f64 = 0.10;
/// How long `finish` waits for the sinks (a viewer over gRPC) to take the data.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(60);

/// Where the Rerun output goes; any combination.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RerunSinks {
    /// `--save FILE.rrd`: write a recording file.
    pub save: Option<PathBuf>,
    /// `--save-compression`: how the file's chunks are compressed.
    pub save_compression: SaveCompression,
    /// `--spawn`: start a viewer (the `rerun` executable on PATH, from `pip install
    /// rerun-sdk==0.36.3`) or reuse the one already listening on Rerun's default port.
    pub spawn: bool,
    /// `--connect [URL]`: stream to a running viewer (default [`DEFAULT_CONNECT_URL`]).
    pub connect: Option<String>,
    /// `--serve-web`: serve Rerun's web viewer and the session's data.
    pub serve_web: Option<WebServe>,
}

/// How the chunks of a `--save` file are compressed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SaveCompression {
    /// LZ4, as Rerun's own file sink writes them.
    #[default]
    Lz4,
    /// Uncompressed: on a replay of W1 the file is ~1.45× larger, and the writer thread (the
    /// replay's longest with LZ4) spends about a third of the instructions.
    Off,
}

impl SaveCompression {
    fn rerun(self) -> Compression {
        match self {
            Self::Lz4 => Compression::LZ4,
            Self::Off => Compression::Off,
        }
    }
}

impl RerunSinks {
    /// Whether no output was asked for.
    pub fn is_empty(&self) -> bool {
        self.save.is_none() && !self.spawn && self.connect.is_none() && self.serve_web.is_none()
    }

    /// Whether a viewer may watch while the flight is replayed (else a file is the only
    /// output).
    pub fn live(&self) -> bool {
        self.spawn || self.connect.is_some() || self.serve_web.is_some()
    }
}

/// Logs a replay to Rerun (see the [module docs](self) for the entity tree).
pub struct RerunSink {
    rec: Option<RecordingStream>,
    layout: Option<SinkLayout>,
    events: Option<events::EventLog>,
    /// Per drone, the largest |residual| so far, ° (the residual plots' y range).
    peak_residual_deg: Vec<f64>,
    batch: Batch,
    limits: BatchLimits,
    /// The optional onboard series ([`crate::rerun_onboard`]).
    onboard: crate::rerun_onboard::OnboardSeries,
    /// Whether a viewer may watch during the flight (then the layout is sent early and updated).
    live_viewer: bool,
    /// `--serve-web`: the servers, kept until the sink is dropped (after `finish` too).
    served: Option<web::Served>,
    /// With `--serve-web`, the stream after `finish`, whose gRPC server keeps serving.
    finished: Option<RecordingStream>,
    /// The judging entries and not-judged bars ([`judging`]).
    judging: judging::JudgingLog,
}

/// When a batch of buffered frames is sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchLimits {
    /// At most this many frames…
    pub max_frames: usize,
    /// …spanning less than this much flight time, s.
    pub max_span_s: f64,
}

impl BatchLimits {
    /// For a viewer watching live: it lags by at most about 1 s.
    pub const LIVE: Self = Self {
        max_frames: 512,
        max_span_s: 1.0,
    };
    /// For a file only: fewer, larger chunks (a few MB of buffer for 4 drones).
    pub const FILE: Self = Self {
        max_frames: 4096,
        max_span_s: 20.0,
    };
}

impl Default for BatchLimits {
    fn default() -> Self {
        Self::LIVE
    }
}

impl RerunSink {
    /// Opens the sinks: creates the file, spawns the viewer, connects, serves the web viewer.
    /// `recording_name` names the recording in the viewer (e.g. the flight's file stem). What
    /// fails is the output's ([`crate::TwinError::Output`]).
    pub fn new(sinks: &RerunSinks, recording_name: &str) -> Result<Self, crate::TwinError> {
        Self::open(sinks, recording_name).map_err(crate::TwinError::output)
    }

    fn open(sinks: &RerunSinks, recording_name: &str) -> crate::error::Result<Self> {
        let mut log_sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some(path) = &sinks.save {
            let file = file::RrdFileSink::create(path, sinks.save_compression.rerun())
                .with_context(|| format!("creating {}", path.display()))?;
            log_sinks.push(Box::new(file));
        }
        for url in viewer_urls(sinks)? {
            let uri = match url.parse::<RedapUri>() {
                Ok(RedapUri::Proxy(uri)) => uri,
                Ok(_) => {
                    return Err(crate::TwinError::Sink(format!(
                        "{url} is not a viewer's proxy address (like {DEFAULT_CONNECT_URL})"
                    )));
                }
                Err(e) => return Err(crate::TwinError::rerun(e)).context(url),
            };
            log_sinks.push(Box::new(GrpcSink::new(uri)));
        }
        let served = match &sinks.serve_web {
            Some(serve) => {
                let (grpc, served) = web::start(serve)?;
                log_sinks.push(grpc);
                Some(served)
            }
            None => None,
        };
        if log_sinks.is_empty() {
            return Err(crate::TwinError::Sink(
                "no Rerun output: give --save FILE.rrd, --spawn, --connect [URL] or --serve-web"
                    .to_owned(),
            ));
        }
        let live = sinks.live();
        let mut builder = RecordingStreamBuilder::new(quadtwin_blueprints::APPLICATION_ID)
            .recording_name(recording_name);
        if !live {
            // A file only: the batcher's queues short, so that the file writer's back-pressure
            // reaches the twin (see `file`).
            builder = builder.batcher_config(file::batcher_config());
        }
        let rec = builder
            .set_sinks(log_sinks)
            .context("opening the Rerun recording stream")?;
        let mut sink = Self::from_stream(rec).with_batch_limits(if live {
            BatchLimits::LIVE
        } else {
            BatchLimits::FILE
        });
        sink.live_viewer = live;
        sink.served = served;
        Ok(sink)
    }

    /// Logs to an existing stream (any sinks; e.g. a memory stream in tests), with
    /// [`BatchLimits::LIVE`]; the layout is sent at the end.
    pub fn from_stream(rec: RecordingStream) -> Self {
        Self {
            rec: Some(rec),
            layout: None,
            events: None,
            peak_residual_deg: Vec::new(),
            batch: Batch::default(),
            limits: BatchLimits::default(),
            onboard: Default::default(),
            live_viewer: false,
            served: None,
            finished: None,
            judging: Default::default(),
        }
    }

    /// Changes when batches are sent.
    pub fn with_batch_limits(mut self, limits: BatchLimits) -> Self {
        self.limits = limits;
        self
    }

    fn rec(&self) -> crate::error::Result<&RecordingStream> {
        self.rec
            .as_ref()
            .ok_or_else(|| crate::TwinError::Sink("the Rerun sink was already finished".to_owned()))
    }

    /// Sends the layout, opened on what is known so far.
    fn send_layout(&self) -> crate::error::Result<()> {
        let (Some(layout), Some(events)) = (&self.layout, &self.events) else {
            return Err(crate::TwinError::Sink(
                "the layout is sent after setup".to_owned(),
            ));
        };
        let focus = events.focus(layout, &self.peak_residual_deg);
        quadtwin_blueprints::layout_with(&layout.drones, &focus)
            .send(self.rec()?)
            .context("sending the viewer layout")
    }

    /// Sends the buffered frames, one chunk per entity, and the dropout bursts that are over.
    fn flush_batch(&mut self) -> crate::error::Result<()> {
        let Some(&last_s) = self.batch.time_s.last() else {
            return Ok(());
        };
        let rec = self.rec.as_ref().ok_or_else(|| {
            crate::TwinError::Sink("the Rerun sink was already finished".to_owned())
        })?;
        let (Some(layout), Some(events)) = (self.layout.as_ref(), self.events.as_mut()) else {
            return Err(crate::TwinError::Sink(
                "frames buffered before setup".to_owned(),
            ));
        };
        self.batch.send(rec, layout)?;
        events.flush_bursts(rec, layout, Some(last_s))?;
        self.batch.clear();
        Ok(())
    }
}

/// The viewers to stream to: the one spawned, the one to connect to (once each).
fn viewer_urls(sinks: &RerunSinks) -> crate::error::Result<Vec<String>> {
    let mut urls: Vec<String> = Vec::new();
    if sinks.spawn {
        let info = rerun::spawn(&rerun::SpawnOptions::default()).context(
            "spawning the Rerun viewer (install it with `pip install rerun-sdk==0.36.3`)",
        )?;
        urls.push(format!("rerun+http://127.0.0.1:{}/proxy", info.port));
    }
    if let Some(url) = &sinks.connect
        && !urls.contains(url)
    {
        urls.push(url.clone());
    }
    Ok(urls)
}

impl TwinSink for RerunSink {
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        let layout = SinkLayout::new(setup);
        let rec = self.rec()?;
        style::log_static(rec, &layout, setup)?;
        let events = events::EventLog::new(&layout);
        events.start(rec, &layout)?;
        self.batch = Batch::for_layout(&layout);
        self.peak_residual_deg = vec![0.0; layout.drones.len()];
        self.layout = Some(layout);
        self.events = Some(events);
        self.onboard.setup(setup);
        self.judging.setup(setup.drones.len());
        if self.live_viewer {
            self.send_layout()?;
        }
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        let layout = self.layout.as_ref().ok_or_else(|| {
            crate::TwinError::Sink(format!("frame at {:.3} s before setup", frame.time_s))
        })?;
        if frame.drones.len() != layout.drones.len()
            || frame.edge_distances_m.len() != layout.edges.len()
            || frame.edge_desired_distances_m.len() != layout.edges.len()
        {
            return Err(crate::TwinError::Sink(format!(
                "frame at {:.3} s has {} drones and {}/{} edge distances, setup {} drones and {} edges",
                frame.time_s,
                frame.drones.len(),
                frame.edge_distances_m.len(),
                frame.edge_desired_distances_m.len(),
                layout.drones.len(),
                layout.edges.len()
            )));
        }
        for (peak, d) in self.peak_residual_deg.iter_mut().zip(&frame.drones) {
            if d.measured {
                *peak = peak.max(d.residual_rad.amax().to_degrees());
            }
        }
        if let Some(&first) = self.batch.time_s.first()
            && frame.time_s - first >= self.limits.max_span_s
        {
            self.flush_batch()?;
        }
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| crate::TwinError::Sink("frame before setup".to_owned()))?;
        self.batch.push(frame, layout);
        if let Some(rec) = self.rec.as_ref() {
            self.judging.frame(rec, frame, layout)?;
        }
        if self.batch.time_s.len() >= self.limits.max_frames {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        let rec = self.rec.as_ref().ok_or_else(|| {
            crate::TwinError::Sink("the Rerun sink was already finished".to_owned())
        })?;
        let (Some(layout), Some(events)) = (self.layout.as_ref(), self.events.as_mut()) else {
            return Err(crate::TwinError::Sink("event before setup".to_owned()));
        };
        if let TwinEvent::Deviation {
            drone, peak_rad, ..
        } = *event
            && let Some(peak) = self.peak_residual_deg.get_mut(drone)
        {
            *peak = peak.max(peak_rad.abs().to_degrees());
        }
        let focus_changed = events.event(rec, layout, event)?;
        if focus_changed && self.live_viewer {
            self.send_layout()?;
        }
        Ok(())
    }

    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        let rec = self.rec.as_ref().ok_or_else(|| {
            crate::TwinError::Sink("the Rerun sink was already finished".to_owned())
        })?;
        self.onboard.push(rec, sample)
    }

    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> crate::error::Result<()> {
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| crate::TwinError::Sink("monitor note before setup".to_owned()))?;
        let level = if warning { "WARN" } else { "INFO" };
        self.rec()?.send_columns(
            paths::EVENTS_ALERTS,
            layout.times(&[time_s]),
            TextLog::new(text)
                .with_level(level)
                .columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| crate::TwinError::Sink("alignment before setup".to_owned()))?;
        let text_log = TextLog::new(alignment.describe()).with_level("INFO");
        self.rec()?.send_columns(
            paths::EVENTS_JUDGING,
            layout.times(&[alignment.estimated_at_s]),
            text_log.columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        let (Some(layout), TwinEvent::Deviation { drone, end_s, .. }) =
            (self.layout.as_ref(), event)
        else {
            return Ok(());
        };
        let name = layout.drones.get(*drone).cloned().unwrap_or_default();
        let text_log =
            TextLog::new(format!("{name}: diagnosis: {}", diagnosis.text())).with_level("WARN");
        let rec = self.rec()?;
        rec.send_columns(
            paths::EVENTS_ALERTS,
            layout.times(&[*end_s]),
            text_log.columns_of_unit_batches()?,
        )?;
        send_explained(rec, layout, &name, &diagnosis.explained_rad)
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        self.flush_batch()?;
        let rec = self.rec.as_ref().ok_or_else(|| {
            crate::TwinError::Sink("the Rerun sink was already finished".to_owned())
        })?;
        self.onboard.flush(rec)?;
        if let (Some(layout), Some(events)) = (self.layout.as_ref(), self.events.as_mut()) {
            events.finish(rec, layout)?;
            self.judging.finish(rec, layout)?;
            self.send_layout()?;
        }
        let rec = self.rec.take().ok_or_else(|| {
            crate::TwinError::Sink("the Rerun sink was already finished".to_owned())
        })?;
        rec.flush_with_timeout(FLUSH_TIMEOUT)
            .map_err(crate::TwinError::rerun)
            .context("flushing the Rerun output")?;
        if self.served.is_some() {
            // The web viewer reads from the stream's gRPC server: keep it until we are dropped.
            self.finished = Some(rec);
        } else {
            // Dropping the last handle joins the writer thread, which ends the file (footer).
            drop(rec);
        }
        Ok(())
    }
}

/// The residual a diagnosis explains, beside the measured residual on the drone's plot (°,
/// pitch then roll as the measured residual's series).
fn send_explained(
    rec: &RecordingStream,
    layout: &SinkLayout,
    name: &str,
    explained_rad: &[(f64, [f64; 2])],
) -> crate::error::Result<()> {
    if explained_rad.is_empty() {
        return Ok(());
    }
    let path = paths::diagnosis_explained(name);
    rec.log_static(
        path.as_str(),
        &rerun::SeriesLines::new()
            .with_names(["pitch: diagnosis", "roll: diagnosis"])
            .with_widths([1.0_f32, 1.0]),
    )?;
    let times: Vec<f64> = explained_rad.iter().map(|(t, _)| *t).collect();
    let values: Vec<f64> = explained_rad
        .iter()
        .flat_map(|(_, [roll, pitch])| [pitch.to_degrees(), roll.to_degrees()])
        .collect();
    batch::send_scalars(rec, &path, &layout.times(&times), times.len(), &values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_sink_is_an_error_that_names_the_flags() {
        let Err(e) = RerunSink::new(&RerunSinks::default(), "x") else {
            panic!("expected an error");
        };
        assert!(e.to_string().contains("--save"), "{e}");
    }
}
