//! Rerun viewer layouts for quadtwin (an Overview of every drone, the 3D view, per-drone
//! pitch/roll and residuals, the events by severity, formation metrics, the config), built in
//! code and exportable as `.rbl` files.
//!
//! The layout is described by a small tree of our own ([`Layout`], [`Node`], [`ViewSpec`]) so
//! that it can be printed ([`Layout::outline`], the snapshot the tests compare against) and
//! checked; [`Layout::send`] and [`Layout::write_rbl`] turn it into a Rerun blueprint (module
//! `sdk`).
//!
//! The layout refers to the entity paths the replay's Rerun sink writes, spelled once in
//! [`paths`].
//!
//! ```no_run
//! quadtwin_blueprints::write_rbl(
//!     std::path::Path::new("quadtwin-4-drones.rbl"),
//!     &["uav1", "uav2", "uav3", "uav4"],
//! )?;
//! # Ok::<(), quadtwin_blueprints::BlueprintError>(())
//! ```

use std::path::{Path, PathBuf};

use rerun::{RecordingStream, RecordingStreamBuilder};

pub mod paths;
mod sdk;
mod tree;

pub use tree::{ContainerKind, Layout, Node, ViewClass, ViewSpec};

/// The Rerun application id of quadtwin's recordings and blueprints (a blueprint applies to the
/// recordings of the same application id).
pub const APPLICATION_ID: &str = "quadtwin";

/// The timeline the layout plays on: flight time, seconds from the first message.
pub const FLIGHT_TIMELINE: &str = "flight_time";

/// How much of the recent past the 3D view shows of each drone's trail, s.
pub const TRAIL_S: f64 = 3.0;

/// Everything that can go wrong building, sending or writing a blueprint.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BlueprintError {
    /// The Rerun SDK refused to create or use a recording stream.
    #[error("rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// The Rerun SDK produced blueprint messages without a blueprint store (an SDK change).
    #[error("the rerun SDK produced {messages} blueprint messages but no blueprint store")]
    NoBlueprintStore {
        /// How many messages it produced.
        messages: usize,
    },
    /// The `.rbl` file could not be written completely.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What the SDK reported.
        message: String,
    },
}

/// What the flight told us, for a layout that opens on it (all optional: without them, the
/// layout of [`layout`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Focus {
    /// The drone whose tab opens first under "Drones" (the first to deviate).
    pub open_drone: Option<String>,
    /// The deviation threshold, ° (fixes the residual plots' y range so the threshold shows).
    pub threshold_deg: Option<f64>,
    /// Per drone, its largest |residual| over the flight, ° (the y range covers it).
    pub peak_residual_deg: Vec<(String, f64)>,
}

impl Focus {
    /// A residual plot's y range: the threshold and the peaks of these drones, with a margin.
    fn residual_range<'a>(&self, drones: impl IntoIterator<Item = &'a str>) -> Option<[f64; 2]> {
        let threshold = self.threshold_deg?;
        let peak = drones
            .into_iter()
            .filter_map(|d| {
                self.peak_residual_deg
                    .iter()
                    .find(|(name, _)| name == d)
                    .map(|(_, p)| *p)
            })
            .fold(1.5 * threshold, f64::max);
        Some([-1.1 * peak, 1.1 * peak])
    }
}

/// The height of drone `index`'s lane (of `n`) on the Overview's Deviations plot: the first
/// drone on top (`n`), the last at 1; the plot's y range is `[0.5, n + 0.5]`.
pub fn deviation_lane(index: usize, n: usize) -> f64 {
    n.saturating_sub(index) as f64
}

/// The layout for these drones (in this order), before anything is known of the flight.
pub fn layout<S: AsRef<str>>(drone_names: &[S]) -> Layout {
    layout_with(drone_names, &Focus::default())
}

/// The layout for these drones, opened on what `focus` says went wrong:
///
/// ```text
/// Horizontal
/// ├─ Vertical (3 : 1)
/// │  ├─ 3D "World" (/world; drone trails: the last TRAIL_S seconds of world/trails/<drone>)
/// │  └─ Tabs: TextLog "Alerts" (deviations, external forces), TextLog "Mocap" (bursts),
/// │     TextLog "Judging" (when drones start and stop being judged), TextDocument "Config"
/// └─ Tabs
///    ├─ Vertical "Overview": TextDocument "Status" (a line per drone), TimeSeries
///    │  "Deviations" (a lane per drone at `deviation_lane`: bars where it deviated, grey where
///    │  it was not judged), TimeSeries "Residual max(|pitch|, |roll|)" (every drone and the
///    │  threshold), TimeSeries "Formation error |e|" (every drone)
///    ├─ Tabs "Drones" (opened on focus.open_drone): Vertical "<drone>" per drone: TimeSeries
///    │  "<drone> pitch", "<drone> roll" (measured, predicted, desired, and the onboard estimate
///    │  and set-point when the recording has them: all of `$origin/**`) and "<drone> residual"
///    │  (pitch, roll, ± threshold)
///    └─ Vertical "Formation": TimeSeries "Edge distances", "Formation error",
///       "Formation commands u", "Disturbance force"
/// ```
pub fn layout_with<S: AsRef<str>>(drone_names: &[S], focus: &Focus) -> Layout {
    let names: Vec<&str> = drone_names.iter().map(AsRef::as_ref).collect();
    let mut world = ViewSpec::new(ViewClass::Spatial3D, "World", "/world");
    world.trails = names
        .iter()
        .map(|n| format!("/{}", paths::trail(n)))
        .collect();

    let view = |class, name: &str, path: &str| ViewSpec::new(class, name, format!("/{path}"));
    let left = Node::container(
        ContainerKind::Vertical,
        None,
        vec![
            Node::View(world),
            Node::container(
                ContainerKind::Tabs,
                None,
                vec![
                    Node::View(view(ViewClass::TextLog, "Alerts", paths::EVENTS_ALERTS)),
                    Node::View(view(ViewClass::TextLog, "Mocap", paths::EVENTS_MOCAP)),
                    Node::View(view(ViewClass::TextLog, "Judging", paths::EVENTS_JUDGING)),
                    Node::View(view(ViewClass::TextDocument, "Config", paths::CONFIG)),
                ],
            ),
        ],
    )
    .with_shares(vec![3.0, 1.0]);

    let right = Node::container(
        ContainerKind::Tabs,
        None,
        vec![
            overview(&names, focus),
            drones(&names, focus),
            formation(&names),
        ],
    );

    Layout {
        root: Node::container(ContainerKind::Horizontal, None, vec![left, right])
            .with_shares(vec![1.0, 1.0]),
        trail_s: TRAIL_S,
    }
}

fn overview(names: &[&str], focus: &Focus) -> Node {
    let view = |class, name: &str, path: &str| ViewSpec::new(class, name, format!("/{path}"));
    let residual_range = focus
        .residual_range(names.iter().copied())
        .map(|[_, hi]| [0.0, hi]);
    Node::container(
        ContainerKind::Vertical,
        Some("Overview"),
        vec![
            Node::View(view(
                ViewClass::TextDocument,
                "Status",
                paths::OVERVIEW_STATUS,
            )),
            Node::View(
                view(
                    ViewClass::TimeSeries,
                    "Deviations",
                    paths::OVERVIEW_DEVIATION,
                )
                .with_y_range(Some([0.5, names.len() as f64 + 0.5])),
            ),
            Node::View(
                view(
                    ViewClass::TimeSeries,
                    "Residual max(|pitch|, |roll|)",
                    paths::OVERVIEW_RESIDUAL,
                )
                .with_y_range(residual_range),
            ),
            Node::View(view(
                ViewClass::TimeSeries,
                "Formation error |e|",
                paths::OVERVIEW_FORMATION_ERROR,
            )),
        ],
    )
    .with_shares(vec![1.0, 1.2, 1.6, 1.0])
}

fn drones(names: &[&str], focus: &Focus) -> Node {
    let per_drone = names.iter().map(|&n| {
        let series = |what: &str| {
            ViewSpec::new(
                ViewClass::TimeSeries,
                format!("{n} {what}"),
                format!("/{}", paths::plot(n, what)),
            )
        };
        Node::container(
            ContainerKind::Vertical,
            Some(n),
            vec![
                Node::View(series("pitch")),
                Node::View(series("roll")),
                Node::View(series("residual").with_y_range(focus.residual_range([n]))),
            ],
        )
    });
    let open = focus
        .open_drone
        .as_deref()
        .and_then(|d| names.iter().position(|n| *n == d));
    Node::container(ContainerKind::Tabs, Some("Drones"), per_drone.collect()).with_active(open)
}

fn formation(names: &[&str]) -> Node {
    let across_drones = |name: &str, leaf: &str| {
        Node::View(
            ViewSpec::new(ViewClass::TimeSeries, name, "/plots").with_contents(
                names
                    .iter()
                    .map(|n| format!("+ /{}", paths::plot(n, leaf)))
                    .collect(),
            ),
        )
    };
    Node::container(
        ContainerKind::Vertical,
        Some("Formation"),
        vec![
            Node::View(ViewSpec::new(
                ViewClass::TimeSeries,
                "Edge distances",
                format!("/{}", paths::FORMATION_DISTANCE),
            )),
            across_drones("Formation error", "formation_error/**"),
            across_drones("Formation commands u", "u/**"),
            across_drones("Disturbance force", "disturbance_n"),
        ],
    )
}

/// Writes the layout for these drones as a blueprint file (`.rbl`), which the viewer opens next
/// to any quadtwin recording (`rerun flight.rrd quadtwin-4-drones.rbl`).
pub fn write_rbl<S: AsRef<str>>(path: &Path, drone_names: &[S]) -> Result<(), BlueprintError> {
    layout(drone_names).write_rbl(path)
}

/// Sends the layout for these drones with a recording, active and as the application's default.
pub fn send<S: AsRef<str>>(
    recording: &RecordingStream,
    drone_names: &[S],
) -> Result<(), BlueprintError> {
    layout(drone_names).send(recording)
}

impl Layout {
    /// Sends the layout with `recording` (any sinks: file, viewer), active and as the
    /// application's default blueprint.
    pub fn send(&self, recording: &RecordingStream) -> Result<(), BlueprintError> {
        sdk::send(self.messages()?, recording);
        Ok(())
    }

    /// Writes the layout as a blueprint file (`.rbl`: an RRD stream holding one blueprint store).
    pub fn write_rbl(&self, path: &Path) -> Result<(), BlueprintError> {
        let bp = self.messages()?;
        // A stream of the blueprint's own store, so that the file holds that store only.
        let file = RecordingStreamBuilder::from_store_id(&bp.store_id)
            .send_properties(false)
            .save(path)?;
        sdk::send(bp, &file);
        file.flush_blocking().map_err(|e| BlueprintError::Write {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        // Dropping the last handle joins the writer, which writes the footer.
        drop(file);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn every_drone_gets_its_views_and_a_trail() {
        let l = layout(&["a", "b"]);
        let names: Vec<&str> = l.views().iter().map(|v| v.name.as_str()).collect();
        for expected in [
            "World",
            "Alerts",
            "Mocap",
            "Judging",
            "Config",
            "Status",
            "Deviations",
            "a pitch",
            "a roll",
            "a residual",
            "b residual",
        ] {
            assert!(
                names.contains(&expected),
                "{expected} missing from {names:?}"
            );
        }
        assert_eq!(l.views()[0].trails, ["/world/trails/a", "/world/trails/b"]);
    }

    #[test]
    fn the_focus_opens_the_deviated_drone_and_covers_threshold_and_peak() {
        let focus = Focus {
            open_drone: Some("b".into()),
            threshold_deg: Some(1.5),
            peak_residual_deg: vec![("a".into(), 0.4), ("b".into(), 6.0)],
        };
        let l = layout_with(&["a", "b"], &focus);
        let outline = l.outline();
        assert!(outline.contains("Tabs \"Drones\" active=1"), "{outline}");
        let range = |name: &str| {
            l.views()
                .iter()
                .find(|v| v.name == name)
                .and_then(|v| v.y_range)
                .unwrap()
        };
        // a: the threshold (±1.5°) with room; b: its 6° peak.
        assert!((range("a residual")[1] - 1.1 * 2.25).abs() < 1e-12);
        assert!((range("b residual")[0] + 6.6).abs() < 1e-12);
        assert!((range("Residual max(|pitch|, |roll|)")[1] - 6.6).abs() < 1e-12);
        // Before the flight only the Deviations lanes have a fixed range.
        let fixed: Vec<String> = layout(&["a"])
            .views()
            .iter()
            .filter(|v| v.y_range.is_some())
            .map(|v| format!("{} {:?}", v.name, v.y_range))
            .collect();
        assert_eq!(fixed, ["Deviations Some([0.5, 1.5])"]);
        let lanes: Vec<f64> = (0..4).map(|i| deviation_lane(i, 4)).collect();
        assert_eq!(format!("{lanes:?}"), "[4.0, 3.0, 2.0, 1.0]");
    }
}
