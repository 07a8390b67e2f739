//! The twin's Rerun output: a [`TwinSink`] that logs every frame and event of a replay to a
//! `.rrd` file, a viewer it spawns, and/or a viewer it connects to over gRPC — several at once —
//! with quadtwin's viewer layout (`quadtwin_blueprints`) sent along.
//!
//! Frames are buffered and each batch is sent column-wise with `send_columns`, one chunk per
//! entity, so memory stays bounded whatever the flight length and logging costs nanoseconds per
//! value instead of microseconds per `log` call. A batch is sent after [`BatchLimits::LIVE`]
//! (512 frames or 1 s of flight time) when a viewer watches (`--spawn`, `--connect`), after
//! [`BatchLimits::FILE`] (4096 frames or 20 s) when only a file is written: Rerun's cost is
//! mostly per chunk, and larger chunks make a 2.5× faster and 13 % smaller file.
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
//! | `events` | TextLog | at each event's start | `TwinEvent::describe`; deviation and disturbance WARN, mocap INFO |
//! | `monitor` | TextLog | live only: when the stream stalls (WARN) and resumes (INFO) | the terminal's line |
//! | `judging` | TextLog | when a drone starts or stops being judged | INFO, see [`crate::rerun_judging`] |
//! | `config` | TextDocument | static | the config TOML and the formation report (G, eigenvalues), markdown |
//!
//! "Scalars ×k" is one entity with k scalars per row (one series each): related series share a
//! row, and so one chunk and one pair of time columns, which keeps the file and the encoding
//! cost down. Every `Scalars` entity also has a static `SeriesLines` (a name, colour and width
//! per series).
//! Series that only mean something when a measurement arrived (measured angles, residuals,
//! trail) skip the frames without one, so the plots show a gap instead of a stale value.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, anyhow, bail};
use nalgebra::Vector3;
use rerun::external::re_uri::RedapUri;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use rerun::{
    Boxes3D, Color, LineStrips3D, Points3D, RecordingStream, RecordingStreamBuilder, Scalars,
    SeriesLines, TextDocument, TextLog, TimeColumn, Transform3D, ViewCoordinates,
};

use crate::engine::output::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};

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
    /// `--spawn`: start a viewer (the `rerun` executable on PATH, from `pip install
    /// rerun-sdk==0.36.3`) or reuse the one already listening on Rerun's default port.
    pub spawn: bool,
    /// `--connect [URL]`: stream to a running viewer (default [`DEFAULT_CONNECT_URL`]).
    pub connect: Option<String>,
}

impl RerunSinks {
    /// Whether no output was asked for.
    pub fn is_empty(&self) -> bool {
        self.save.is_none() && !self.spawn && self.connect.is_none()
    }
}

/// Logs a replay to Rerun (see the [module docs](self) for the entity tree).
pub struct RerunSink {
    rec: Option<RecordingStream>,
    layout: Option<Layout>,
    batch: Batch,
    limits: BatchLimits,
    /// The optional onboard series ([`crate::rerun_onboard`]).
    onboard: crate::rerun_onboard::OnboardSeries,
    /// File only: wait for the writer every this many batches (see [`FILE_FLUSH_EVERY`]).
    flush_every: Option<u32>,
    batches_sent: u32,
    /// The `judging` entries ([`crate::rerun_judging`]).
    judging: crate::rerun_judging::JudgingLog,
}

/// When only a file is written, the replay waits for Rerun's writer thread every this many
/// batches. The SDK queues up to 1024 chunks for the writer; when the machine is busy the twin
/// outruns the writer's compression and the queue (tens of MB per batch of 4096 frames) would
/// hold ~100 MB or more. Waiting every few batches keeps the memory bounded at a few batches
/// while the twin and the writer still overlap in between.
const FILE_FLUSH_EVERY: u32 = 4;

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
    /// Opens the sinks: creates the file, spawns the viewer, connects. `recording_name` names
    /// the recording in the viewer (e.g. the flight's file stem).
    pub fn new(sinks: &RerunSinks, recording_name: &str) -> anyhow::Result<Self> {
        let mut log_sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some(path) = &sinks.save {
            let file = FileSink::new(path.clone())
                .with_context(|| format!("creating {}", path.display()))?;
            log_sinks.push(Box::new(file));
        }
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
        for url in urls {
            let uri = match url.parse::<RedapUri>() {
                Ok(RedapUri::Proxy(uri)) => uri,
                Ok(_) => {
                    bail!("{url} is not a viewer's proxy address (like {DEFAULT_CONNECT_URL})")
                }
                Err(e) => return Err(anyhow!("{url}: {e}")),
            };
            log_sinks.push(Box::new(GrpcSink::new(uri)));
        }
        if log_sinks.is_empty() {
            bail!("no Rerun output: give --save FILE.rrd, --spawn or --connect [URL]");
        }
        let rec = RecordingStreamBuilder::new(quadtwin_blueprints::APPLICATION_ID)
            .recording_name(recording_name)
            .set_sinks(log_sinks)
            .context("opening the Rerun recording stream")?;
        let live = sinks.spawn || sinks.connect.is_some();
        let mut sink = Self::from_stream(rec).with_batch_limits(if live {
            BatchLimits::LIVE
        } else {
            BatchLimits::FILE
        });
        if !live {
            sink.flush_every = Some(FILE_FLUSH_EVERY);
        }
        Ok(sink)
    }

    /// Logs to an existing stream (any sinks; e.g. a memory stream in tests), with
    /// [`BatchLimits::LIVE`].
    pub fn from_stream(rec: RecordingStream) -> Self {
        Self {
            rec: Some(rec),
            layout: None,
            batch: Batch::default(),
            limits: BatchLimits::default(),
            onboard: Default::default(),
            flush_every: None,
            batches_sent: 0,
            judging: Default::default(),
        }
    }

    /// Changes when batches are sent.
    pub fn with_batch_limits(mut self, limits: BatchLimits) -> Self {
        self.limits = limits;
        self
    }

    fn rec(&self) -> anyhow::Result<&RecordingStream> {
        self.rec
            .as_ref()
            .ok_or_else(|| anyhow!("the Rerun sink was already finished"))
    }

    /// Sends the buffered frames, one chunk per entity.
    fn flush_batch(&mut self) -> anyhow::Result<()> {
        if self.batch.time_s.is_empty() {
            return Ok(());
        }
        let rec = self.rec()?;
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| anyhow!("frames buffered before setup"))?;
        self.batch.send(rec, layout)?;
        let batches_sent = self.batches_sent + 1;
        if self
            .flush_every
            .is_some_and(|every| batches_sent.is_multiple_of(every))
        {
            rec.flush_with_timeout(FLUSH_TIMEOUT)
                .map_err(|e| anyhow!("flushing the Rerun output: {e}"))?;
        }
        self.batches_sent = batches_sent;
        self.batch.clear();
        Ok(())
    }
}

impl TwinSink for RerunSink {
    fn setup(&mut self, setup: &TwinSetup) -> anyhow::Result<()> {
        let layout = Layout::new(setup);
        let rec = self.rec()?;
        log_static(rec, &layout, setup)?;
        quadtwin_blueprints::send(rec, &setup.drones).context("sending the viewer layout")?;
        self.batch = Batch::for_layout(&layout);
        self.layout = Some(layout);
        self.onboard.setup(setup);
        self.judging.setup(setup.drones.len());
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> anyhow::Result<()> {
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| anyhow!("frame at {:.3} s before setup", frame.time_s))?;
        if frame.drones.len() != layout.drones.len()
            || frame.edge_distances_m.len() != layout.edges.len()
            || frame.edge_desired_distances_m.len() != layout.edges.len()
        {
            bail!(
                "frame at {:.3} s has {} drones and {}/{} edge distances, setup {} drones and {} edges",
                frame.time_s,
                frame.drones.len(),
                frame.edge_distances_m.len(),
                frame.edge_desired_distances_m.len(),
                layout.drones.len(),
                layout.edges.len()
            );
        }
        if let Some(&first) = self.batch.time_s.first()
            && frame.time_s - first >= self.limits.max_span_s
        {
            self.flush_batch()?;
        }
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| anyhow!("frame before setup"))?;
        self.batch.push(frame, layout);
        if let Some(rec) = self.rec.as_ref() {
            self.judging
                .frame(rec, frame, &layout.drones, &layout.drone_colors, |t| {
                    layout.times(t)
                })?;
        }
        if self.batch.time_s.len() >= self.limits.max_frames {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| anyhow!("event before setup"))?;
        let rec = self.rec()?;
        let level = match event {
            TwinEvent::Deviation { .. } | TwinEvent::Disturbance { .. } => "WARN",
            TwinEvent::Mocap { .. } => "INFO",
        };
        let start_s = event.start_s();
        let mut text_log = TextLog::new(event.describe(&layout.drones)).with_level(level);
        if let Some(drone) = layout.drone_colors.get(event.drone()) {
            text_log = text_log.with_color(*drone);
        }
        rec.send_columns(
            "events",
            layout.times(&[start_s]),
            text_log.columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> anyhow::Result<()> {
        let layout = self
            .layout
            .as_ref()
            .ok_or_else(|| anyhow!("monitor note before setup"))?;
        let level = if warning { "WARN" } else { "INFO" };
        self.rec()?.send_columns(
            "monitor",
            layout.times(&[time_s]),
            TextLog::new(text)
                .with_level(level)
                .columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    fn onboard(&mut self, sample: &OnboardSample) -> anyhow::Result<()> {
        let rec = self
            .rec
            .as_ref()
            .ok_or_else(|| anyhow!("the Rerun sink was already finished"))?;
        self.onboard.push(rec, sample)
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        self.flush_batch()?;
        if let Some(rec) = self.rec.as_ref() {
            self.onboard.flush(rec)?;
        }
        let rec = self
            .rec
            .take()
            .ok_or_else(|| anyhow!("the Rerun sink was already finished"))?;
        rec.flush_with_timeout(FLUSH_TIMEOUT)
            .map_err(|e| anyhow!("flushing the Rerun output: {e}"))?;
        // Dropping the last handle joins the writer thread, which ends the file (footer).
        drop(rec);
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------

/// Names, paths and styles fixed at setup.
struct Layout {
    drones: Vec<String>,
    drone_colors: Vec<Color>,
    edges: Vec<(usize, usize)>,
    edge_names: Vec<String>,
    threshold_deg: f64,
    epoch_ns: u64,
}

impl Layout {
    fn new(setup: &TwinSetup) -> Self {
        let drones = setup.drones.clone();
        let edge_names = setup
            .edges
            .iter()
            .map(|&(a, b)| {
                let name = |i: usize| setup.drones.get(i).map_or("?", String::as_str);
                format!("{}_{}", name(a), name(b))
            })
            .collect();
        Self {
            drone_colors: (0..drones.len()).map(drone_color).collect(),
            drones,
            edges: setup.edges.clone(),
            edge_names,
            threshold_deg: setup.threshold_rad.to_degrees(),
            epoch_ns: setup.epoch_ns,
        }
    }

    /// Both timelines for these flight times (log time = epoch + flight time, for events).
    fn times(&self, times_s: &[f64]) -> [TimeColumn; 2] {
        [
            TimeColumn::new_duration_secs(FLIGHT_TIMELINE, times_s.iter().copied()),
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIMELINE,
                times_s
                    .iter()
                    .map(|&t| to_i64_ns(self.epoch_ns) + secs_to_ns(t)),
            ),
        ]
    }
}

/// One scalar series of a drone.
#[derive(Clone, Copy)]
enum Series {
    PitchPredicted,
    PitchDesired,
    RollPredicted,
    RollDesired,
    FormationErrorX,
    FormationErrorY,
    UX,
    UY,
    DisturbanceN,
    PitchMeasured,
    RollMeasured,
    ResidualPitch,
    ResidualRoll,
}

/// Series logged as one `Scalars` entity, one row of several scalars per frame: one chunk
/// and one pair of time columns for all of them (Rerun's cost is mostly per row and chunk).
struct Group {
    /// Path under `plots/<drone>/`.
    leaf: &'static str,
    series: &'static [Series],
}

/// The groups that get a row every frame.
const EVERY: [Group; 5] = [
    Group {
        leaf: "pitch/twin",
        series: &[Series::PitchPredicted, Series::PitchDesired],
    },
    Group {
        leaf: "roll/twin",
        series: &[Series::RollPredicted, Series::RollDesired],
    },
    Group {
        leaf: "formation_error",
        series: &[Series::FormationErrorX, Series::FormationErrorY],
    },
    Group {
        leaf: "u",
        series: &[Series::UX, Series::UY],
    },
    Group {
        leaf: "disturbance_n",
        series: &[Series::DisturbanceN],
    },
];

/// The groups that only get a row when a measurement arrived (the plots show the gaps).
const MEASURED: [Group; 3] = [
    Group {
        leaf: "pitch/measured",
        series: &[Series::PitchMeasured],
    },
    Group {
        leaf: "roll/measured",
        series: &[Series::RollMeasured],
    },
    Group {
        leaf: "residual",
        series: &[Series::ResidualPitch, Series::ResidualRoll],
    },
];

impl Group {
    fn path(&self, drone: &str) -> String {
        format!("plots/{drone}/{}", self.leaf)
    }

    /// Names and colours, one per series.
    fn style(&self, drone: &str, color: Color) -> SeriesLines {
        let (names, colors): (Vec<String>, Vec<Color>) = self
            .series
            .iter()
            .map(|s| {
                let (name, color) = s.style(color);
                (format!("{drone} {name}"), color)
            })
            .unzip();
        SeriesLines::new()
            .with_names(names)
            .with_colors(colors)
            .with_widths(vec![1.5_f32; self.series.len()])
    }

    /// Appends this frame's row.
    fn push(&self, values: &mut Vec<f64>, d: &crate::engine::output::DroneFrame) {
        values.extend(self.series.iter().map(|s| s.value(d)));
    }
}

impl Series {
    fn style(self, color: Color) -> (&'static str, Color) {
        match self {
            Self::PitchPredicted | Self::RollPredicted => ("predicted", shade(color, 1.6)),
            Self::PitchDesired | Self::RollDesired => ("desired", shade(color, 0.55)),
            Self::FormationErrorX => ("e x", color),
            Self::FormationErrorY => ("e y", shade(color, 0.55)),
            Self::UX => ("u x", color),
            Self::UY => ("u y", shade(color, 0.55)),
            Self::DisturbanceN => ("|F ext|", color),
            Self::PitchMeasured | Self::RollMeasured => ("measured", color),
            Self::ResidualPitch => ("residual pitch", color),
            Self::ResidualRoll => ("residual roll", shade(color, 0.55)),
        }
    }

    fn value(self, d: &crate::engine::output::DroneFrame) -> f64 {
        match self {
            Self::PitchPredicted => d.predicted_rpy_rad.y.to_degrees(),
            Self::PitchDesired => d.desired_rpy_rad.y.to_degrees(),
            Self::RollPredicted => d.predicted_rpy_rad.x.to_degrees(),
            Self::RollDesired => d.desired_rpy_rad.x.to_degrees(),
            Self::FormationErrorX => d.formation_error_m.x,
            Self::FormationErrorY => d.formation_error_m.y,
            Self::UX => d.command_u_m_s2.x,
            Self::UY => d.command_u_m_s2.y,
            Self::DisturbanceN => d.disturbance_force_n.norm(),
            Self::PitchMeasured => d.measured_rpy_rad.y.to_degrees(),
            Self::RollMeasured => d.measured_rpy_rad.x.to_degrees(),
            Self::ResidualPitch => d.residual_rad.y.to_degrees(),
            Self::ResidualRoll => d.residual_rad.x.to_degrees(),
        }
    }
}

/// One drone's columns of a batch.
#[derive(Default)]
struct DroneColumns {
    translations: Vec<[f32; 3]>,
    quaternions: Vec<rerun::Quaternion>,
    slots: Vec<[f32; 3]>,
    /// Per group of [`EVERY`], its rows back to back.
    every: [Vec<f64>; EVERY.len()],
    /// Flight times of the frames with a measurement.
    measured_time_s: Vec<f64>,
    measured_log_ns: Vec<i64>,
    measured_positions: Vec<[f32; 3]>,
    /// Per group of [`MEASURED`], its rows back to back.
    measured: [Vec<f64>; MEASURED.len()],
}

/// Buffered frames, column by column.
#[derive(Default)]
struct Batch {
    time_s: Vec<f64>,
    log_time_ns: Vec<i64>,
    reference: Vec<[f32; 3]>,
    drones: Vec<DroneColumns>,
    /// Per frame, one segment per edge.
    edge_strips: Vec<[[f32; 3]; 2]>,
    edge_colors: Vec<Color>,
    /// Per frame, one distance per edge.
    edge_distances: Vec<f64>,
}

impl Batch {
    fn for_layout(layout: &Layout) -> Self {
        Self {
            drones: layout
                .drones
                .iter()
                .map(|_| DroneColumns::default())
                .collect(),
            ..Self::default()
        }
    }

    fn clear(&mut self) {
        self.time_s.clear();
        self.log_time_ns.clear();
        self.reference.clear();
        for d in &mut self.drones {
            d.translations.clear();
            d.quaternions.clear();
            d.slots.clear();
            d.every.iter_mut().for_each(Vec::clear);
            d.measured_time_s.clear();
            d.measured_log_ns.clear();
            d.measured_positions.clear();
            d.measured.iter_mut().for_each(Vec::clear);
        }
        self.edge_strips.clear();
        self.edge_colors.clear();
        self.edge_distances.clear();
    }

    fn push(&mut self, frame: &TwinFrame, layout: &Layout) {
        self.time_s.push(frame.time_s);
        self.log_time_ns.push(to_i64_ns(frame.log_time_ns));
        self.reference.push(f32x3(&frame.reference_m));
        for (columns, d) in self.drones.iter_mut().zip(&frame.drones) {
            columns.translations.push(f32x3(&d.position_m));
            let q = d.world_from_body.quaternion();
            #[allow(clippy::cast_possible_truncation)] // f32 is what Rerun stores
            columns.quaternions.push(rerun::Quaternion::from_xyzw([
                q.i as f32, q.j as f32, q.k as f32, q.w as f32,
            ]));
            columns.slots.push(f32x3(&d.slot_m));
            for (values, group) in columns.every.iter_mut().zip(&EVERY) {
                group.push(values, d);
            }
            if d.measured {
                columns.measured_time_s.push(frame.time_s);
                columns.measured_log_ns.push(to_i64_ns(frame.log_time_ns));
                columns.measured_positions.push(f32x3(&d.position_m));
                for (values, group) in columns.measured.iter_mut().zip(&MEASURED) {
                    group.push(values, d);
                }
            }
        }
        for (k, &(a, b)) in layout.edges.iter().enumerate() {
            let (Some(da), Some(db)) = (frame.drones.get(a), frame.drones.get(b)) else {
                continue;
            };
            self.edge_strips
                .push([f32x3(&da.position_m), f32x3(&db.position_m)]);
            let error_m = (frame.edge_distances_m[k] - frame.edge_desired_distances_m[k]).abs();
            self.edge_colors.push(edge_color(error_m));
            self.edge_distances.push(frame.edge_distances_m[k]);
        }
    }

    fn send(&self, rec: &RecordingStream, layout: &Layout) -> anyhow::Result<()> {
        let n = self.time_s.len();
        let times = [
            TimeColumn::new_duration_secs(FLIGHT_TIMELINE, self.time_s.iter().copied()),
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIMELINE,
                self.log_time_ns.iter().copied(),
            ),
        ];
        // `values` holds `rows` rows of `values.len() / rows` scalars each.
        let scalars = |path: &str,
                       times: &[TimeColumn; 2],
                       rows: usize,
                       values: &[f64]|
         -> anyhow::Result<()> {
            let per_row = values.len() / rows.max(1);
            rec.send_columns(
                path,
                times.iter().cloned(),
                Scalars::new(values.iter().copied()).columns(std::iter::repeat_n(per_row, rows))?,
            )?;
            Ok(())
        };

        rec.send_columns(
            "world/reference",
            times.iter().cloned(),
            Points3D::update_fields()
                .with_positions(self.reference.iter().copied())
                .columns_of_unit_batches()?,
        )?;

        // Both timelines at the first and last frame: the threshold lines span the batch.
        let ends = [0, n - 1];
        let end_times = [
            TimeColumn::new_duration_secs(FLIGHT_TIMELINE, ends.map(|i| self.time_s[i])),
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIMELINE,
                ends.map(|i| self.log_time_ns[i]),
            ),
        ];

        for (name, columns) in layout.drones.iter().zip(&self.drones) {
            rec.send_columns(
                format!("world/drones/{name}"),
                times.iter().cloned(),
                Transform3D::update_fields()
                    .with_many_translation(columns.translations.iter().copied())
                    .with_many_quaternion(columns.quaternions.iter().copied())
                    .columns_of_unit_batches()?,
            )?;
            rec.send_columns(
                format!("world/desired/{name}"),
                times.iter().cloned(),
                Points3D::update_fields()
                    .with_positions(columns.slots.iter().copied())
                    .columns_of_unit_batches()?,
            )?;
            for (values, group) in columns.every.iter().zip(&EVERY) {
                scalars(&group.path(name), &times, n, values)?;
            }
            let threshold = layout.threshold_deg;
            scalars(
                &format!("plots/{name}/residual/threshold"),
                &end_times,
                2,
                &[threshold, -threshold, threshold, -threshold],
            )?;

            if columns.measured_time_s.is_empty() {
                continue;
            }
            let measured_times = [
                TimeColumn::new_duration_secs(
                    FLIGHT_TIMELINE,
                    columns.measured_time_s.iter().copied(),
                ),
                TimeColumn::new_timestamp_nanos_since_epoch(
                    LOG_TIMELINE,
                    columns.measured_log_ns.iter().copied(),
                ),
            ];
            rec.send_columns(
                format!("world/trails/{name}"),
                measured_times.iter().cloned(),
                Points3D::update_fields()
                    .with_positions(columns.measured_positions.iter().copied())
                    .columns_of_unit_batches()?,
            )?;
            let measured_rows = columns.measured_time_s.len();
            for (values, group) in columns.measured.iter().zip(&MEASURED) {
                scalars(&group.path(name), &measured_times, measured_rows, values)?;
            }
        }

        if !layout.edges.is_empty() {
            rec.send_columns(
                "world/edges",
                times.iter().cloned(),
                LineStrips3D::update_fields()
                    .with_strips(self.edge_strips.iter().copied())
                    .with_colors(self.edge_colors.iter().copied())
                    .columns(std::iter::repeat_n(layout.edges.len(), n))?,
            )?;
        }
        if !layout.edges.is_empty() {
            scalars("plots/formation/distance", &times, n, &self.edge_distances)?;
        }
        Ok(())
    }
}

/// Everything static: coordinates, the config, the drones' shapes and every series' style.
fn log_static(rec: &RecordingStream, layout: &Layout, setup: &TwinSetup) -> anyhow::Result<()> {
    rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(
        "config",
        &TextDocument::new(config_markdown(setup)).with_media_type(rerun::MediaType::markdown()),
    )?;
    rec.log_static(
        "world/reference",
        &Points3D::update_fields()
            .with_colors([Color::from_rgb(255, 255, 255)])
            .with_radii([0.03_f32])
            .with_labels(["reference"]),
    )?;
    rec.log_static(
        "world/edges",
        &LineStrips3D::update_fields().with_radii([0.008_f32]),
    )?;

    // X configuration: two 0.30 m diagonals, and a nose along body +x.
    let half_diagonal = 0.15 / std::f32::consts::SQRT_2;
    let arms = [
        vec![
            [-half_diagonal, -half_diagonal, 0.0],
            [half_diagonal, half_diagonal, 0.0],
        ],
        vec![
            [-half_diagonal, half_diagonal, 0.0],
            [half_diagonal, -half_diagonal, 0.0],
        ],
        vec![[0.0_f32, 0.0, 0.0], [0.18, 0.0, 0.0]],
    ];
    for (i, (name, &color)) in layout.drones.iter().zip(&layout.drone_colors).enumerate() {
        let label = if setup.leaders.contains(&i) {
            format!("{name} (leader)")
        } else {
            name.clone()
        };
        rec.log_static(
            format!("world/drones/{name}/body"),
            &Boxes3D::from_half_sizes([[0.05_f32, 0.05, 0.02]])
                .with_colors([color])
                .with_labels([label]),
        )?;
        rec.log_static(
            format!("world/drones/{name}/arms"),
            &LineStrips3D::new(arms.clone())
                .with_colors([color, color, Color::from_rgb(255, 80, 80)])
                .with_radii([0.006_f32]),
        )?;
        rec.log_static(
            format!("world/trails/{name}"),
            &Points3D::update_fields()
                .with_colors([color])
                .with_radii([0.008_f32]),
        )?;
        rec.log_static(
            format!("world/desired/{name}"),
            &Points3D::update_fields()
                .with_colors([shade(color, 0.55)])
                .with_radii([0.025_f32]),
        )?;
        for group in EVERY.iter().chain(&MEASURED) {
            rec.log_static(group.path(name), &group.style(name, color))?;
        }
        let grey = Color::from_rgb(150, 150, 150);
        rec.log_static(
            format!("plots/{name}/residual/threshold"),
            &SeriesLines::new()
                .with_names(["+threshold", "−threshold"])
                .with_colors([grey, grey])
                .with_widths([1.5_f32, 1.5]),
        )?;
    }
    if !layout.edge_names.is_empty() {
        rec.log_static(
            "plots/formation/distance",
            &SeriesLines::new()
                .with_names(layout.edge_names.iter().map(|e| e.replace('_', "–")))
                .with_colors((0..layout.edge_names.len()).map(drone_color))
                .with_widths(vec![1.5_f32; layout.edge_names.len()]),
        )?;
    }
    Ok(())
}

fn config_markdown(setup: &TwinSetup) -> String {
    format!(
        "# Configuration\n\n```toml\n{}\n```\n\n# Formation\n\n```text\n{}\n```\n",
        setup.config_toml.trim_end(),
        setup.formation_report.trim_end()
    )
}

pub(crate) fn series_style(name: String, color: Color) -> SeriesLines {
    SeriesLines::new()
        .with_names([name])
        .with_colors([color])
        .with_widths([1.5_f32])
}

/// A colour per drone (or edge), by index: Tableau 10.
pub(crate) fn drone_color(index: usize) -> Color {
    const PALETTE: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = PALETTE[index % PALETTE.len()];
    Color::from_rgb(r, g, b)
}

/// Lighter (factor > 1, towards white) or darker (factor < 1) version of a colour.
pub(crate) fn shade(color: Color, factor: f32) -> Color {
    let [r, g, b, _] = color.0.to_array();
    let f = |c: u8| -> u8 {
        let c = f32::from(c);
        let v = if factor >= 1.0 {
            c + (255.0 - c) * (factor - 1.0).min(1.0)
        } else {
            c * factor.max(0.0)
        };
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // clamped to 0..=255
        let v = v.round().clamp(0.0, 255.0) as u8;
        v
    };
    Color::from_rgb(f(r), f(g), f(b))
}

/// Green at 0, yellow at half of [`EDGE_ERROR_RED_M`], red from it on.
fn edge_color(error_m: f64) -> Color {
    let t = (error_m / EDGE_ERROR_RED_M).clamp(0.0, 1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // within 0..=230
    let (r, g) = if t < 0.5 {
        ((230.0 * 2.0 * t).round() as u8, 200)
    } else {
        (230, (200.0 * 2.0 * (1.0 - t)).round() as u8)
    };
    Color::from_rgb(r, g, 40)
}

#[allow(clippy::cast_possible_truncation)] // f32 is what Rerun stores
fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Rerun's timelines are i64 ns: saturate past year 2262.
pub(crate) fn to_i64_ns(ns: u64) -> i64 {
    i64::try_from(ns).unwrap_or(i64::MAX)
}

#[allow(clippy::cast_possible_truncation)] // flight times are far below 292 years
pub(crate) fn secs_to_ns(t_s: f64) -> i64 {
    (t_s * 1e9).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_colours_go_green_yellow_red() {
        assert_eq!(edge_color(0.0), Color::from_rgb(0, 200, 40));
        assert_eq!(
            edge_color(EDGE_ERROR_RED_M / 2.0),
            Color::from_rgb(230, 200, 40)
        );
        assert_eq!(edge_color(EDGE_ERROR_RED_M), Color::from_rgb(230, 0, 40));
        assert_eq!(edge_color(1.0), Color::from_rgb(230, 0, 40));
    }

    #[test]
    fn no_sink_is_an_error_that_names_the_flags() {
        let Err(e) = RerunSink::new(&RerunSinks::default(), "x") else {
            panic!("expected an error");
        };
        assert!(e.to_string().contains("--save"), "{e}");
    }
}
