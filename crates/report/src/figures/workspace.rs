//! Fig. 4-6: the workspace maps, with the track against a fixed base.

use std::rc::Rc;

use plotters::prelude::*;
use wmra_model::Vector3;

use super::panel::{Panel, Plot};
use super::scene::{Cloud, Marker, PathLine, Proj, Scene};
use super::thin::thin;
use super::{FIXED_CLOUD, TRACK_CLOUD};
use crate::data::Report;
use crate::ReportError;

/// Fig. 4: the X-Z plane at θ1 = 0 and y_b = 0.
pub(super) fn plane(r: &Report, budget: usize) -> Result<Plot, ReportError> {
    let map = r.workspace.map("xz_plane")?;
    let scene = Scene {
        clouds: vec![cloud(
            r,
            "xz_plane",
            format!(
                "tool positions, θ1 = 0, y_b = 0 (area {:.4} m²)",
                map.measure
            ),
            (FIXED_CLOUD, 0.8, 3),
            budget,
        )?],
        paths: Vec::new(),
        markers: vec![shoulder(r)],
    };
    Ok(Plot::Single(Panel::view2d(scene, Proj::Xz, None)))
}

/// Fig. 5: θ1 = 0 along the track, in 3D and from above.
pub(super) fn along_track(r: &Report, budget: usize) -> Result<Plot, ReportError> {
    let scene = Rc::new(Scene {
        clouds: workspace_clouds(r, "along_track", "xz_plane", budget)?,
        paths: vec![track_line(r)],
        markers: Vec::new(),
    });
    Ok(Plot::Columns([
        Panel::view3d(Rc::clone(&scene), Some("3D view")),
        Panel::view2d(scene, Proj::Xy, Some(Proj::Xy.title())),
    ]))
}

/// Fig. 6: θ1 over its range, in 3D and the three projections.
pub(super) fn full(r: &Report, budget: usize) -> Result<Plot, ReportError> {
    let scene = Rc::new(Scene {
        clouds: workspace_clouds(r, "full", "full_fixed_base", budget)?,
        paths: vec![track_line(r)],
        markers: Vec::new(),
    });
    let view = |proj: Proj| Panel::view2d(Rc::clone(&scene), proj, Some(proj.title()));
    Ok(Plot::Grid([
        Panel::view3d(Rc::clone(&scene), Some("3D view")),
        view(Proj::Xy),
        view(Proj::Xz),
        view(Proj::Yz),
    ]))
}

fn cloud(
    r: &Report,
    name: &str,
    label: String,
    (color, alpha, radius): (RGBColor, f64, u32),
    budget: usize,
) -> Result<Cloud, ReportError> {
    let map = r.workspace.map(name)?;
    Ok(Cloud {
        label,
        pts: thin(&map.points, budget),
        color,
        alpha,
        radius,
    })
}

fn shoulder(r: &Report) -> Marker {
    Marker {
        label: "shoulder".to_string(),
        at: Vector3::new(
            0.0,
            r.model.limits().position[3].min.max(0.0),
            r.model.geometry().d1,
        ),
        color: BLACK,
        offset: (9, -20),
    }
}

fn workspace_clouds(
    r: &Report,
    track: &str,
    fixed: &str,
    budget: usize,
) -> Result<Vec<Cloud>, ReportError> {
    let t = r.workspace.map(track)?;
    let f = r.workspace.map(fixed)?;
    let unit = |u: &str| if u == "m^2" { "m²" } else { "m³" };
    let measure = |m: f64, u: &str| {
        if m > 0.0 {
            format!("{m:.4} {}", unit(u))
        } else {
            format!("0 {}", unit(u))
        }
    };
    Ok(vec![
        cloud(
            r,
            track,
            format!("with the track ({})", measure(t.measure, t.unit)),
            (TRACK_CLOUD, 0.22, 2),
            budget,
        )?,
        cloud(
            r,
            fixed,
            format!(
                "fixed base at y_b = 0 ({})",
                if fixed == "xz_plane" {
                    "a plane: no volume".to_string()
                } else {
                    measure(f.measure, f.unit)
                }
            ),
            (FIXED_CLOUD, 0.3, 2),
            budget,
        )?,
    ])
}

/// The track as a grey line along Y at the height of the carriage (frame 0 origin).
pub(super) fn track_line(r: &Report) -> PathLine {
    let t = r.model.limits().position[3];
    let (lo, hi) = if t.min.is_finite() && t.max.is_finite() {
        (t.min, t.max)
    } else {
        (0.0, 0.0)
    };
    PathLine {
        label: Some(format!("track, y_b in [{lo:.2}, {hi:.2}] m")),
        pts: vec![Vector3::new(0.0, lo, 0.0), Vector3::new(0.0, hi, 0.0)],
        color: BLACK,
        width: 4,
        alpha: 0.8,
    }
}
