//! The layout a recording opens on, written as a rerun blueprint by famjoco itself.
//!
//! rerun 0.36's Rust blueprint builder has no view properties (a 3D view's tracked
//! entity, a plot's time range and legend), so famjoco logs the blueprint archetypes
//! the viewer reads — containers, views, their contents and properties, the viewport
//! and the time panel — into a blueprint stream of its own, the way rerun's Python SDK
//! does, and sends it with the recording. View and container ids are derived from
//! their place in the tree, so the same layout gives the same file.

use super::rr;
use rr::blueprint::components::{
    ContainerKind, Corner2D, IncludedContent, PanelState, PlayState, QueryExpression, RootContainer, ViewClass,
};
use rr::external::re_log_types::BlueprintActivationCommand;
use rr::external::re_sdk_types::blueprint::archetypes as bp;
use rr::external::re_sdk_types::blueprint::components::TimeRange;
use rr::external::re_sdk_types::datatypes::{TimeInt, TimeRange as Range, TimeRangeBoundary, Uuid};
use rr::{AsComponents, SerializedComponentBatch};

/// One node of a layout: a view or a container of nodes.
pub enum Node {
    View(View),
    Container { kind: ContainerKind, name: Option<String>, children: Vec<Node>, shares: Option<Vec<f32>>, grid_columns: Option<u32> },
}

/// A view: its class (`TimeSeries`, `3D`, `2D`, `TextDocument`), name,
/// origin, content queries and properties (archetype name, components).
pub struct View {
    class: &'static str,
    name: String,
    origin: String,
    contents: Vec<String>,
    properties: Vec<(&'static str, Vec<SerializedComponentBatch>)>,
    /// A 3D view's tracked entity.
    tracking: Option<String>,
}

impl View {
    fn new(class: &'static str, name: &str, origin: &str) -> View {
        View {
            class,
            name: name.into(),
            origin: origin.into(),
            contents: vec!["$origin/**".into()],
            properties: Vec::new(),
            tracking: None,
        }
    }
    fn property(mut self, name: &'static str, archetype: &dyn AsComponents) -> View {
        self.properties.push((name, archetype.as_serialized_batches()));
        self
    }
    pub fn contents<S: Into<String>>(mut self, queries: impl IntoIterator<Item = S>) -> View {
        self.contents = queries.into_iter().map(Into::into).collect();
        self
    }
    pub fn node(self) -> Node {
        Node::View(self)
    }
}

/// Curves over time. The time axis spans the whole timeline (rerun's default follows a
/// window around the time cursor) and the legend sits top right.
pub fn series(name: &str, origin: &str) -> View {
    let whole = Range { start: TimeRangeBoundary::Infinite, end: TimeRangeBoundary::Infinite };
    View::new("TimeSeries", name, origin)
        .property("TimeAxis", &bp::TimeAxis::new().with_view_range(TimeRange(whole)))
        .property("PlotLegend", &bp::PlotLegend::new().with_corner(Corner2D::RightTop))
}

/// A 3D view; with `track`, its camera follows that entity.
/// Curves over the training timeline from 0 to `end` (fixed, so a last sample at the
/// budget is not drawn on the plot's edge).
pub fn series_upto(name: &str, origin: &str, end: u64) -> View {
    let range = Range { start: TimeRangeBoundary::Absolute(TimeInt(0)), end: TimeRangeBoundary::Absolute(TimeInt(end as i64)) };
    View::new("TimeSeries", name, origin)
        .property("TimeAxis", &bp::TimeAxis::new().with_view_range(TimeRange(range)))
        .property("PlotLegend", &bp::PlotLegend::new().with_corner(Corner2D::LeftBottom))
}

impl View {
    /// A 3D view's camera starting at `eye`, looking at the origin (with a tracked
    /// entity, the camera keeps this offset from it).
    pub fn eye_at(mut self, eye: [f32; 3]) -> View {
        self.properties.retain(|(n, _)| *n != "EyeControls3D");
        let mut e = bp::EyeControls3D::new().with_position(eye).with_look_target([0.0f32, 0.0, 0.0]);
        if let Some(entity) = &self.tracking {
            e = e.with_tracking_entity(entity.as_str());
        }
        self.property("EyeControls3D", &e)
    }
    /// No legend (overlays of many series: the legend would cover the plot; hovering
    /// a curve names it).
    pub fn no_legend(mut self) -> View {
        self.properties.retain(|(n, _)| *n != "PlotLegend");
        self.property("PlotLegend", &bp::PlotLegend::new().with_visible(false))
    }
    /// Fix the y axis to [lo, hi] (a robust range: one diverged job's −26 000 would
    /// otherwise squash every other curve).
    pub fn y_range(self, lo: f64, hi: f64) -> View {
        let range = rr::external::re_sdk_types::components::Range1D(rr::external::re_sdk_types::datatypes::Range1D([lo, hi]));
        self.property("ScalarAxis", &bp::ScalarAxis::new().with_range(range))
    }
}

pub fn space3d(name: &str, origin: &str, track: Option<&str>) -> View {
    let mut v = View::new("3D", name, origin);
    v.tracking = track.map(str::to_string);
    match track {
        Some(e) => v.property("EyeControls3D", &bp::EyeControls3D::new().with_tracking_entity(e)),
        None => v,
    }
}

pub fn space2d(name: &str, origin: &str) -> View {
    View::new("2D", name, origin)
}

impl View {
    /// A 2-D view's visible scene rectangle, x in [x0, x1] and y in [y0, y1] (without
    /// it rerun fits each view to its own content: panels of one grid on one scene
    /// came out at different scales, their corner points on the edge).
    pub fn bounds(self, x: [f64; 2], y: [f64; 2]) -> View {
        use rr::external::re_sdk_types::datatypes::{Range1D, Range2D};
        let range = Range2D { x_range: Range1D(x), y_range: Range1D(y) };
        self.property("VisualBounds2D", &bp::VisualBounds2D::new(range))
    }
}

pub fn text(name: &str, origin: &str) -> View {
    View::new("TextDocument", name, origin)
}

/// Plots in a grid of at most three columns.
pub fn grid_of(views: Vec<Node>) -> Node {
    let cols = views.len().clamp(1, 3) as u32;
    grid(views, cols)
}

fn container(kind: ContainerKind, children: Vec<Node>) -> Node {
    Node::Container { kind, name: None, children, shares: None, grid_columns: None }
}
pub fn horizontal(children: Vec<Node>) -> Node {
    container(ContainerKind::Horizontal, children)
}
pub fn vertical(children: Vec<Node>) -> Node {
    container(ContainerKind::Vertical, children)
}
pub fn tabs(children: Vec<Node>) -> Node {
    container(ContainerKind::Tabs, children)
}
pub fn grid(children: Vec<Node>, columns: u32) -> Node {
    Node::Container { kind: ContainerKind::Grid, name: None, children, shares: None, grid_columns: Some(columns) }
}

impl Node {
    /// A container's name (its tab title) or a view's.
    pub fn named(mut self, n: &str) -> Node {
        match &mut self {
            Node::View(v) => v.name = n.into(),
            Node::Container { name, .. } => *name = Some(n.into()),
        }
        self
    }
    /// A container's children's shares of its width (horizontal) or height (vertical).
    pub fn shares(mut self, s: &[f32]) -> Node {
        if let Node::Container { shares, .. } = &mut self {
            *shares = Some(s.to_vec());
        }
        self
    }

    /// Log this node and its children; returns its blueprint path and id.
    fn log(&self, rec: &rr::RecordingStream, next: &mut u128) -> rr::RecordingStreamResult<(String, Uuid)> {
        *next += 1;
        // A fixed namespace, then the node's index in a depth-first walk.
        let id = Uuid { bytes: (0xfa3c_0000_0000_4000_8000_0000_0000_0000u128 | *next).to_be_bytes() };
        match self {
            Node::View(v) => {
                let path = format!("view/{}", uuid_text(&id));
                let queries = v.contents.iter().map(|q| QueryExpression(q.clone().into()));
                rec.log(format!("{path}/ViewContents"), &bp::ViewContents::new(queries))?;
                let arch = bp::ViewBlueprint::new(ViewClass(v.class.into()))
                    .with_display_name(v.name.as_str())
                    .with_space_origin(v.origin.as_str());
                rec.log(path.as_str(), &arch)?;
                for (name, batches) in &v.properties {
                    rec.log_serialized_batches(format!("{path}/{name}"), false, batches.iter().cloned())?;
                }
                Ok((path, id))
            }
            Node::Container { kind, name, children, shares, grid_columns } => {
                let path = format!("container/{}", uuid_text(&id));
                let mut paths = Vec::new();
                for c in children {
                    paths.push(IncludedContent(c.log(rec, next)?.0.into()));
                }
                let mut arch = bp::ContainerBlueprint::new(*kind).with_contents(paths);
                if let Some(n) = name {
                    arch = arch.with_display_name(n.as_str());
                }
                if let Some(s) = shares {
                    arch = match kind {
                        ContainerKind::Vertical => arch.with_row_shares(s.iter().copied()),
                        _ => arch.with_col_shares(s.iter().copied()),
                    };
                }
                if let Some(g) = grid_columns {
                    arch = arch.with_grid_columns(*g);
                }
                rec.log(path.as_str(), &arch)?;
                Ok((path, id))
            }
        }
    }
}

fn uuid_text(id: &Uuid) -> String {
    let h: String = id.bytes.iter().map(|b| format!("{b:02x}")).collect();
    format!("{}-{}-{}-{}-{}", &h[0..8], &h[8..12], &h[12..16], &h[16..20], &h[20..32])
}

/// Send `root` as `rec`'s blueprint, active and the default for famjoco's application
/// id (so a layout changed by hand on one recording does not carry over to the next),
/// with the time panel on `timeline` following its end (the viewer opens on the
/// finished data instead of replaying it from the start). A recording of static data
/// only (`None`: the family view) hides the time panel: it has no timeline to show, and
/// an open panel would say "the recording has no timeline …".
pub fn send(rec: &rr::RecordingStream, root: Node, timeline: Option<&str>) -> rr::RecordingStreamResult<()> {
    let app = rec.store_info().map(|i| i.application_id().clone()).unwrap_or_else(|| "famjoco".into());
    let (bp_rec, storage) = rr::RecordingStreamBuilder::new(app).blueprint().memory()?;
    // The viewer identifies blueprint data by this timeline.
    bp_rec.set_time_sequence("blueprint", 0);
    let root = match root {
        // The viewport's root must be a container.
        Node::View(v) => tabs(vec![Node::View(v)]),
        c => c,
    };
    let (_, root_id) = root.log(&bp_rec, &mut 0)?;
    bp_rec.log("viewport", &bp::ViewportBlueprint::new().with_root_container(RootContainer(root_id)).with_auto_views(false))?;
    let panel = match timeline {
        Some(t) => bp::TimePanelBlueprint::new().with_timeline(t).with_play_state(PlayState::Following),
        None => bp::TimePanelBlueprint::new().with_state(PanelState::Hidden),
    };
    bp_rec.log("time_panel", &panel)?;
    // A memory sink holds what was logged once the batcher flushed it.
    let _ = bp_rec.flush_blocking();
    let msgs = storage.take();
    let Some(id) = msgs.first().map(|m| m.store_id().clone()) else { return Ok(()) };
    rec.send_blueprint(msgs, BlueprintActivationCommand { blueprint_id: id, make_active: true, make_default: true });
    Ok(())
}
