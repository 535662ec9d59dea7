//! The figures, each drawn once through plotters' bitmap backend (PNG) and once through its SVG
//! backend, from the same drawing code.
//!
//! Conventions: frame 0 axes (X, Y along the track, Z up), metres; angles in degrees on the
//! plots (rad in the data); torques in N·m, the track force in N; sim time in s. A planned
//! curve is drawn thick and pale, the simulated one thin and dark on top of it, so both stay
//! visible where they coincide.
//!
//! Each figure is data first: a `Plot`, the layout of its panels, each panel a scene in 3D or
//! projected, or quantities against time; one function draws every plot.
//!
//! - `panel.rs`: `Plot` and `Panel`, the one drawing function, the axis and legend styles all
//!   panels share.
//! - `scene.rs`: point clouds, paths and markers in frame 0, viewed in 3D or projected.
//! - `time.rs`: curves and reference lines against sim time.
//! - `workspace.rs`: Fig. 4-6, the workspace maps.
//! - `path.rs`: Fig. 7-10, the tool path.
//! - `motion.rs`: Fig. 11-12 and the track-vs-fixed-base comparison.
//! - `future.rs`: Fig. 13 (the track round the chair) and the rail's reach.
//! - `thin.rs`: deterministic thinning of clouds and curves.

mod axes;
mod future;
mod motion;
mod panel;
mod path;
mod scene;
mod thin;
mod time;
mod workspace;

use std::error::Error;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use wmra_model::Model;

use crate::data::{Comparison, Future, Report, Scenario};
use crate::font::FAMILY;
use crate::ReportError;
use panel::{Panel, Plot};
use scene::Proj;

type Res = Result<(), Box<dyn Error>>;

/// Colour of each coordinate (theta1 / tau1 … y_b / F4).
const JOINT: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];
/// Colour of each scenario, in order.
const SCENARIO: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];
const TRACK_CLOUD: RGBColor = RGBColor(70, 130, 220);
const FIXED_CLOUD: RGBColor = RGBColor(230, 85, 13);
const GREY: RGBColor = RGBColor(120, 120, 120);
const GRID: RGBColor = RGBColor(225, 225, 225);

/// `c` blended with white (`amount` of white), opaque: pale without the darkening where a
/// translucent thick line overlaps itself.
fn lighten(c: RGBColor, amount: f64) -> RGBColor {
    let f = |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * amount).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// Largest number of points per cloud drawn into a PNG (the rest are thinned out
/// deterministically).
const MAX_CLOUD_PNG: usize = 40_000;
/// The same for an SVG, where every point is an element of the file.
const MAX_CLOUD_SVG: usize = 3_000;

/// The figure files of a report, in order: `(stem, caption)`.
pub fn list(r: &Report) -> Vec<(String, String)> {
    let mut v = vec![
        (
            "fig04_workspace_xz".to_string(),
            "Fig. 4 — workspace at θ1 = 0 in the X-Z plane".to_string(),
        ),
        (
            "fig05_workspace_along_track".to_string(),
            "Fig. 5 — workspace at θ1 = 0 along the track".to_string(),
        ),
        (
            "fig06_workspace_full".to_string(),
            "Fig. 6 — workspace with θ1 over its range, track vs fixed base".to_string(),
        ),
        (
            "fig07_path_3d".to_string(),
            "Fig. 7 — tool path Pos1 → Pos2".to_string(),
        ),
        (
            "fig08_path_xy".to_string(),
            "Fig. 8 — tool path, X-Y projection".to_string(),
        ),
        (
            "fig09_path_xz".to_string(),
            "Fig. 9 — tool path, X-Z projection".to_string(),
        ),
        (
            "fig10_path_yz".to_string(),
            "Fig. 10 — tool path, Y-Z projection".to_string(),
        ),
    ];
    for s in &r.scenarios {
        v.push((
            format!("fig11_joints_{}", s.key),
            format!("Fig. 11 — joint angles and track position, {}", s.title),
        ));
    }
    for s in &r.scenarios {
        v.push((
            format!("fig12_torques_{}", s.key),
            format!("Fig. 12 — torques and track force, {}", s.title),
        ));
    }
    if r.comparison.is_some() {
        v.push((
            "compare_arm_torques_track_vs_fixed".to_string(),
            "Arm torques for one tool task: track moving vs fixed base".to_string(),
        ));
    }
    if r.future.is_some() {
        v.push((
            "fig13_track_round_chair".to_string(),
            "Fig. 13 — the track round the chair: reach from above, and a run round the front-right corner"
                .to_string(),
        ));
        v.push((
            "fig13b_rail_reach".to_string(),
            "The vertical rail: reach from the floor to the user's mouth (front and side views)"
                .to_string(),
        ));
    }
    v
}

/// Draw figure `stem` of `r` into `dir` as `stem.png` and `stem.svg`.
pub fn render(
    dir: &Path,
    r: &Report,
    stem: &str,
    caption: &str,
) -> Result<Vec<PathBuf>, ReportError> {
    let fig = Fig::of(r, stem)?;
    let size = fig.size();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let plot_err = |file: &Path, e: Box<dyn Error>| ReportError::Plot {
        file: file.display().to_string(),
        message: e.to_string(),
    };
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_root(&root, &fig, caption, MAX_CLOUD_PNG)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| plot_err(&png, e))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_root(&root, &fig, caption, MAX_CLOUD_SVG)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| plot_err(&svg, e))?;
    }
    Ok(vec![png, svg])
}

/// What one figure shows.
enum Fig<'a> {
    Plane(&'a Report),
    AlongTrack(&'a Report),
    Full(&'a Report),
    Path3d(&'a Report),
    PathProj(&'a Report, Proj),
    Joints(&'a Model, &'a Scenario),
    Torques(&'a Scenario),
    Compare(&'a Comparison),
    RoundChair(&'a Future),
    Rail(&'a Future),
}

impl<'a> Fig<'a> {
    fn of(r: &'a Report, stem: &str) -> Result<Self, ReportError> {
        let scenario = |prefix: &str| {
            r.scenarios
                .iter()
                .find(|s| stem.strip_prefix(prefix) == Some(s.key.as_str()))
        };
        let fig = match stem {
            "fig04_workspace_xz" => Some(Fig::Plane(r)),
            "fig05_workspace_along_track" => Some(Fig::AlongTrack(r)),
            "fig06_workspace_full" => Some(Fig::Full(r)),
            "fig07_path_3d" => Some(Fig::Path3d(r)),
            "fig08_path_xy" => Some(Fig::PathProj(r, Proj::Xy)),
            "fig09_path_xz" => Some(Fig::PathProj(r, Proj::Xz)),
            "fig10_path_yz" => Some(Fig::PathProj(r, Proj::Yz)),
            "compare_arm_torques_track_vs_fixed" => r.comparison.as_ref().map(Fig::Compare),
            "fig13_track_round_chair" => r.future.as_ref().map(Fig::RoundChair),
            "fig13b_rail_reach" => r.future.as_ref().map(Fig::Rail),
            _ => scenario("fig11_joints_")
                .map(|s| Fig::Joints(&r.model, s))
                .or_else(|| scenario("fig12_torques_").map(Fig::Torques)),
        };
        fig.ok_or_else(|| ReportError::Input {
            what: "figure".to_string(),
            message: format!("no figure {stem:?} in this report"),
        })
    }

    fn size(&self) -> (u32, u32) {
        match self {
            Fig::Plane(_) => (1100, 900),
            Fig::AlongTrack(_) => (1600, 800),
            Fig::Full(_) => (1600, 1300),
            Fig::Path3d(_) => (1300, 850),
            Fig::PathProj(..) => (1200, 900),
            Fig::Joints(..) | Fig::Torques(_) | Fig::Compare(_) => (1300, 950),
            Fig::RoundChair(_) => (1300, 1300),
            Fig::Rail(_) => (1700, 900),
        }
    }

    /// The panels of the figure, clouds thinned to `budget` points.
    fn plot(&self, budget: usize) -> Result<Plot, ReportError> {
        Ok(match self {
            Fig::Plane(r) => workspace::plane(r, budget)?,
            Fig::AlongTrack(r) => workspace::along_track(r, budget)?,
            Fig::Full(r) => workspace::full(r, budget)?,
            Fig::Path3d(r) => Plot::Single(Panel::view3d(path::scene(r, true), None)),
            // Seen from the front the track is a point: leave it out there.
            Fig::PathProj(r, p) => {
                Plot::Single(Panel::view2d(path::scene(r, *p != Proj::Xz), *p, None))
            }
            Fig::Joints(m, s) => motion::joints(m, s),
            Fig::Torques(s) => motion::torques(s),
            Fig::Compare(c) => motion::compare(c),
            Fig::RoundChair(f) => future::track_round_chair(f, budget),
            Fig::Rail(f) => future::rail_reach(f, budget),
        })
    }
}

fn draw_root<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Fig,
    caption: &str,
    budget: usize,
) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let area = root.titled(caption, (FAMILY, 30))?;
    panel::draw(&area, &fig.plot(budget)?)
}
