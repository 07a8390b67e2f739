//! The layout as a small tree of our own ([`Layout`], [`Node`], [`ViewSpec`]), printable as an
//! outline (the snapshot the tests compare against); `sdk` turns it into Rerun's blueprint.

use std::fmt::Write as _;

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
    /// A fixed y range of a time series, `[min, max]` (the view's `ScalarAxis`), else automatic.
    pub y_range: Option<[f64; 2]>,
}

impl ViewSpec {
    pub(crate) fn new(
        class: ViewClass,
        name: impl Into<String>,
        origin: impl Into<String>,
    ) -> Self {
        Self {
            class,
            name: name.into(),
            origin: origin.into(),
            contents: vec!["$origin/**".to_owned()],
            trails: Vec::new(),
            y_range: None,
        }
    }

    pub(crate) fn with_contents(mut self, contents: Vec<String>) -> Self {
        self.contents = contents;
        self
    }

    pub(crate) fn with_y_range(mut self, y_range: Option<[f64; 2]>) -> Self {
        self.y_range = y_range;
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
        /// Tabs: the index of the child shown first (else the first).
        active: Option<usize>,
        /// Its children, in order.
        children: Vec<Node>,
    },
    /// A view.
    View(ViewSpec),
}

impl Node {
    pub(crate) fn container(kind: ContainerKind, name: Option<&str>, children: Vec<Node>) -> Self {
        Self::Container {
            kind,
            name: name.map(str::to_owned),
            shares: None,
            active: None,
            children,
        }
    }

    pub(crate) fn with_shares(mut self, new_shares: Vec<f32>) -> Self {
        if let Self::Container { shares, .. } = &mut self {
            *shares = Some(new_shares);
        }
        self
    }

    pub(crate) fn with_active(mut self, index: Option<usize>) -> Self {
        if let Self::Container { active, .. } = &mut self {
            *active = index;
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

impl Layout {
    /// Every view, depth first.
    pub fn views(&self) -> Vec<&ViewSpec> {
        let mut out = Vec::new();
        self.root.collect_views(&mut out);
        out
    }

    /// An indented text outline of the layout (the blueprint's snapshot).
    pub fn outline(&self) -> String {
        let mut out = String::new();
        outline_node(&self.root, 0, self.trail_s, &mut out);
        out
    }
}

fn outline_node(node: &Node, depth: usize, trail_s: f64, out: &mut String) {
    let indent = "  ".repeat(depth);
    match node {
        Node::Container {
            kind,
            name,
            shares,
            active,
            children,
        } => {
            let _ = write!(out, "{indent}{kind:?}");
            if let Some(name) = name {
                let _ = write!(out, " {name:?}");
            }
            if let Some(shares) = shares {
                let _ = write!(out, " shares={shares:?}");
            }
            if let Some(active) = active {
                let _ = write!(out, " active={active}");
            }
            out.push('\n');
            for child in children {
                outline_node(child, depth + 1, trail_s, out);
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
            if let Some([lo, hi]) = view.y_range {
                let _ = write!(out, " y=[{lo}, {hi}]");
            }
            out.push('\n');
        }
    }
}
