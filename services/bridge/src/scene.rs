//! The static scene, logged once with `log_static` before any step: frame-0 axes, the track,
//! a wheelchair made of boxes and cylinders, the link geometry of the arm (in each link's own
//! frame, moved by the per-step transforms) and the workspace point sets of the model core.
//!
//! The track is drawn as it is ([`track_strip`]): the straight track as the line from the
//! least to the greatest `y_b`; any other track as one strip through every piece of
//! `chain.track()` (lines by their ends, arcs sampled every few degrees) at its height, z = 0.
//! With the rail, the rail (a vertical line over `z_b`'s range) and the carriage block hang
//! under frame C ([`paths::RAIL`], moved per step), and the slider block under frame B
//! ([`paths::SLIDER`]). The workspace point sets are the model core's maps on the straight
//! chain, and a joint-space sample of the chain's tool positions on any other.
//!
//! The wheelchair is illustrative — the paper gives no dimensions. Frame 0 sits on the track,
//! which runs along the top of the chair's right armrest (+y0 from the back of the seat towards
//! the front); +x0 points away from the chair, so theta1 = 0 reaches outwards and theta1 = 180°
//! reaches over the seat. Dimensions are those of a common manual wheelchair:
//!
//! | part      | size (m)                          | placement in frame 0                        |
//! |-----------|-----------------------------------|---------------------------------------------|
//! | seat      | 0.46 wide (x), 0.45 deep (y), 0.05 | top 0.22 below the track, x from -0.48 to -0.02 |
//! | backrest  | 0.46 wide, 0.04 thick, 0.45 high  | at the rear edge of the seat (y = -0.04)     |
//! | armrests  | 0.05 wide, 0.40 long, 0.03 high   | right one under the track, left at x = -0.50 |
//! | wheels    | radius 0.30, 0.03 wide             | axle 0.42 below the track, y = 0.05, both sides |
//! | casters   | radius 0.08, 0.03 wide             | at the front (y = 0.48), on the ground       |
//!
//! The ground is 0.72 m below the track (a usual armrest height).

use rerun::RecordingStream;
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::track::Piece;

use crate::names::paths;

type LogResult = Result<(), rerun::RecordingStreamError>;

/// Height of the track above the ground, m.
pub const TRACK_HEIGHT: f32 = 0.72;
/// Seat top below the track, m.
pub const SEAT_DROP: f32 = 0.22;
/// Seat width (x), depth (y), thickness (z), m.
pub const SEAT_SIZE: [f32; 3] = [0.46, 0.45, 0.05];
/// Seat centre in x, m (the seat lies on the -x side of the track).
pub const SEAT_X: f32 = -0.25;
/// Rear wheel radius, m.
pub const WHEEL_RADIUS: f32 = 0.30;
/// Caster radius, m.
pub const CASTER_RADIUS: f32 = 0.08;

/// Rotation taking local +z to +x (a quarter turn about +y), as (x, y, z, w).
const Z_TO_X: [f32; 4] = [
    0.0,
    std::f32::consts::FRAC_1_SQRT_2,
    0.0,
    std::f32::consts::FRAC_1_SQRT_2,
];

fn quat(xyzw: [f32; 4]) -> rerun::Quaternion {
    rerun::Quaternion::from_xyzw(xyzw)
}

/// Longest angle an arc of the drawn track turns between two points, rad (5°).
pub const ARC_STEP: f64 = std::f64::consts::PI / 36.0;

/// The track as drawn: points of one line strip at the track's height (z = 0), frame 0. On
/// the straight track ([`wmra_model::track::Track::is_straight_y`]), the line from the
/// least to the greatest `y_b`; otherwise every piece of `chain.track()` in order of `s`,
/// a line by its ends, an arc every [`ARC_STEP`] at most (its ends included), each junction
/// once.
pub fn track_strip(chain: &Chain) -> Vec<[f32; 3]> {
    let track = chain.track();
    if track.is_straight_y() {
        let y = chain.model().limits().position[wmra_model::Y_B];
        return vec![[0.0, y.min as f32, 0.0], [0.0, y.max as f32, 0.0]];
    }
    let mut pts: Vec<[f32; 3]> = Vec::new();
    for piece in track.pieces() {
        let (s0, len) = (piece.s0(), piece.length());
        let n = match *piece {
            Piece::Line { .. } => 1,
            Piece::Arc { radius, .. } => ((len / radius / ARC_STEP).ceil() as usize).max(2),
        };
        let first = usize::from(!pts.is_empty());
        for i in first..=n {
            let p = piece.at(s0 + len * i as f64 / n as f64).p;
            pts.push([p.x as f32, p.y as f32, 0.0]);
        }
    }
    pts
}

/// Log everything that never changes. `workspace`: include the workspace point sets.
pub fn log_static(rec: &RecordingStream, chain: &Chain, workspace: bool) -> LogResult {
    rec.log_static(paths::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    let axes = [[0.15, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.15]];
    rec.log_static(
        paths::FRAME0,
        &rerun::Arrows3D::from_vectors(axes).with_colors([
            rerun::Color::from_rgb(230, 50, 50),
            rerun::Color::from_rgb(50, 200, 50),
            rerun::Color::from_rgb(60, 90, 230),
        ]),
    )?;
    // The axis names just beyond the tips (an arrow's own label sits near its origin, where
    // the three would overlap the carriage).
    rec.log_static(
        format!("{}/labels", paths::FRAME0),
        &rerun::Points3D::new(axes.map(|v| v.map(|x| x * 1.2)))
            .with_radii([0.001])
            .with_labels(["x0", "y0", "z0"]),
    )?;
    rec.log_static(
        paths::TRACK,
        &rerun::LineStrips3D::new([track_strip(chain)])
            .with_colors([rerun::Color::from_rgb(120, 120, 130)])
            .with_radii([0.006]),
    )?;
    log_wheelchair(rec)?;
    log_series_styles(rec, chain)?;
    log_arm_geometry(rec, chain)?;
    log_projection_axes(rec)?;
    if workspace {
        if chain.is_straight() {
            log_workspace(rec, chain.model())?;
        } else {
            log_chain_workspace(rec, chain)?;
        }
    }
    Ok(())
}

/// The shapes of one part of the wheelchair, in frame 0.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Boxes: centres and full sizes along x0, y0, z0, m.
    Boxes {
        /// Centres.
        centers: Vec<[f32; 3]>,
        /// Sizes.
        sizes: Vec<[f32; 3]>,
    },
    /// Cylinders with their axes along x0 (wheels and casters): centres, length, radius, m.
    Cylinders {
        /// Centres.
        centers: Vec<[f32; 3]>,
        /// Length along the axis.
        length: f32,
        /// Radius.
        radius: f32,
    },
}

/// One part of the wheelchair, `world/wheelchair/<name>`: its shapes and their colour (RGB).
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// Entity name under [`paths::WHEELCHAIR`].
    pub name: &'static str,
    /// Its shapes.
    pub shape: Shape,
    /// Its colour.
    pub color: [u8; 3],
}

/// The wheelchair of the module table, part by part: what the Rerun scene and the MCAP scene
/// both draw.
pub fn wheelchair() -> Vec<Part> {
    // Light enough to read against the viewer's dark background, opaque (it stands behind the
    // arm from the default camera, see `crate::blueprint::EYE`).
    let chair = [105, 115, 132];
    let tyre = [150, 155, 165];
    let seat_z = -SEAT_DROP - SEAT_SIZE[2] / 2.0;
    let seat_y = 0.0 + SEAT_SIZE[1] / 2.0;
    let axle_z = -TRACK_HEIGHT + WHEEL_RADIUS;
    let caster_z = -TRACK_HEIGHT + CASTER_RADIUS;
    vec![
        Part {
            name: "seat",
            shape: Shape::Boxes {
                centers: vec![[SEAT_X, seat_y, seat_z]],
                sizes: vec![SEAT_SIZE],
            },
            color: chair,
        },
        Part {
            name: "backrest",
            shape: Shape::Boxes {
                centers: vec![[SEAT_X, -0.04, -SEAT_DROP + 0.225]],
                sizes: vec![[SEAT_SIZE[0], 0.04, 0.45]],
            },
            color: chair,
        },
        Part {
            name: "armrests",
            shape: Shape::Boxes {
                centers: vec![[0.0, 0.20, -0.03], [-0.50, 0.20, -0.015]],
                sizes: vec![[0.05, 0.40, 0.03], [0.05, 0.40, 0.03]],
            },
            color: chair,
        },
        Part {
            name: "wheels",
            shape: Shape::Cylinders {
                centers: vec![[0.04, 0.05, axle_z], [SEAT_X * 2.0 - 0.04, 0.05, axle_z]],
                length: 0.03,
                radius: WHEEL_RADIUS,
            },
            color: tyre,
        },
        Part {
            name: "casters",
            shape: Shape::Cylinders {
                centers: vec![
                    [-0.04, 0.48, caster_z],
                    [SEAT_X * 2.0 + 0.04, 0.48, caster_z],
                ],
                length: 0.03,
                radius: CASTER_RADIUS,
            },
            color: tyre,
        },
    ]
}

/// A quarter turn about +y taking local +z to +x, as (x, y, z, w): the orientation of the
/// [`Shape::Cylinders`] (whose own axis is z).
pub const CYLINDER_ALONG_X: [f32; 4] = Z_TO_X;

fn log_wheelchair(rec: &RecordingStream) -> LogResult {
    for part in wheelchair() {
        let path = format!("{}/{}", paths::WHEELCHAIR, part.name);
        let [r, g, b] = part.color;
        let color = rerun::Color::from_rgb(r, g, b);
        match part.shape {
            Shape::Boxes { centers, sizes } => rec.log_static(
                path,
                &rerun::Boxes3D::from_centers_and_sizes(centers, sizes)
                    .with_colors([color])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?,
            Shape::Cylinders {
                centers,
                length,
                radius,
            } => {
                let n = centers.len();
                rec.log_static(
                    path,
                    &rerun::Cylinders3D::from_lengths_and_radii(vec![length; n], vec![radius; n])
                        .with_centers(centers)
                        .with_quaternions(vec![quat(Z_TO_X); n])
                        .with_colors([color])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?
            }
        }
    }
    Ok(())
}

/// The carriage block, in the frame of the carriage (B without a rail, C with one).
fn carriage_block() -> rerun::Boxes3D {
    rerun::Boxes3D::from_centers_and_sizes([[0.0, 0.0, -0.02]], [[0.10, 0.08, 0.04]])
        .with_colors([rerun::Color::from_rgb(90, 90, 100)])
        .with_fill_mode(rerun::FillMode::Solid)
}

/// Link geometry in each frame's own coordinates (see `wmra_model::kinematics`): the carriage
/// block under frame B, the turntable column from the carriage up to the shoulder (frame 1),
/// the upper arm along x2 (length a2), the forearm along x3 (length a3), the tool point. With
/// a rail, the carriage block and the rail hang under frame C ([`paths::RAIL`]) and the slider
/// under frame B.
fn log_arm_geometry(rec: &RecordingStream, chain: &Chain) -> LogResult {
    let g = chain.model().geometry();
    let (d1, a2, a3) = (g.d1 as f32, g.a2 as f32, g.a3 as f32);
    let metal = rerun::Color::from_rgb(225, 228, 235);
    let joint = rerun::Color::from_rgb(240, 150, 40);
    let [carriage, turntable, upper, fore, tool] = paths::FRAMES;
    for frame in paths::FRAMES {
        rec.log_static(frame, &rerun::TransformAxes3D::new(0.04))?;
    }
    match chain.rail() {
        None => rec.log_static(format!("{carriage}/geometry"), &carriage_block())?,
        Some(rail) => {
            rec.log_static(format!("{}/carriage", paths::RAIL), &carriage_block())?;
            let (lo, hi) = (rail.range.min as f32, rail.range.max as f32);
            rec.log_static(
                format!("{}/geometry", paths::RAIL),
                &rerun::LineStrips3D::new([[[0.0, 0.0, lo], [0.0, 0.0, hi]]])
                    .with_colors([rerun::Color::from_rgb(150, 150, 165)])
                    .with_radii([0.008]),
            )?;
            // The default slider: an 8 x 8 x 4 cm block under the base.
            rec.log_static(
                paths::SLIDER,
                &rerun::Boxes3D::from_centers_and_sizes([[0.0, 0.0, -0.02]], [[0.08, 0.08, 0.04]])
                    .with_colors([rerun::Color::from_rgb(120, 110, 150)])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?;
        }
    }
    rec.log_static(
        format!("{turntable}/geometry"),
        &rerun::Cylinders3D::from_lengths_and_radii([d1], [0.04])
            .with_centers([[0.0, 0.0, -d1 / 2.0]])
            .with_colors([metal])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        format!("{upper}/geometry"),
        &rerun::Capsules3D::from_lengths_and_radii([a2], [0.015])
            .with_quaternions([quat(Z_TO_X)])
            .with_colors([metal])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        format!("{upper}/joint"),
        &rerun::Cylinders3D::from_lengths_and_radii([0.045], [0.02])
            .with_colors([joint])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        format!("{fore}/geometry"),
        &rerun::Capsules3D::from_lengths_and_radii([a3], [0.012])
            .with_quaternions([quat(Z_TO_X)])
            .with_colors([metal])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        format!("{fore}/joint"),
        &rerun::Cylinders3D::from_lengths_and_radii([0.04], [0.017])
            .with_colors([joint])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        format!("{tool}/geometry"),
        &rerun::Points3D::new([[0.0f32, 0.0, 0.0]])
            .with_radii([0.012])
            .with_colors([rerun::Color::from_rgb(255, 170, 0)]),
    )?;
    Ok(())
}

/// The workspace maps of the model core, one toggleable entity each.
fn log_workspace(rec: &RecordingStream, model: &wmra_model::Model) -> LogResult {
    let maps =
        wmra_model::workspace::maps(model, &wmra_model::workspace::WorkspaceSettings::default());
    let palette = [
        rerun::Color::from_unmultiplied_rgba(80, 160, 255, 120),
        rerun::Color::from_unmultiplied_rgba(120, 220, 120, 120),
        rerun::Color::from_unmultiplied_rgba(230, 120, 230, 120),
        rerun::Color::from_unmultiplied_rgba(240, 200, 80, 120),
    ];
    for (i, map) in maps.iter().enumerate() {
        let name = entity_name(map.name);
        rec.log_static(
            format!("{}/{name}", paths::WORKSPACE),
            &rerun::Points3D::new(
                map.points
                    .iter()
                    .map(|p| [p.x as f32, p.y as f32, p.z as f32]),
            )
            .with_radii([0.002])
            .with_colors([palette[i % palette.len()]]),
        )?;
        rec.log_static(
            format!("{}/{name}/description", paths::WORKSPACE),
            &rerun::TextDocument::new(format!(
                "{}: {} ({} = {:.6} {}, {} points)",
                map.name,
                map.description,
                measure_name(map.unit),
                map.measure,
                map.unit,
                map.points.len()
            )),
        )?;
    }
    Ok(())
}

/// Values per angle of the chain's workspace sample.
pub const CHAIN_ANGLE_SAMPLES: usize = 11;
/// Spacing of the chain's workspace sample along `s`, m.
pub const CHAIN_S_STEP: f64 = 0.05;
/// Values of `z_b` in the chain's workspace sample (with a rail).
pub const CHAIN_ZB_SAMPLES: usize = 5;

/// `n` evenly spaced values over `[r.min, r.max]` (ends included); an infinite range is
/// `fallback`.
fn grid(r: wmra_model::Range, n: usize, fallback: [f64; 2]) -> Vec<f64> {
    let [a, b] = if r.min.is_finite() && r.max.is_finite() {
        [r.min, r.max]
    } else {
        fallback
    };
    if n <= 1 || a == b {
        return vec![a];
    }
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// The tool positions of the chain over a joint-space grid ([`CHAIN_ANGLE_SAMPLES`] per
/// angle, `s` every [`CHAIN_S_STEP`], [`CHAIN_ZB_SAMPLES`] values of `z_b` with the rail):
/// where the arm reaches from anywhere on its track and rail (no measure: the model core's
/// maps are those of the straight track).
pub fn chain_workspace_points(chain: &Chain) -> Vec<[f32; 3]> {
    let lim = chain.position_limits();
    let pi = std::f64::consts::PI;
    let angles: Vec<Vec<f64>> = (0..3)
        .map(|j| grid(lim[j], CHAIN_ANGLE_SAMPLES, [-pi, pi]))
        .collect();
    let len = chain.track().length();
    let s_fallback = if len.is_finite() {
        [0.0, len]
    } else {
        [0.0, 0.0]
    };
    let s_span = if lim[S].min.is_finite() && lim[S].max.is_finite() {
        lim[S].max - lim[S].min
    } else {
        s_fallback[1] - s_fallback[0]
    };
    let ns = ((s_span / CHAIN_S_STEP).ceil() as usize + 1).max(2);
    let ss = grid(lim[S], ns, s_fallback);
    let zs = match chain.rail() {
        Some(_) => grid(lim[Z_B], CHAIN_ZB_SAMPLES, [0.0, 0.0]),
        None => vec![0.0],
    };
    let mut pts =
        Vec::with_capacity(angles.iter().map(Vec::len).product::<usize>() * ss.len() * zs.len());
    for &z in &zs {
        for &s in &ss {
            for &t1 in &angles[0] {
                for &t2 in &angles[1] {
                    for &t3 in &angles[2] {
                        let q = wmra_model::Vector5::new(t1, t2, t3, s, z);
                        let p = chain.tool_position(&q);
                        pts.push([p.x as f32, p.y as f32, p.z as f32]);
                    }
                }
            }
        }
    }
    pts
}

/// The chain's workspace sample ([`chain_workspace_points`]) as the toggleable entity
/// `world/workspace/chain`.
fn log_chain_workspace(rec: &RecordingStream, chain: &Chain) -> LogResult {
    let pts = chain_workspace_points(chain);
    let path = format!("{}/chain", paths::WORKSPACE);
    rec.log_static(
        path.as_str(),
        &rerun::Points3D::new(pts.iter().copied())
            .with_radii([0.002])
            .with_colors([rerun::Color::from_unmultiplied_rgba(80, 160, 255, 120)]),
    )?;
    let rail = if chain.rail().is_some() {
        format!(", {CHAIN_ZB_SAMPLES} of z_b")
    } else {
        String::new()
    };
    rec.log_static(
        format!("{path}/description"),
        &rerun::TextDocument::new(format!(
            "chain: tool positions with the base anywhere on the track{}, over a joint-space grid ({CHAIN_ANGLE_SAMPLES} values per angle, s every {CHAIN_S_STEP} m{rail}; {} points; no measure)",
            if chain.rail().is_some() { " and the rail" } else { "" },
            pts.len()
        )),
    )?;
    Ok(())
}

fn measure_name(unit: &str) -> &'static str {
    if unit.contains('3') || unit.contains('³') {
        "volume"
    } else {
        "area"
    }
}

/// `[A-Za-z0-9_-]` only (entity path part).
fn entity_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "unnamed".into()
    } else {
        s
    }
}

/// The 2D frame of each projection (`projections/<plane>/path`: the plane's second axis up,
/// as in the paper's figures) and its axes, 0.1 m long.
fn log_projection_axes(rec: &RecordingStream) -> LogResult {
    let names = ["x0", "y0", "z0"];
    let colors = [
        rerun::Color::from_rgb(230, 50, 50),
        rerun::Color::from_rgb(50, 200, 50),
        rerun::Color::from_rgb(60, 90, 230),
    ];
    for (plane, [a, b]) in paths::PLANES {
        let frame = format!("{}/{plane}/path", paths::PROJECTIONS);
        // 2D views draw +y down; flip it so that the plane's second axis points up.
        rec.log_static(
            frame.as_str(),
            &rerun::Transform3D::from_scale([1.0, -1.0, 1.0]),
        )?;
        rec.log_static(
            format!("{frame}/axes"),
            &rerun::Arrows2D::from_vectors([[0.1, 0.0], [0.0, 0.1]])
                .with_colors([colors[a], colors[b]])
                .with_radii([0.002]),
        )?;
        // The names beyond the tips, as in 3D.
        rec.log_static(
            format!("{frame}/axes/labels"),
            &rerun::Points2D::new([[0.13, 0.0], [0.0, 0.13]])
                .with_labels([names[a], names[b]])
                .with_colors([colors[a], colors[b]])
                .with_radii([rerun::Radius::new_ui_points(0.5)]),
        )?;
    }
    Ok(())
}

/// Colour of joint `j` (θ1 red, θ2 green, θ3 blue, y_b or s violet, z_b teal), bright enough
/// for a black plot.
pub const JOINT_COLORS: [[u8; 3]; 5] = [
    [240, 90, 90],
    [90, 210, 100],
    [100, 150, 255],
    [200, 130, 255],
    [60, 210, 200],
];

/// Names, colours and widths of the plotted series (static, on the scalar entities), for the
/// chain's joints (`chain.joint_names()`) and torques ([`paths::tau_names`]). A plot shows
/// one kind of series of θ1-θ3 (each joint its colour) or the parts of one quantity of the
/// track (each part its colour); references and torque parts that are switched off in the
/// default layout are lighter and thinner.
pub fn log_series_styles(rec: &RecordingStream, chain: &Chain) -> LogResult {
    use crate::names::paths as p;
    let lighten = |c: [u8; 3]| c.map(|x| x + (255 - x) / 2);
    let joints = chain.joint_names();
    let taus = p::tau_names(chain.dof());
    let sets: [(&str, &[&str], &str, f32, bool); 8] = [
        (p::Q, joints, "", 2.0, false),
        (p::Q_REF, joints, " ref", 1.0, true),
        (p::QD, joints, " rate", 2.0, false),
        (p::QD_REF, joints, " rate ref", 1.0, true),
        (p::TAU, taus, "", 2.0, false),
        (p::TAU_FF, taus, " feed-forward", 1.5, true),
        (p::TAU_FB, taus, " feedback", 1.5, false),
        (p::ERROR, joints, " error", 1.5, false),
    ];
    for (path, names, suffix, width, light) in sets {
        for (j, name) in names.iter().enumerate() {
            let c = if light {
                lighten(JOINT_COLORS[j])
            } else {
                JOINT_COLORS[j]
            };
            rec.log_static(
                format!("{path}/{name}"),
                &rerun::SeriesLines::new()
                    .with_names([format!("{name}{suffix}")])
                    .with_colors([rerun::Color::from_rgb(c[0], c[1], c[2])])
                    .with_widths([width]),
            )?;
        }
    }
    // The track force plot shows F4 and its two parts: three colours of their own.
    for (path, c) in [(p::TAU_FF, [90, 210, 230]), (p::TAU_FB, [255, 175, 60])] {
        let suffix = if path == p::TAU_FF {
            "feed-forward"
        } else {
            "feedback"
        };
        rec.log_static(
            format!("{path}/F4"),
            &rerun::SeriesLines::new()
                .with_names([format!("F4 {suffix}")])
                .with_colors([rerun::Color::from_rgb(c[0], c[1], c[2])])
                .with_widths([1.5]),
        )?;
    }
    rec.log_static(
        format!("{}/tool", p::ERROR),
        &rerun::SeriesLines::new()
            .with_names(["tool position error"])
            .with_colors([rerun::Color::from_rgb(255, 210, 70)])
            .with_widths([2.0]),
    )?;
    Ok(())
}
