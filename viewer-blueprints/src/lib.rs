//! Rerun viewer layouts for quadtwin (3D view, per-drone pitch/roll, residuals, events,
//! formation metrics, the config), built in code and exportable as `.rbl` files.
//!
//! The layout is described by a small tree of our own ([`Layout`], [`Node`], [`ViewSpec`]) so
//! that it can be printed ([`Layout::outline`], the snapshot the tests compare against) and
//! checked; [`Layout::send`] and [`Layout::write_rbl`] turn it into a Rerun blueprint with the
//! Rust SDK's blueprint API (`rerun::blueprint`, new in the Rust SDK of Rerun 0.36).
//!
//! That API covers containers, views, view contents and the time panel, but not the per-entity
//! visible time range (Python's `overrides={path: VisibleTimeRanges(...)}`) that turns a drone's
//! positions into a trail. So the blueprint messages the SDK produces are completed with that
//! property, logged into the same blueprint store at the path Python 0.36 uses
//! (`view/<id>/ViewContents/overrides/<entity>/visualizers`), before the activation command.
//!
//! The layout refers to the entity paths the replay's Rerun sink writes (see
//! `quadtwin_twin::rerun_sink`): `world/**`, `plots/<drone>/…`, `plots/formation/distance`,
//! `events`, `config`.
//!
//! ```no_run
//! quadtwin_blueprints::write_rbl(
//!     std::path::Path::new("quadtwin-4-drones.rbl"),
//!     &["uav1", "uav2", "uav3", "uav4"],
//! )?;
//! # Ok::<(), quadtwin_blueprints::BlueprintError>(())
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial3DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::external::re_sdk_types::blueprint::archetypes::VisibleTimeRanges;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, StoreId};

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

/// A Rerun view class the layout uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewClass {
    /// `3D`: spatial 3D view.
    Spatial3D,
    /// `TimeSeries`: scalars over time.
    TimeSeries,
    /// `TextLog`: log entries.
    TextLog,
    /// `TextDocument`: one text (markdown) document.
    TextDocument,
}

impl ViewClass {
    /// The class identifier Rerun stores in the blueprint (`ViewBlueprint.class_identifier`).
    pub fn identifier(self) -> &'static str {
        match self {
            Self::Spatial3D => "3D",
            Self::TimeSeries => "TimeSeries",
            Self::TextLog => "TextLog",
            Self::TextDocument => "TextDocument",
        }
    }
}

/// One view of the layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSpec {
    /// Its class.
    pub class: ViewClass,
    /// The name shown in its tab.
    pub name: String,
    /// Its space origin, an entity path (`/world`).
    pub origin: String,
    /// Its contents, as Rerun query expressions (`$origin/**`, `+ /plots/uav1/u/**`).
    pub contents: Vec<String>,
    /// Entities shown with the last [`Layout::trail_s`] seconds of their data (trails).
    pub trails: Vec<String>,
}

impl ViewSpec {
    fn new(class: ViewClass, name: impl Into<String>, origin: impl Into<String>) -> Self {
        Self {
            class,
            name: name.into(),
            origin: origin.into(),
            contents: vec!["$origin/**".to_owned()],
            trails: Vec::new(),
        }
    }

    fn with_contents(mut self, contents: Vec<String>) -> Self {
        self.contents = contents;
        self
    }
}

/// How a container arranges its children.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContainerKind {
    /// Side by side.
    Horizontal,
    /// Stacked.
    Vertical,
    /// One at a time, in tabs.
    Tabs,
}

/// A node of the layout tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A container of views and containers.
    Container {
        /// How it arranges its children.
        kind: ContainerKind,
        /// Its name (the tab title when it is a tab), if any.
        name: Option<String>,
        /// Relative sizes of the children (columns of a horizontal, rows of a vertical).
        shares: Option<Vec<f32>>,
        /// Its children, in order.
        children: Vec<Node>,
    },
    /// A view.
    View(ViewSpec),
}

impl Node {
    fn container(kind: ContainerKind, name: Option<&str>, children: Vec<Node>) -> Self {
        Self::Container {
            kind,
            name: name.map(str::to_owned),
            shares: None,
            children,
        }
    }

    fn with_shares(mut self, new_shares: Vec<f32>) -> Self {
        if let Self::Container { shares, .. } = &mut self {
            *shares = Some(new_shares);
        }
        self
    }

    fn collect_views<'a>(&'a self, out: &mut Vec<&'a ViewSpec>) {
        match self {
            Self::View(view) => out.push(view),
            Self::Container { children, .. } => {
                for child in children {
                    child.collect_views(out);
                }
            }
        }
    }
}

/// quadtwin's viewer layout for a set of drones.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The root container.
    pub root: Node,
    /// Length of the drones' trails in the 3D view, s.
    pub trail_s: f64,
}

/// The layout for these drones (in this order):
///
/// ```text
/// Horizontal
/// ├─ Vertical (3 : 1)
/// │  ├─ 3D "World" (/world; drone trails: the last TRAIL_S seconds of world/trails/<drone>)
/// │  └─ Tabs: TextLog "Events" (/events), TextDocument "Config" (/config)
/// └─ Tabs
///    ├─ Vertical "<drone>" per drone: TimeSeries "<drone> pitch", "<drone> roll"
///    │  (measured, predicted, desired, and the onboard estimate and set-point when the
///    │  recording has them: all of `$origin/**`) and "<drone> residual" (pitch, roll,
///    │  ± threshold)
///    └─ Vertical "Formation": TimeSeries "Edge distances", "Formation error",
///       "Formation commands u", "Disturbance force"
/// ```
pub fn layout<S: AsRef<str>>(drone_names: &[S]) -> Layout {
    let names: Vec<&str> = drone_names.iter().map(AsRef::as_ref).collect();
    let mut world = ViewSpec::new(ViewClass::Spatial3D, "World", "/world");
    world.trails = names.iter().map(|n| format!("/world/trails/{n}")).collect();

    let left = Node::container(
        ContainerKind::Vertical,
        None,
        vec![
            Node::View(world),
            Node::container(
                ContainerKind::Tabs,
                None,
                vec![
                    Node::View(ViewSpec::new(ViewClass::TextLog, "Events", "/events")),
                    Node::View(ViewSpec::new(ViewClass::TextDocument, "Config", "/config")),
                ],
            ),
        ],
    )
    .with_shares(vec![3.0, 1.0]);

    let per_drone = names.iter().map(|n| {
        let series = |what: &str| {
            Node::View(ViewSpec::new(
                ViewClass::TimeSeries,
                format!("{n} {what}"),
                format!("/plots/{n}/{what}"),
            ))
        };
        Node::container(
            ContainerKind::Vertical,
            Some(n),
            vec![series("pitch"), series("roll"), series("residual")],
        )
    });

    let across_drones = |name: &str, leaf: &str| {
        Node::View(
            ViewSpec::new(ViewClass::TimeSeries, name, "/plots").with_contents(
                names
                    .iter()
                    .map(|n| format!("+ /plots/{n}/{leaf}"))
                    .collect(),
            ),
        )
    };
    let formation = Node::container(
        ContainerKind::Vertical,
        Some("Formation"),
        vec![
            Node::View(ViewSpec::new(
                ViewClass::TimeSeries,
                "Edge distances",
                "/plots/formation/distance",
            )),
            across_drones("Formation error", "formation_error/**"),
            across_drones("Formation commands u", "u/**"),
            across_drones("Disturbance force", "disturbance_n"),
        ],
    );

    let right = Node::container(
        ContainerKind::Tabs,
        None,
        per_drone.chain(std::iter::once(formation)).collect(),
    );

    Layout {
        root: Node::container(ContainerKind::Horizontal, None, vec![left, right])
            .with_shares(vec![1.0, 1.0]),
        trail_s: TRAIL_S,
    }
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

/// A blueprint as Rerun messages of one blueprint store, with the command that activates it.
struct BlueprintMessages {
    store_id: StoreId,
    messages: Vec<LogMsg>,
    activation: BlueprintActivationCommand,
}

impl Layout {
    /// Every view, depth first.
    pub fn views(&self) -> Vec<&ViewSpec> {
        let mut out = Vec::new();
        self.root.collect_views(&mut out);
        out
    }

    /// An indented text outline of the layout (the blueprint's snapshot).
    pub fn outline(&self) -> String {
        fn walk(node: &Node, depth: usize, trail_s: f64, out: &mut String) {
            let indent = "  ".repeat(depth);
            match node {
                Node::Container {
                    kind,
                    name,
                    shares,
                    children,
                } => {
                    let _ = write!(out, "{indent}{kind:?}");
                    if let Some(name) = name {
                        let _ = write!(out, " {name:?}");
                    }
                    if let Some(shares) = shares {
                        let _ = write!(out, " shares={shares:?}");
                    }
                    out.push('\n');
                    for child in children {
                        walk(child, depth + 1, trail_s, out);
                    }
                }
                Node::View(view) => {
                    let _ = write!(
                        out,
                        "{indent}{} {:?} origin={} contents=[{}]",
                        view.class.identifier(),
                        view.name,
                        view.origin,
                        view.contents.join(", ")
                    );
                    if !view.trails.is_empty() {
                        let _ = write!(out, " trails({trail_s} s)=[{}]", view.trails.join(", "));
                    }
                    out.push('\n');
                }
            }
        }
        let mut out = String::new();
        walk(&self.root, 0, self.trail_s, &mut out);
        out
    }

    /// Sends the layout with `recording` (any sinks: file, viewer), active and as the
    /// application's default blueprint.
    pub fn send(&self, recording: &RecordingStream) -> Result<(), BlueprintError> {
        let bp = self.messages()?;
        recording.send_blueprint(bp.messages, bp.activation);
        Ok(())
    }

    /// Writes the layout as a blueprint file (`.rbl`: an RRD stream holding one blueprint store).
    pub fn write_rbl(&self, path: &Path) -> Result<(), BlueprintError> {
        let bp = self.messages()?;
        // A stream of the blueprint's own store, so that the file holds that store only.
        let file = RecordingStreamBuilder::from_store_id(&bp.store_id)
            .send_properties(false)
            .save(path)?;
        file.send_blueprint(bp.messages, bp.activation);
        file.flush_blocking().map_err(|e| BlueprintError::Write {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        // Dropping the last handle joins the writer, which writes the footer.
        drop(file);
        Ok(())
    }

    /// The layout as the SDK's blueprint messages, completed with the trails' time ranges.
    fn messages(&self) -> Result<BlueprintMessages, BlueprintError> {
        let (blueprint, trails) = self.to_blueprint();

        // `Blueprint::send` logs into a blueprint store of its own (random id) through the
        // stream it is given; a memory stream lets us collect those messages.
        let (collector, storage) = RecordingStreamBuilder::new(APPLICATION_ID)
            .blueprint()
            .send_properties(false)
            .memory()?;
        let collector_id = collector.store_info().map(|info| info.store_id);
        blueprint.send(
            &collector,
            BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )?;
        let all = storage.take();
        drop(collector);
        let total = all.len();

        let mut messages = Vec::with_capacity(total);
        let mut activation = None;
        for msg in all {
            if Some(msg.store_id()) == collector_id.as_ref() {
                continue; // the collector's own (empty) store
            }
            match msg {
                LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
                other => messages.push(other),
            }
        }
        let (Some(store_id), Some(activation)) =
            (messages.first().map(|m| m.store_id().clone()), activation)
        else {
            return Err(BlueprintError::NoBlueprintStore { messages: total });
        };

        // The trails: visible time ranges per entity, in the same store.
        let (extra, extra_storage) = RecordingStreamBuilder::from_store_id(&store_id)
            .send_properties(false)
            .memory()?;
        extra.set_time_sequence("blueprint", 0);
        for (path, ranges) in &trails {
            extra.log(path.clone(), ranges)?;
        }
        messages.extend(
            extra_storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
        );
        drop(extra);

        Ok(BlueprintMessages {
            store_id,
            messages,
            activation,
        })
    }

    /// The SDK blueprint, and the per-entity visible time ranges it cannot express.
    fn to_blueprint(&self) -> (Blueprint, Vec<(EntityPath, VisibleTimeRanges)>) {
        let mut trails = Vec::new();
        let root = self.convert(&self.root, &mut trails);
        let blueprint = Blueprint::new(root)
            .with_auto_layout(false)
            .with_auto_views(false)
            .with_time_panel(TimePanel::new().with_timeline(FLIGHT_TIMELINE));
        (blueprint, trails)
    }

    fn convert(
        &self,
        node: &Node,
        trails: &mut Vec<(EntityPath, VisibleTimeRanges)>,
    ) -> ContainerLike {
        match node {
            Node::Container {
                kind,
                name,
                shares,
                children,
            } => {
                let children: Vec<ContainerLike> =
                    children.iter().map(|c| self.convert(c, trails)).collect();
                match kind {
                    ContainerKind::Horizontal => {
                        let mut c = Horizontal::new(children);
                        if let Some(name) = name {
                            c = c.with_name(name.clone());
                        }
                        if let Some(shares) = shares {
                            c = c.with_column_shares(shares.clone());
                        }
                        c.into()
                    }
                    ContainerKind::Vertical => {
                        let mut c = Vertical::new(children);
                        if let Some(name) = name {
                            c = c.with_name(name.clone());
                        }
                        if let Some(shares) = shares {
                            c = c.with_row_shares(shares.clone());
                        }
                        c.into()
                    }
                    ContainerKind::Tabs => {
                        let mut c = Tabs::new(children);
                        if let Some(name) = name {
                            c = c.with_name(name.clone());
                        }
                        c.into()
                    }
                }
            }
            Node::View(view) => {
                let contents = view.contents.clone();
                let like: ContainerLike = match view.class {
                    ViewClass::Spatial3D => Spatial3DView::new(view.name.clone())
                        .with_origin(view.origin.as_str())
                        .with_contents(contents)
                        .into(),
                    ViewClass::TimeSeries => TimeSeriesView::new(view.name.clone())
                        .with_origin(view.origin.as_str())
                        .with_contents(contents)
                        .into(),
                    ViewClass::TextLog => TextLogView::new(view.name.clone())
                        .with_origin(view.origin.as_str())
                        .with_contents(contents)
                        .into(),
                    ViewClass::TextDocument => TextDocumentView::new(view.name.clone())
                        .with_origin(view.origin.as_str())
                        .with_contents(contents)
                        .into(),
                };
                if let ContainerLike::View(v) = &like {
                    for entity in &view.trails {
                        trails.push((
                            entity_overrides_path(&v.blueprint_path(), entity),
                            trail_time_ranges(self.trail_s),
                        ));
                    }
                }
                like
            }
        }
    }
}

/// Where a view keeps per-entity settings: `view/<id>/ViewContents/overrides/<entity>/visualizers`
/// (as Rerun 0.36's Python SDK and `ViewContents::blueprint_base_visualizer_path_for_entity`).
fn entity_overrides_path(view_path: &EntityPath, entity: &str) -> EntityPath {
    EntityPath::from(format!("{view_path}/ViewContents/overrides"))
        .join(&EntityPath::from(entity))
        .join(&EntityPath::from_single_string("visualizers"))
}

/// From `trail_s` before the time cursor to the cursor, on the flight-time timeline.
fn trail_time_ranges(trail_s: f64) -> VisibleTimeRanges {
    use rerun::datatypes::{TimeInt, TimeRange, TimeRangeBoundary, VisibleTimeRange};
    #[allow(clippy::cast_possible_truncation)] // a few seconds in ns
    let trail_ns = (trail_s * 1e9).round() as i64;
    VisibleTimeRanges::new([VisibleTimeRange {
        timeline: FLIGHT_TIMELINE.into(),
        range: TimeRange {
            start: TimeRangeBoundary::CursorRelative(TimeInt(-trail_ns)),
            end: TimeRangeBoundary::CursorRelative(TimeInt(0)),
        },
    }])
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
            "Events",
            "Config",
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
    fn trail_override_path_matches_the_python_sdk_layout() {
        let p = entity_overrides_path(&EntityPath::from("view/1234"), "/world/trails/uav1");
        assert_eq!(
            p.to_string(),
            "/view/1234/ViewContents/overrides/world/trails/uav1/visualizers"
        );
    }
}
