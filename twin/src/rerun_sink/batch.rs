//! Frames buffered column by column and sent as one chunk per entity (`send_columns`), and the
//! scalar series they feed.

use quadtwin_blueprints::paths;
use rerun::external::arrow::array::Array as _;
use rerun::log::{Chunk, ChunkComponents, ChunkId, RowId};
use rerun::{
    Color, EntityPath, LineStrips3D, Points3D, RecordingStream, Scalars, SerializedComponentColumn,
    SeriesLines, TimeColumn, Transform3D,
};

use super::style::{
    DESIRED_WIDTH, MEASURED_WIDTH, PREDICTED_WIDTH, drone_color, edge_color, f32x3,
    predicted_color, secs_to_ns, shade, to_i64_ns,
};
use super::{FLIGHT_TIMELINE, LOG_TIMELINE};
use crate::engine::output::{DroneFrame, TwinFrame, TwinSetup};

/// Names, paths and styles fixed at setup.
pub(super) struct SinkLayout {
    pub(super) drones: Vec<String>,
    pub(super) drone_colors: Vec<Color>,
    pub(super) edges: Vec<(usize, usize)>,
    pub(super) edge_names: Vec<String>,
    pub(super) threshold_deg: f64,
    pub(super) epoch_ns: u64,
}

impl SinkLayout {
    pub(super) fn new(setup: &TwinSetup) -> Self {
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
    pub(super) fn times(&self, times_s: &[f64]) -> [TimeColumn; 2] {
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
    FormationErrorNorm,
    UX,
    UY,
    DisturbanceN,
    PitchMeasured,
    RollMeasured,
    ResidualPitch,
    ResidualRoll,
    ResidualMaxAbs,
}

/// Where a group's entity is.
#[derive(Clone, Copy)]
enum Place {
    /// `plots/<drone>/<leaf>`.
    Plot(&'static str),
    /// A path of its own, from the drone's name.
    Path(fn(&str) -> String),
}

/// Series logged as one `Scalars` entity, one row of several scalars per frame: one chunk
/// and one pair of time columns for all of them (Rerun's cost is mostly per row and chunk).
pub(super) struct Group {
    place: Place,
    series: &'static [Series],
}

/// The groups that get a row every frame.
pub(super) const EVERY: [Group; 6] = [
    Group {
        place: Place::Plot("pitch/twin"),
        series: &[Series::PitchPredicted, Series::PitchDesired],
    },
    Group {
        place: Place::Plot("roll/twin"),
        series: &[Series::RollPredicted, Series::RollDesired],
    },
    Group {
        place: Place::Plot("formation_error"),
        series: &[Series::FormationErrorX, Series::FormationErrorY],
    },
    Group {
        place: Place::Plot("u"),
        series: &[Series::UX, Series::UY],
    },
    Group {
        place: Place::Plot("disturbance_n"),
        series: &[Series::DisturbanceN],
    },
    Group {
        place: Place::Path(paths::formation_error_norm),
        series: &[Series::FormationErrorNorm],
    },
];

/// The groups that only get a row when a measurement arrived (the plots show the gaps).
pub(super) const MEASURED: [Group; 4] = [
    Group {
        place: Place::Plot("pitch/measured"),
        series: &[Series::PitchMeasured],
    },
    Group {
        place: Place::Plot("roll/measured"),
        series: &[Series::RollMeasured],
    },
    Group {
        place: Place::Plot("residual"),
        series: &[Series::ResidualPitch, Series::ResidualRoll],
    },
    Group {
        place: Place::Path(paths::residual_max_abs),
        series: &[Series::ResidualMaxAbs],
    },
];

impl Group {
    pub(super) fn path(&self, drone: &str) -> String {
        match self.place {
            Place::Plot(leaf) => paths::plot(drone, leaf),
            Place::Path(path) => path(drone),
        }
    }

    /// Names, colours and widths, one per series.
    pub(super) fn style(&self, drone: &str, color: Color) -> SeriesLines {
        let styles: Vec<(String, Color, f32)> = self
            .series
            .iter()
            .map(|s| {
                let (name, color, width) = s.style(color);
                let name = if name.is_empty() {
                    drone.to_owned()
                } else {
                    format!("{drone} {name}")
                };
                (name, color, width)
            })
            .collect();
        SeriesLines::new()
            .with_names(styles.iter().map(|s| s.0.clone()))
            .with_colors(styles.iter().map(|s| s.1))
            .with_widths(styles.iter().map(|s| s.2))
    }

    /// Appends this frame's row.
    fn push(&self, values: &mut Vec<f64>, d: &DroneFrame) {
        values.extend(self.series.iter().map(|s| s.value(d)));
    }
}

impl Series {
    /// Name (after the drone's; empty: the drone's alone), colour and width.
    fn style(self, color: Color) -> (&'static str, Color, f32) {
        match self {
            Self::PitchPredicted | Self::RollPredicted => {
                ("predicted", predicted_color(), PREDICTED_WIDTH)
            }
            Self::PitchDesired | Self::RollDesired => {
                ("desired", shade(color, 0.55), DESIRED_WIDTH)
            }
            Self::FormationErrorX => ("e x", color, 1.5),
            Self::FormationErrorY => ("e y", shade(color, 0.55), 1.5),
            Self::UX => ("u x", color, 1.5),
            Self::UY => ("u y", shade(color, 0.55), 1.5),
            Self::DisturbanceN => ("|F ext|", color, 1.5),
            Self::PitchMeasured | Self::RollMeasured => ("measured", color, MEASURED_WIDTH),
            Self::ResidualPitch => ("residual pitch", color, 1.5),
            Self::ResidualRoll => ("residual roll", shade(color, 0.55), 1.5),
            Self::FormationErrorNorm | Self::ResidualMaxAbs => ("", color, 1.5),
        }
    }

    fn value(self, d: &DroneFrame) -> f64 {
        match self {
            Self::PitchPredicted => d.predicted_rpy_rad.y.to_degrees(),
            Self::PitchDesired => d.desired_rpy_rad.y.to_degrees(),
            Self::RollPredicted => d.predicted_rpy_rad.x.to_degrees(),
            Self::RollDesired => d.desired_rpy_rad.x.to_degrees(),
            Self::FormationErrorX => d.formation_error_m.x,
            Self::FormationErrorY => d.formation_error_m.y,
            Self::FormationErrorNorm => d.formation_error_m.norm(),
            Self::UX => d.command_u_m_s2.x,
            Self::UY => d.command_u_m_s2.y,
            Self::DisturbanceN => d.disturbance_force_n.norm(),
            Self::PitchMeasured => d.measured_rpy_rad.y.to_degrees(),
            Self::RollMeasured => d.measured_rpy_rad.x.to_degrees(),
            Self::ResidualPitch => d.residual_rad.y.to_degrees(),
            Self::ResidualRoll => d.residual_rad.x.to_degrees(),
            Self::ResidualMaxAbs => d.residual_rad.amax().to_degrees(),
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
pub(super) struct Batch {
    pub(super) time_s: Vec<f64>,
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
    pub(super) fn for_layout(layout: &SinkLayout) -> Self {
        Self {
            drones: layout
                .drones
                .iter()
                .map(|_| DroneColumns::default())
                .collect(),
            ..Self::default()
        }
    }

    pub(super) fn clear(&mut self) {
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

    pub(super) fn push(&mut self, frame: &TwinFrame, layout: &SinkLayout) {
        self.time_s.push(frame.time_s);
        self.log_time_ns.push(to_i64_ns(frame.log_time_ns));
        self.reference.push(f32x3(&frame.reference_m));
        for (columns, d) in self.drones.iter_mut().zip(&frame.drones) {
            columns
                .translations
                .push(f32x3(&d.position_in_world_m.coords));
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
                columns
                    .measured_positions
                    .push(f32x3(&d.position_in_world_m.coords));
                for (values, group) in columns.measured.iter_mut().zip(&MEASURED) {
                    group.push(values, d);
                }
            }
        }
        for (k, &(a, b)) in layout.edges.iter().enumerate() {
            let (Some(da), Some(db)) = (frame.drones.get(a), frame.drones.get(b)) else {
                continue;
            };
            self.edge_strips.push([
                f32x3(&da.position_in_world_m.coords),
                f32x3(&db.position_in_world_m.coords),
            ]);
            let error_m = (frame.edge_distances_m[k] - frame.edge_desired_distances_m[k]).abs();
            self.edge_colors.push(edge_color(error_m));
            self.edge_distances.push(frame.edge_distances_m[k]);
        }
    }

    pub(super) fn send(
        &self,
        rec: &RecordingStream,
        layout: &SinkLayout,
    ) -> crate::error::Result<()> {
        let n = self.time_s.len();
        let times = [
            TimeColumn::new_duration_secs(FLIGHT_TIMELINE, self.time_s.iter().copied()),
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIMELINE,
                self.log_time_ns.iter().copied(),
            ),
        ];
        send_in_order(
            rec,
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
        let threshold = layout.threshold_deg;
        for (name, columns) in layout.drones.iter().zip(&self.drones) {
            columns.send(rec, name, &times, n)?;
            send_scalars(
                rec,
                &format!("{}/threshold", paths::plot(name, "residual")),
                &end_times,
                2,
                &[threshold, -threshold, threshold, -threshold],
            )?;
        }
        send_scalars(
            rec,
            paths::OVERVIEW_THRESHOLD,
            &end_times,
            2,
            &[threshold, threshold],
        )?;

        if !layout.edges.is_empty() {
            send_in_order(
                rec,
                "world/edges",
                times.iter().cloned(),
                LineStrips3D::update_fields()
                    .with_strips(self.edge_strips.iter().copied())
                    .with_colors(self.edge_colors.iter().copied())
                    .columns(std::iter::repeat_n(layout.edges.len(), n))?,
            )?;
            send_scalars(
                rec,
                paths::FORMATION_DISTANCE,
                &times,
                n,
                &self.edge_distances,
            )?;
        }
        Ok(())
    }
}

impl DroneColumns {
    /// This drone's entities of a batch of `n` frames.
    fn send(
        &self,
        rec: &RecordingStream,
        name: &str,
        times: &[TimeColumn; 2],
        n: usize,
    ) -> crate::error::Result<()> {
        send_in_order(
            rec,
            format!("world/drones/{name}"),
            times.iter().cloned(),
            Transform3D::update_fields()
                .with_many_translation(self.translations.iter().copied())
                .with_many_quaternion(self.quaternions.iter().copied())
                .columns_of_unit_batches()?,
        )?;
        send_in_order(
            rec,
            format!("world/desired/{name}"),
            times.iter().cloned(),
            Points3D::update_fields()
                .with_positions(self.slots.iter().copied())
                .columns_of_unit_batches()?,
        )?;
        for (values, group) in self.every.iter().zip(&EVERY) {
            send_scalars(rec, &group.path(name), times, n, values)?;
        }
        if self.measured_time_s.is_empty() {
            return Ok(());
        }
        let measured_times = [
            TimeColumn::new_duration_secs(FLIGHT_TIMELINE, self.measured_time_s.iter().copied()),
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIMELINE,
                self.measured_log_ns.iter().copied(),
            ),
        ];
        send_in_order(
            rec,
            paths::trail(name),
            measured_times.iter().cloned(),
            Points3D::update_fields()
                .with_positions(self.measured_positions.iter().copied())
                .columns_of_unit_batches()?,
        )?;
        let measured_rows = self.measured_time_s.len();
        for (values, group) in self.measured.iter().zip(&MEASURED) {
            send_scalars(
                rec,
                &group.path(name),
                &measured_times,
                measured_rows,
                values,
            )?;
        }
        Ok(())
    }
}

/// Sends `rows` rows of `values.len() / rows` scalars each.
pub(super) fn send_scalars(
    rec: &RecordingStream,
    path: &str,
    times: &[TimeColumn; 2],
    rows: usize,
    values: &[f64],
) -> crate::error::Result<()> {
    let per_row = values.len() / rows.max(1);
    send_in_order(
        rec,
        path,
        times.iter().cloned(),
        Scalars::new(values.iter().copied()).columns(std::iter::repeat_n(per_row, rows))?,
    )?;
    Ok(())
}

/// `rec.send_columns(path, times, columns)`, for rows already in time order (a batch's frames
/// are): the chunk is the one `send_columns` builds (`Chunk::from_auto_row_ids`: sequential
/// row ids after the chunk's id), without its stable sort of the rows by time, which leaves
/// rows in order where they are but looks each timeline up in a map per comparison (~6 % of
/// the twin's thread on W1). Rows out of order on a timeline go through `send_columns`.
pub(super) fn send_in_order(
    rec: &RecordingStream,
    path: impl Into<EntityPath>,
    times: impl IntoIterator<Item = TimeColumn>,
    columns: impl IntoIterator<Item = SerializedComponentColumn>,
) -> crate::error::Result<()> {
    let times: Vec<TimeColumn> = times.into_iter().collect();
    if !times.iter().all(TimeColumn::is_sorted) {
        rec.send_columns(path, times, columns)?;
        return Ok(());
    }
    let id = ChunkId::new();
    let timelines = times
        .into_iter()
        .map(|column| (*column.timeline().name(), column))
        .collect();
    let components: ChunkComponents = columns
        .into_iter()
        .map(|column| (column.descriptor, column.list_array))
        .collect();
    let rows = components.list_arrays().next().map_or(0, |list| list.len());
    let row_ids: Vec<RowId> =
        std::iter::successors(Some(RowId::from_tuid((*id).next())), |row| Some(row.next()))
            .take(rows)
            .collect();
    let chunk =
        Chunk::from_native_row_ids(id, path.into(), Some(true), &row_ids, timelines, components)?;
    rec.send_chunk(chunk);
    Ok(())
}
