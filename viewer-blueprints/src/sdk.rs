//! The layout as Rerun blueprint messages, with the Rust SDK's blueprint API (`rerun::blueprint`,
//! new in the Rust SDK of Rerun 0.36), completed with what that API does not express.
//!
//! That API covers containers, views, view contents and the time panel, but not
//! - the per-entity visible time range (Python's `overrides={path: VisibleTimeRanges(...)}`) that
//!   turns a drone's positions into a trail,
//! - a time series' y range (Python's `axis_y=ScalarAxis(...)`),
//! - the active tab of a tabs container whose child is a container (the SDK takes the child's
//!   blueprint path, which it keeps to itself for containers).
//!
//! So the blueprint messages the SDK produces are completed with those properties, logged into
//! the same blueprint store at the paths Python 0.36 uses, before the activation command.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::external::re_sdk_types::blueprint::archetypes::{ScalarAxis, VisibleTimeRanges};
use rerun::external::re_sdk_types::blueprint::components::ActiveTab;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, StoreId};

use crate::tree::{ContainerKind, Layout, Node, ViewClass, ViewSpec};
use crate::{APPLICATION_ID, BlueprintError, FLIGHT_TIMELINE};

/// A blueprint as Rerun messages of one blueprint store, with the command that activates it.
pub(crate) struct BlueprintMessages {
    pub(crate) store_id: StoreId,
    pub(crate) messages: Vec<LogMsg>,
    pub(crate) activation: BlueprintActivationCommand,
}

/// What the SDK blueprint cannot say, to be logged next to it.
#[derive(Default)]
struct Extras {
    trails: Vec<(EntityPath, VisibleTimeRanges)>,
    y_ranges: Vec<(EntityPath, ScalarAxis)>,
    /// (tabs container path, active child path).
    active_tabs: Vec<(EntityPath, String)>,
}

impl Layout {
    /// The layout as the SDK's blueprint messages, completed with the [`Extras`].
    pub(crate) fn messages(&self) -> Result<BlueprintMessages, BlueprintError> {
        let mut extras = Extras::default();
        let root = self.convert(&self.root, &mut extras);
        let blueprint = Blueprint::new(root)
            .with_auto_layout(false)
            .with_auto_views(false)
            // The side panels start folded: the Overview gets the room (one click opens them).
            .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
            .with_time_panel(TimePanel::new().with_timeline(FLIGHT_TIMELINE));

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

        let (extra, extra_storage) = RecordingStreamBuilder::from_store_id(&store_id)
            .send_properties(false)
            .memory()?;
        extra.set_time_sequence("blueprint", 0);
        for (path, ranges) in &extras.trails {
            extra.log(path.clone(), ranges)?;
        }
        for (path, axis) in &extras.y_ranges {
            extra.log(path.clone(), axis)?;
        }
        for (tabs, child) in &extras.active_tabs {
            extra.log(
                tabs.clone(),
                &rerun::external::re_sdk_types::blueprint::archetypes::ContainerBlueprint::update_fields()
                    .with_active_tab(ActiveTab(child.as_str().into())),
            )?;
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

    fn convert(&self, node: &Node, extras: &mut Extras) -> ContainerLike {
        match node {
            Node::Container {
                kind,
                name,
                shares,
                active,
                children,
            } => {
                let children: Vec<ContainerLike> =
                    children.iter().map(|c| self.convert(c, extras)).collect();
                let active_child = active
                    .and_then(|i| children.get(i))
                    .map(|c| blueprint_path(c).to_string());
                let like: ContainerLike = match kind {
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
                };
                if let Some(child) = active_child {
                    extras.active_tabs.push((blueprint_path(&like), child));
                }
                like
            }
            Node::View(view) => self.convert_view(view, extras),
        }
    }

    fn convert_view(&self, view: &ViewSpec, extras: &mut Extras) -> ContainerLike {
        let contents = view.contents.clone();
        let origin = view.origin.as_str();
        let name = view.name.clone();
        let like: ContainerLike = match view.class {
            ViewClass::Spatial3D => Spatial3DView::new(name)
                .with_origin(origin)
                .with_contents(contents)
                .into(),
            ViewClass::TimeSeries => TimeSeriesView::new(name)
                .with_origin(origin)
                .with_contents(contents)
                .into(),
            ViewClass::TextLog => TextLogView::new(name)
                .with_origin(origin)
                .with_contents(contents)
                .into(),
            ViewClass::TextDocument => TextDocumentView::new(name)
                .with_origin(origin)
                .with_contents(contents)
                .into(),
        };
        let path = blueprint_path(&like);
        for entity in &view.trails {
            extras.trails.push((
                entity_overrides_path(&path, entity),
                trail_time_ranges(self.trail_s),
            ));
        }
        if let Some(range) = view.y_range {
            extras.y_ranges.push((
                path.join(&EntityPath::from_single_string("ScalarAxis")),
                ScalarAxis::new().with_range(range),
            ));
        }
        like
    }
}

/// Sends the messages with `recording`, active and as the application's default.
pub(crate) fn send(bp: BlueprintMessages, recording: &RecordingStream) {
    recording.send_blueprint(bp.messages, bp.activation);
}

/// Where the SDK logs a container or view: `container/<id>` or `view/<id>`.
///
/// The SDK exposes a view's path but not a container's; its id is the first `id` of the
/// container's `Debug` form (a `Uuid`, whose `Debug` and `Display` are the same hyphenated hex).
/// The tests read the active tab back from the file and check it names the expected tab.
fn blueprint_path(like: &ContainerLike) -> EntityPath {
    if let ContainerLike::View(v) = like {
        return v.blueprint_path();
    }
    let debug = format!("{like:?}");
    let id = debug
        .split_once("id: ")
        .map(|(_, rest)| rest.split([',', ' ', '}']).next().unwrap_or_default())
        .unwrap_or_default();
    EntityPath::from(format!("container/{id}"))
}

/// Where a view keeps per-entity settings: `view/<id>/ViewContents/overrides/<entity>/visualizers`
/// (as Rerun 0.36's Python SDK and `ViewContents::blueprint_base_visualizer_path_for_entity`).
pub(crate) fn entity_overrides_path(view_path: &EntityPath, entity: &str) -> EntityPath {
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
    use super::*;

    #[test]
    fn trail_override_path_matches_the_python_sdk_layout() {
        let p = entity_overrides_path(&EntityPath::from("view/1234"), "/world/trails/uav1");
        assert_eq!(
            p.to_string(),
            "/view/1234/ViewContents/overrides/world/trails/uav1/visualizers"
        );
    }

    #[test]
    fn a_containers_path_is_its_uuid() {
        let like: ContainerLike = Vertical::new(Vec::<ContainerLike>::new()).into();
        let path = blueprint_path(&like).to_string();
        let id = path.strip_prefix("/container/").unwrap_or_default();
        assert_eq!(id.len(), 36, "{path}");
        assert!(id.parse::<uuid_check::Hyphenated>().is_ok(), "{path}");
    }

    /// A hyphenated UUID's shape: 8-4-4-4-12 hex digits.
    mod uuid_check {
        pub struct Hyphenated;
        impl std::str::FromStr for Hyphenated {
            type Err = ();
            fn from_str(s: &str) -> Result<Self, ()> {
                let groups: Vec<&str> = s.split('-').collect();
                let lengths: Vec<usize> = groups.iter().map(|g| g.len()).collect();
                let hex = groups
                    .iter()
                    .all(|g| g.chars().all(|c| c.is_ascii_hexdigit()));
                (lengths == [8, 4, 4, 4, 12] && hex)
                    .then_some(Self)
                    .ok_or(())
            }
        }
    }
}
