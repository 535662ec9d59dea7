//! The default viewer layout, sent by the logging thread before the scene as the application's
//! default and active blueprint (the same messages for a saved `.rrd` and a live viewer):
//!
//! ```text
//! ┌────────────────────────────────┬───────────────────┬───────────────────┐
//! │ 3D: arm, chair, plan, trail    │ angles θ1-θ3, rad │ rates, rad/s      │
//! │ (Fig. 7), seen from the front- │ (Fig. 11)         │                   │
//! │ right; workspace clouds off    ├───────────────────┼───────────────────┤
//! │                                │ torques τ1-τ3,N·m │ joint error, rad  │
//! │                                │ (Fig. 12)         │                   │
//! ├──────────┬──────────┬──────────┼───────────────────┼───────────────────┤
//! │ X-Y      │ X-Z      │ Y-Z      │ track y_b, m      │ track rate, m/s   │
//! │ (Fig. 8) │ (Fig. 9) │ (Fig. 10)├───────────────────┼───────────────────┤
//! ├──────────┴──────────┴──────────┤ track force F4, N │ y_b, tool error, m│
//! │ events (text log)              │                   │                   │
//! └────────────────────────────────┴───────────────────┴───────────────────┘
//! ```
//!
//! On a track other than the straight one the track plots name its coordinate `s` (the
//! arc length) instead of `y_b`; with the rail they hold `z_b` too (position, rate and the
//! rail's force F5 beside the track's F4, whose parts are then switched off) and the tracking
//! error of `z_b`.
//!
//! Every plot has one unit and at most three series on show, its legend in a corner; the
//! references (`q_ref`, `qd_ref`) and the torque's feed-forward and feedback parts of θ1-θ3
//! are in their plots but switched off (the eye icon in the blueprint panel shows them). The
//! workspace point sets are in the 3D view, switched off unless [`Layout::workspace`]. The time
//! panel starts on `sim_time`; the blueprint and selection panels start collapsed.
//!
//! The Rust SDK's blueprint API (`rerun::blueprint`, 0.36) lays out containers and views but
//! cannot set view properties (camera, legend, grid, columns) nor hide an entity in a view, so
//! this module logs the blueprint archetypes itself into a blueprint store, the way the Python
//! SDK does, with ids fixed per view ([`view_id`]) so that tools can address a view.

use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::external::re_sdk_types::blueprint::{
    archetypes as bp, components as bpc, datatypes as bpd,
};
use rerun::{AsComponents, RecordingStream, RecordingStreamError, SerializedComponentBatch};

use crate::names::{paths, SIM_TIME};

type LogResult = Result<(), RecordingStreamError>;

/// What the layout depends on: the chain's reach (the camera, the projections' bounds, the
/// angle plots' range), its track coordinate and rail, and whether the workspace clouds are on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Show the workspace point sets in the 3D view from the start.
    pub workspace: bool,
    /// The box the tool can reach in frame 0, `[min, max]` per axis x, y, z (m).
    pub reach: [[f32; 2]; 3],
    /// The range of θ1-θ3 (rad): the union of their limits.
    pub angles: [f32; 2],
    /// The track position plot's range (m): the track coordinate's range, and with the rail
    /// the union with `z_b`'s.
    pub track: [f32; 2],
    /// The name of the track coordinate (`chain.joint_names()[3]`): `y_b` on the
    /// straight track, `s` otherwise.
    pub track_name: &'static str,
    /// The rail's range of `z_b` (m), with a rail.
    pub rail: Option<[f32; 2]>,
}

impl Layout {
    /// The layout for `chain`.
    pub fn new(chain: &wmra_model::chain::Chain, workspace: bool) -> Self {
        let model = chain.model();
        let g = model.geometry();
        let l = model.limits().position;
        let r = (g.a2 + g.a3) as f32;
        let (y0, y1) = (l[wmra_model::Y_B].min as f32, l[wmra_model::Y_B].max as f32);
        let d1 = g.d1 as f32;
        let lo = l[..3].iter().map(|x| x.min).fold(f64::INFINITY, f64::min) as f32;
        let hi = l[..3]
            .iter()
            .map(|x| x.max)
            .fold(f64::NEG_INFINITY, f64::max) as f32;
        let rail = chain
            .rail()
            .map(|rl| [rl.range.min as f32, rl.range.max as f32]);
        let (xy, track) = if chain.track().is_straight_y() {
            ([[-r, r], [y0 - r, y1 + r]], [y0, y1])
        } else {
            let [[xa, xb], [ya, yb]] = track_box(chain, l[wmra_model::Y_B]);
            ([[xa - r, xb + r], [ya - r, yb + r]], [y0, y1])
        };
        let (z, track) = match rail {
            Some([a, b]) => ([d1 - r + a, d1 + r + b], [track[0].min(a), track[1].max(b)]),
            None => ([d1 - r, d1 + r], track),
        };
        Self {
            workspace,
            reach: [xy[0], xy[1], z],
            angles: [lo.min(0.0), hi],
            track,
            track_name: chain.joint_names()[3],
            rail,
        }
    }

    /// The middle of the reach, where the default camera looks.
    pub fn look_target(&self) -> [f32; 3] {
        self.reach.map(|[a, b]| 0.5 * (a + b))
    }

    /// Where the default camera stands: in front of the chair and to its right (+x, +y), above
    /// the track, far enough to hold the whole reach. The chair lies at -x and behind (-y), so
    /// it never stands between this camera and the arm.
    pub fn eye(&self) -> [f32; 3] {
        let c = self.look_target();
        let half_diagonal = 0.5
            * self
                .reach
                .iter()
                .map(|[a, b]| (b - a) * (b - a))
                .sum::<f32>()
                .sqrt();
        let dir = EYE_DIRECTION;
        let n = dir.iter().map(|x| x * x).sum::<f32>().sqrt();
        let dist = EYE_DISTANCE * half_diagonal;
        [0, 1, 2].map(|i| c[i] + dist * dir[i] / n)
    }
}

/// The horizontal box `[[x min, x max], [y min, y max]]` (m) of the carriage's path over the
/// range `s` of the track: the ends of every piece within it and 1000 points along it.
fn track_box(chain: &wmra_model::chain::Chain, s: wmra_model::Range) -> [[f32; 2]; 2] {
    let track = chain.track();
    let len = track.length();
    let (a, b) = (
        if s.min.is_finite() { s.min } else { 0.0 },
        if s.max.is_finite() { s.max } else { len },
    );
    let b = if b.is_finite() { b } else { a };
    let ends = track
        .pieces()
        .iter()
        .flat_map(|p| [p.s0(), p.s0() + p.length()])
        .filter(|x| (a..=b).contains(x));
    let along = (0..=1000).map(|k| a + (b - a) * k as f64 / 1000.0);
    let mut bx = [[f32::INFINITY, f32::NEG_INFINITY]; 2];
    for x in along.chain(ends) {
        let p = chain.track_point(x).p;
        for (i, v) in [p.x as f32, p.y as f32].into_iter().enumerate() {
            bx[i] = [bx[i][0].min(v), bx[i][1].max(v)];
        }
    }
    bx
}

/// The camera's direction from the middle of the reach: about 60° from +x towards +y (the
/// front), 33° up. Off the diagonal, so that an arm reaching out and forward is not
/// foreshortened.
const EYE_DIRECTION: [f32; 3] = [0.45, 0.75, 0.55];
/// The camera's distance from the middle of the reach, in half diagonals of the reach box.
const EYE_DISTANCE: f32 = 1.35;

/// Height of the ground below the track (the 3D view's grid lies on it), m.
pub const GROUND: f32 = -crate::scene::TRACK_HEIGHT;

/// The views of the layout, in the order they are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewName {
    /// The 3D scene.
    Scene,
    /// The tool path projected on X-Y (Fig. 8).
    ProjectionXy,
    /// On X-Z (Fig. 9).
    ProjectionXz,
    /// On Y-Z (Fig. 10).
    ProjectionYz,
    /// The event log.
    Events,
    /// Joint angles θ1-θ3.
    Angles,
    /// Joint rates.
    Rates,
    /// Torques τ1-τ3.
    Torques,
    /// Joint tracking error.
    JointError,
    /// Track position (and the rail's, with one).
    Track,
    /// Track rate (and the rail's).
    TrackRate,
    /// Track force (and the rail's).
    TrackForce,
    /// Track (and rail) and tool error.
    TrackError,
}

impl ViewName {
    /// Every view.
    pub const ALL: [ViewName; 13] = [
        Self::Scene,
        Self::ProjectionXy,
        Self::ProjectionXz,
        Self::ProjectionYz,
        Self::Events,
        Self::Angles,
        Self::Rates,
        Self::Torques,
        Self::JointError,
        Self::Track,
        Self::TrackRate,
        Self::TrackForce,
        Self::TrackError,
    ];
}

/// The fixed id of a view (a UUID): its blueprint entity is `view/<id>`.
pub fn view_id(v: ViewName) -> String {
    uuid(0x100 + v as u64)
}

/// "wmra" in the first group; version 4 and variant 1 bits set, so that any parser accepts it.
fn uuid_bits(n: u64) -> u128 {
    0x776d_7261_0000_4000_8000_0000_0000_0000 | u128::from(n)
}

fn uuid(n: u64) -> String {
    let b = uuid_bits(n);
    format!(
        "{:08x}-{:04x}-{:04x}-{:04x}-{:012x}",
        b >> 96,
        (b >> 80) & 0xffff,
        (b >> 64) & 0xffff,
        (b >> 48) & 0xffff,
        b & 0xffff_ffff_ffff
    )
}

struct View {
    name: ViewName,
    class: &'static str,
    title: String,
    origin: String,
    contents: Vec<String>,
    properties: Vec<(&'static str, Vec<SerializedComponentBatch>)>,
    hidden: Vec<String>,
}

impl View {
    fn new(name: ViewName, class: &'static str, title: &str, origin: &str) -> Self {
        Self {
            name,
            class,
            title: title.to_string(),
            origin: origin.to_string(),
            contents: vec!["+ $origin/**".to_string()],
            properties: Vec::new(),
            hidden: Vec::new(),
        }
    }

    fn property(mut self, name: &'static str, archetype: &dyn AsComponents) -> Self {
        self.properties
            .push((name, archetype.as_serialized_batches()));
        self
    }
}

enum Part {
    View(Box<View>),
    Container {
        kind: bpc::ContainerKind,
        shares: Vec<f32>,
        grid_columns: Option<u32>,
        children: Vec<Part>,
    },
}

fn row(shares: &[f32], children: Vec<Part>) -> Part {
    Part::Container {
        kind: bpc::ContainerKind::Horizontal,
        shares: shares.to_vec(),
        grid_columns: None,
        children,
    }
}

fn column(shares: &[f32], children: Vec<Part>) -> Part {
    Part::Container {
        kind: bpc::ContainerKind::Vertical,
        shares: shares.to_vec(),
        grid_columns: None,
        children,
    }
}

fn grid(columns: u32, children: Vec<Part>) -> Part {
    Part::Container {
        kind: bpc::ContainerKind::Grid,
        shares: Vec::new(),
        grid_columns: Some(columns),
        children,
    }
}

/// A time series of `shown` (`plots/<base>/<name>`) and `hidden` series, legend in `corner`.
fn plot(
    name: ViewName,
    title: &str,
    shown: Vec<String>,
    hidden: Vec<String>,
    corner: bpc::Corner2D,
    range: Option<[f32; 2]>,
) -> Part {
    let mut v = View::new(name, "TimeSeries", title, "/plots")
        .property("PlotLegend", &bp::PlotLegend::new().with_corner(corner));
    if let Some([a, b]) = range {
        // A fixed range: the limits, with labels at a readable spacing however small the plot.
        v = v.property(
            "ScalarAxis",
            &bp::ScalarAxis::new()
                .with_range(rerun::components::Range1D::new(f64::from(a), f64::from(b))),
        );
    }
    v.contents = shown
        .iter()
        .chain(&hidden)
        .map(|e| format!("+ /{e}"))
        .collect();
    v.hidden = hidden;
    Part::View(Box::new(v))
}

fn each(bases: &[&str], names: &[&str]) -> Vec<String> {
    bases
        .iter()
        .flat_map(|b| names.iter().map(move |n| format!("{b}/{n}")))
        .collect()
}

/// A projection on `plane` (`paths::PLANES`), framed on the reach (second axis up: its
/// drawing is flipped, see `scene`) with a margin for the labels.
fn projection(name: ViewName, title: &str, plane: &str, opts: &Layout) -> Part {
    let axes = paths::PLANES
        .iter()
        .find(|(p, _)| *p == plane)
        .map(|(_, a)| *a)
        .unwrap_or([0, 1]);
    let m = 0.05;
    let [a0, a1] = opts.reach[axes[0]];
    let [b0, b1] = opts.reach[axes[1]];
    let bounds = rerun::datatypes::Range2D {
        x_range: [f64::from(a0 - m), f64::from(a1 + 2.0 * m)].into(),
        y_range: [f64::from(-b1 - m), f64::from(-b0 + m)].into(),
    };
    let v = View::new(
        name,
        "2D",
        title,
        &format!("/{}/{plane}", paths::PROJECTIONS),
    )
    .property(
        "VisualBounds2D",
        &bp::VisualBounds2D::new(bpc::VisualBounds2D(bounds)),
    );
    Part::View(Box::new(v))
}

fn layout(opts: &Layout) -> Part {
    use bpc::Corner2D::{LeftTop, RightBottom, RightTop};
    let angles = ["theta1", "theta2", "theta3"];
    let torques = ["tau1", "tau2", "tau3"];
    let t = opts.track_name;
    let rail = opts.rail.is_some();
    // The track's coordinate, and the rail's.
    let coords: Vec<&str> = if rail { vec![t, "z_b"] } else { vec![t] };
    let (pos_title, rate_title, force_title, error_title) = if rail {
        (
            format!("Track position {t} and rail z_b, m"),
            format!("Track rate of {t} and rail rate of z_b, m/s"),
            format!("Track force F4 along {t} and rail force F5, N"),
            format!("Tracking error of {t}, z_b and the tool, m"),
        )
    } else if t == "y_b" {
        (
            "Track position y_b, m".to_string(),
            "Track rate of y_b, m/s".to_string(),
            "Track force F4, N".to_string(),
            "Tracking error of y_b and the tool, m".to_string(),
        )
    } else {
        (
            format!("Track position {t}, m"),
            format!("Track rate of {t}, m/s"),
            format!("Track force F4 along {t}, N"),
            format!("Tracking error of {t} and the tool, m"),
        )
    };
    // With the rail the force plot shows F4 and F5, their parts switched off.
    let (force_shown, force_hidden) = if rail {
        (
            each(&[paths::TAU], &["F4", "F5"]),
            each(&[paths::TAU_FF, paths::TAU_FB], &["F4", "F5"]),
        )
    } else {
        (
            each(&[paths::TAU, paths::TAU_FF, paths::TAU_FB], &["F4"]),
            Vec::new(),
        )
    };
    let mut errors = coords.clone();
    errors.push("tool");
    let mut scene = View::new(
        ViewName::Scene,
        "3D",
        "Arm on the wheelchair (Fig. 7)",
        &format!("/{}", paths::WORLD),
    )
    .property(
        "EyeControls3D",
        &bp::EyeControls3D::new()
            .with_kind(bpc::Eye3DKind::Orbital)
            .with_position(opts.eye())
            .with_look_target(opts.look_target())
            .with_eye_up([0.0, 0.0, 1.0]),
    )
    .property(
        "LineGrid3D",
        &bp::LineGrid3D::new()
            .with_visible(true)
            .with_spacing(0.25)
            .with_plane(rerun::components::Plane3D::new([0.0, 0.0, 1.0], -GROUND)),
    );
    if !opts.workspace {
        scene.hidden.push(paths::WORKSPACE.to_string());
    }
    let mut events = View::new(
        ViewName::Events,
        "TextLog",
        "Events",
        &format!("/{}", paths::EVENTS),
    )
    .property(
        "TextLogColumns",
        &bp::TextLogColumns::new()
            .with_timeline_columns([bpd::TimelineColumn {
                visible: true.into(),
                timeline: SIM_TIME.into(),
            }])
            .with_text_log_columns([
                text_column(bpd::TextLogColumnKind::LogLevel, true),
                text_column(bpd::TextLogColumnKind::Body, true),
                text_column(bpd::TextLogColumnKind::EntityPath, false),
            ]),
    );
    events.contents = vec!["+ $origin/**".to_string()];
    let left = column(
        &[2.6, 1.1, 0.9],
        vec![
            Part::View(Box::new(scene)),
            row(
                &[1.0, 1.0, 1.0],
                vec![
                    projection(ViewName::ProjectionXy, "Tool path X-Y (Fig. 8)", "xy", opts),
                    projection(ViewName::ProjectionXz, "Tool path X-Z (Fig. 9)", "xz", opts),
                    projection(
                        ViewName::ProjectionYz,
                        "Tool path Y-Z (Fig. 10)",
                        "yz",
                        opts,
                    ),
                ],
            ),
            Part::View(Box::new(events)),
        ],
    );
    let plots = grid(
        2,
        vec![
            plot(
                ViewName::Angles,
                "Joint angles θ1-θ3, rad (Fig. 11)",
                each(&[paths::Q], &angles),
                each(&[paths::Q_REF], &angles),
                RightTop,
                Some(opts.angles),
            ),
            plot(
                ViewName::Rates,
                "Joint rates θ1-θ3, rad/s",
                each(&[paths::QD], &angles),
                each(&[paths::QD_REF], &angles),
                RightBottom,
                None,
            ),
            plot(
                ViewName::Torques,
                "Torques τ1-τ3, N·m (Fig. 12)",
                each(&[paths::TAU], &torques),
                each(&[paths::TAU_FF, paths::TAU_FB], &torques),
                LeftTop,
                None,
            ),
            plot(
                ViewName::JointError,
                "Tracking error θ1-θ3 (q_ref - q), rad",
                each(&[paths::ERROR], &angles),
                Vec::new(),
                RightTop,
                None,
            ),
            plot(
                ViewName::Track,
                &pos_title,
                each(&[paths::Q], &coords),
                each(&[paths::Q_REF], &coords),
                RightBottom,
                Some(opts.track),
            ),
            plot(
                ViewName::TrackRate,
                &rate_title,
                each(&[paths::QD], &coords),
                each(&[paths::QD_REF], &coords),
                RightTop,
                None,
            ),
            plot(
                ViewName::TrackForce,
                &force_title,
                force_shown,
                force_hidden,
                RightTop,
                None,
            ),
            plot(
                ViewName::TrackError,
                &error_title,
                each(&[paths::ERROR], &errors),
                Vec::new(),
                RightTop,
                None,
            ),
        ],
    );
    row(&[1.0, 1.15], vec![left, plots])
}

fn text_column(kind: bpd::TextLogColumnKind, visible: bool) -> bpd::TextLogColumn {
    bpd::TextLogColumn {
        visible: visible.into(),
        kind,
    }
}

/// Log `part` (children first) and return its blueprint path.
fn log_part(
    rec: &RecordingStream,
    part: &Part,
    next: &mut u64,
) -> Result<String, RecordingStreamError> {
    match part {
        Part::View(v) => {
            let path = format!("view/{}", view_id(v.name));
            rec.log(
                format!("{path}/ViewContents"),
                &bp::ViewContents::new(
                    v.contents
                        .iter()
                        .map(|q| bpc::QueryExpression(q.clone().into())),
                ),
            )?;
            rec.log(
                path.as_str(),
                &bp::ViewBlueprint::new(bpc::ViewClass(v.class.into()))
                    .with_display_name(v.title.as_str())
                    .with_space_origin(v.origin.as_str()),
            )?;
            for (name, batches) in &v.properties {
                rec.log_serialized_batches(
                    format!("{path}/{name}"),
                    false,
                    batches.iter().cloned(),
                )?;
            }
            for entity in &v.hidden {
                rec.log(
                    format!("{path}/ViewContents/overrides/{entity}/visualizers"),
                    &bp::EntityBehavior::new().with_visible(false),
                )?;
            }
            Ok(path)
        }
        Part::Container {
            kind,
            shares,
            grid_columns,
            children,
        } => {
            let path = format!("container/{}", uuid(*next));
            *next += 1;
            let mut contents = Vec::with_capacity(children.len());
            for c in children {
                contents.push(log_part(rec, c, next)?);
            }
            let mut arch = bp::ContainerBlueprint::new(*kind).with_contents(
                contents
                    .iter()
                    .map(|p| bpc::IncludedContent(p.clone().into())),
            );
            if !shares.is_empty() {
                arch = match kind {
                    bpc::ContainerKind::Vertical => arch.with_row_shares(shares.iter().copied()),
                    _ => arch.with_col_shares(shares.iter().copied()),
                };
            }
            if let Some(n) = grid_columns {
                arch = arch.with_grid_columns(*n);
            }
            rec.log(path.as_str(), &arch)?;
            Ok(path)
        }
    }
}

const ROOT: u64 = 1;

/// The blueprint store's messages for `opts`, for application `app`.
pub fn messages(
    app: rerun::ApplicationId,
    opts: Layout,
) -> Result<Vec<LogMsg>, RecordingStreamError> {
    let (rec, storage) = rerun::RecordingStreamBuilder::new(app)
        .blueprint()
        .memory()?;
    // The viewer identifies blueprint data by this timeline.
    rec.set_time_sequence("blueprint", 0);
    // The root is the first container numbered.
    let mut next = ROOT;
    log_part(&rec, &layout(&opts), &mut next)?;
    rec.log(
        "viewport",
        &bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(uuid_bits(ROOT).to_be_bytes().into()))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    rec.log(
        "time_panel",
        &bp::TimePanelBlueprint::new()
            .with_timeline(SIM_TIME)
            .with_state(bpc::PanelState::Collapsed),
    )?;
    for panel in ["blueprint_panel", "selection_panel"] {
        rec.log(
            panel,
            &bp::PanelBlueprint::new().with_state(bpc::PanelState::Collapsed),
        )?;
    }
    Ok(storage.take())
}

/// Send the blueprint for `opts` on `rec`, as the application's default and active one.
pub fn send(rec: &RecordingStream, opts: Layout) -> LogResult {
    let app = rec
        .store_info()
        .map(|i| i.application_id().clone())
        .unwrap_or_else(|| rerun::ApplicationId::from(crate::APP_ID));
    let msgs = messages(app, opts)?;
    let Some(blueprint_id) = msgs.first().map(|m| m.store_id().clone()) else {
        return Ok(());
    };
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmra_model::chain::Chain;

    /// (title, series shown, series hidden) of every time-series plot, in layout order.
    fn plots(opts: &Layout) -> Vec<(String, Vec<String>, Vec<String>)> {
        fn walk(p: &Part, out: &mut Vec<(String, Vec<String>, Vec<String>)>) {
            match p {
                Part::View(v) if v.class == "TimeSeries" => {
                    let shown = v
                        .contents
                        .iter()
                        .map(|c| c.trim_start_matches("+ /").to_string())
                        .filter(|c| !v.hidden.contains(c))
                        .collect();
                    out.push((v.title.clone(), shown, v.hidden.clone()));
                }
                Part::View(_) => {}
                Part::Container { children, .. } => children.iter().for_each(|c| walk(c, out)),
            }
        }
        let mut out = Vec::new();
        walk(&layout(opts), &mut out);
        out
    }

    fn model(name: &str) -> Chain {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/models")
            .join(name);
        Chain::from_file(&path).expect("example model")
    }

    #[test]
    fn the_track_plots_follow_the_chain() {
        let straight = plots(&Layout::new(&Chain::default(), false));
        let titles: Vec<&str> = straight[4..].iter().map(|p| p.0.as_str()).collect();
        assert_eq!(
            titles,
            [
                "Track position y_b, m",
                "Track rate of y_b, m/s",
                "Track force F4, N",
                "Tracking error of y_b and the tool, m"
            ]
        );
        assert_eq!(straight[4].1, ["plots/q/y_b"]);
        assert_eq!(straight[6].1.len(), 3, "F4 and its parts");

        let curved = Layout::new(&model("around-chair.toml"), false);
        assert_eq!(curved.track_name, "s");
        assert_eq!(curved.rail, None);
        let p = plots(&curved);
        assert_eq!(p.len(), straight.len(), "the same grid");
        assert_eq!(p[4].0, "Track position s, m");
        assert_eq!(p[4].1, ["plots/q/s"]);
        assert_eq!(p[7].1, ["plots/error/s", "plots/error/tool"]);
        // The reach holds the whole track round the chair (x down to -0.5 m).
        let r = curved.reach;
        assert!(r[0][0] < -0.5 && r[1][1] > 0.64, "{r:?}");

        let rail = Layout::new(&model("around-chair-rail.toml"), false);
        assert_eq!(rail.rail, Some([-0.5, 0.3]));
        let p = plots(&rail);
        assert_eq!(p.len(), straight.len(), "the same grid");
        assert_eq!(p[4].0, "Track position s and rail z_b, m");
        assert_eq!(p[4].1, ["plots/q/s", "plots/q/z_b"]);
        assert_eq!(p[5].1, ["plots/qd/s", "plots/qd/z_b"]);
        assert_eq!(p[6].1, ["plots/tau/F4", "plots/tau/F5"]);
        assert_eq!(p[6].2.len(), 4, "the parts of F4 and F5, switched off");
        assert_eq!(
            p[7].1,
            ["plots/error/s", "plots/error/z_b", "plots/error/tool"]
        );
        assert!(p.iter().all(|v| v.1.len() <= 3), "at most three on show");
        // The position plot's range holds s and z_b.
        assert!(
            rail.track[0] <= -0.5 && rail.track[1] >= 1.69,
            "{:?}",
            rail.track
        );
        assert!(rail.reach[2][1] - rail.reach[2][0] > curved.reach[2][1] - curved.reach[2][0]);
    }
}
