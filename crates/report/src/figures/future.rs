//! The paper's future work: Fig. 13 (the track along the whole edge of the chair) seen from
//! above with the reachable sets and the run round the corner, and the rail's reach from the
//! floor to the user's mouth seen from the front.

use plotters::prelude::*;
use wmra_model::Vector3;

use super::panel::{Panel, Plot};
use super::scene::{Cloud, Marker, PathLine, Proj, Scene};
use super::thin::{thin, thin_curve, thin_to, MAX_THICK};
use super::{lighten, FIXED_CLOUD, GREY, TRACK_CLOUD};
use crate::data::Future;

const RAIL_CLOUD: RGBColor = RGBColor(44, 160, 44);
const RUN: RGBColor = RGBColor(214, 39, 40);

fn row_cloud(
    f: &Future,
    key: &str,
    label: &str,
    (color, alpha, radius): (RGBColor, f64, u32),
    budget: usize,
) -> Option<Cloud> {
    let row = f.rows.iter().find(|r| r.key == key)?;
    Some(Cloud {
        label: format!("{label} ({:.3} m³)", row.volume_m3),
        pts: thin(f.cloud(key), budget),
        color,
        alpha,
        radius,
    })
}

fn track(f: &Future) -> PathLine {
    PathLine {
        label: Some(format!(
            "track round the chair, L = {:.3} m",
            f.track_length
        )),
        pts: f.track.clone(),
        color: BLACK,
        width: 4,
        alpha: 0.9,
    }
}

fn mouth(f: &Future) -> Marker {
    Marker {
        label: "mouth".to_string(),
        at: f.mouth,
        color: BLACK,
        offset: (9, -20),
    }
}

/// Fig. 13 from above: the reachable sets on the straight track and round the chair, the
/// track, and the run round the front-right corner (tool planned and simulated, carriage).
pub(super) fn track_round_chair(f: &Future, budget: usize) -> Plot {
    let mut clouds: Vec<Cloud> = [
        row_cloud(
            f,
            "round",
            "round the chair",
            (TRACK_CLOUD, 0.12, 2),
            budget,
        ),
        row_cloud(
            f,
            "straight",
            "straight track (the paper's)",
            (FIXED_CLOUD, 0.25, 2),
            budget,
        ),
    ]
    .into_iter()
    .flatten()
    .collect();
    clouds.retain(|c| !c.pts.is_empty());
    let mut paths = vec![track(f)];
    let mut markers = vec![mouth(f)];
    if let Some(c) = &f.corner {
        paths.push(PathLine {
            label: Some("planned tool path".to_string()),
            pts: thin_to(&c.planned_tool, MAX_THICK),
            color: lighten(RUN, 0.55),
            width: 7,
            alpha: 1.0,
        });
        paths.push(PathLine {
            label: Some(format!(
                "simulated tool path (final error {:.2} µm)",
                c.final_error_m * 1e6
            )),
            pts: thin_curve(&c.simulated_tool),
            color: RUN,
            width: 2,
            alpha: 1.0,
        });
        paths.push(PathLine {
            label: Some(format!("carriage, s = {:.3} → {:.3} m", c.s[0], c.s[1])),
            pts: thin_curve(&c.carriage),
            color: GREY,
            width: 3,
            alpha: 1.0,
        });
        markers.push(Marker {
            label: "goal".to_string(),
            at: c.goal,
            color: RUN,
            offset: (9, 8),
        });
    }
    Plot::Single(Panel::view2d(
        Scene {
            clouds,
            paths,
            markers,
        },
        Proj::Xy,
        None,
    ))
}

/// The rail's reach seen from the front (X-Z) and from the side (Y-Z): round the chair with and
/// without the rail, the floor and the armrests' top, the mouth.
pub(super) fn rail_reach(f: &Future, budget: usize) -> Plot {
    let mut clouds: Vec<Cloud> = [
        row_cloud(
            f,
            "round_rail",
            &format!(
                "round the chair + rail z_b in [{:.2}, {:.2}] m",
                f.rail[0], f.rail[1]
            ),
            (RAIL_CLOUD, 0.10, 2),
            budget,
        ),
        row_cloud(
            f,
            "round",
            "round the chair, no rail",
            (TRACK_CLOUD, 0.25, 2),
            budget,
        ),
    ]
    .into_iter()
    .flatten()
    .collect();
    clouds.retain(|c| !c.pts.is_empty());
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for p in &f.track {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let level = |z: f64, label: String, color: RGBColor| PathLine {
        label: Some(label),
        pts: vec![
            Vector3::new(lo.x - 0.35, lo.y - 0.35, z),
            Vector3::new(hi.x + 0.35, hi.y + 0.35, z),
        ],
        color,
        width: 3,
        alpha: 0.9,
    };
    let scene = std::rc::Rc::new(Scene {
        clouds,
        paths: vec![
            level(f.floor_z, format!("floor, z = {:.2} m", f.floor_z), BLACK),
            level(0.0, "armrests' top (the track), z = 0".to_string(), GREY),
        ],
        markers: vec![mouth(f)],
    });
    Plot::Columns([
        Panel::view2d(std::rc::Rc::clone(&scene), Proj::Xz, Some(Proj::Xz.title())),
        Panel::view2d(scene, Proj::Yz, Some(Proj::Yz.title())),
    ])
}
