//! The figures, each drawn once through plotters' bitmap backend (PNG) and once through its SVG
//! backend, from the same drawing code.
//!
//! Conventions: frame 0 axes (X, Y along the track, Z up), metres; angles in degrees on the
//! plots (rad in the data); torques in N·m, the track force in N; sim time in s. A planned
//! curve is drawn thick and pale, the simulated one thin and dark on top of it, so both stay
//! visible where they coincide.

use std::error::Error;
use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use wmra_model::{Model, Vector3};

use crate::data::{Comparison, Report, Scenario, Trace};
use crate::font::FAMILY;
use crate::ReportError;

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

/// Largest number of points per cloud drawn into a PNG (the rest are thinned out
/// deterministically).
const MAX_CLOUD_PNG: usize = 40_000;
/// The same for an SVG, where every point is an element of the file.
const MAX_CLOUD_SVG: usize = 3_000;
/// Largest number of points per curve drawn.
const MAX_CURVE: usize = 2_000;
/// Largest number of points of a thick (planned) curve: fewer, longer segments draw cleaner.
const MAX_THICK: usize = 150;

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
            "fig13_arm_torques_track_vs_fixed".to_string(),
            "Arm torques for one tool task: track moving vs fixed base".to_string(),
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
            "fig13_arm_torques_track_vs_fixed" => r.comparison.as_ref().map(Fig::Compare),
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
        }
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
    match fig {
        Fig::Plane(r) => fig_plane(&area, r, budget),
        Fig::AlongTrack(r) => fig_along_track(&area, r, budget),
        Fig::Full(r) => fig_full(&area, r, budget),
        Fig::Path3d(r) => view3d(&area, &path_scene(r, true), None),
        // Seen from the front the track is a point: leave it out there.
        Fig::PathProj(r, p) => view2d(&area, &path_scene(r, *p != Proj::Xz), *p, None),
        Fig::Joints(m, s) => fig_joints(&area, m, s),
        Fig::Torques(s) => fig_torques(&area, s),
        Fig::Compare(c) => fig_compare(&area, c),
    }
}

// ---------------------------------------------------------------------------------------------
// Scenes: point clouds, paths and labelled markers in frame 0, viewed in 3D or projected.

/// A point cloud.
struct Cloud {
    label: String,
    pts: Vec<Vector3<f64>>,
    color: RGBColor,
    alpha: f64,
    radius: u32,
}

/// A polyline.
struct PathLine {
    label: Option<String>,
    pts: Vec<Vector3<f64>>,
    color: RGBColor,
    width: u32,
    alpha: f64,
}

/// A labelled point.
struct Marker {
    label: String,
    at: Vector3<f64>,
    color: RGBColor,
    /// Label offset from the point, pixels.
    offset: (i32, i32),
}

#[derive(Default)]
struct Scene {
    clouds: Vec<Cloud>,
    paths: Vec<PathLine>,
    markers: Vec<Marker>,
}

impl Scene {
    fn points(&self) -> impl Iterator<Item = &Vector3<f64>> {
        self.clouds
            .iter()
            .flat_map(|c| c.pts.iter())
            .chain(self.paths.iter().flat_map(|p| p.pts.iter()))
            .chain(self.markers.iter().map(|m| &m.at))
    }

    /// Axis-aligned bounds with a margin of `pad` times the largest span.
    fn bounds(&self, pad: f64) -> [Range<f64>; 3] {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in self.points() {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let span = (0..3)
            .map(|i| hi[i] - lo[i])
            .filter(|s| s.is_finite())
            .fold(0.0_f64, f64::max)
            .max(1e-3);
        std::array::from_fn(|i| {
            if lo[i].is_finite() && hi[i].is_finite() {
                (lo[i] - pad * span)..(hi[i] + pad * span)
            } else {
                -0.1..0.1
            }
        })
    }
}

/// A projection onto a coordinate plane of frame 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Proj {
    Xy,
    Xz,
    Yz,
}

impl Proj {
    fn axes(self) -> (usize, usize) {
        match self {
            Proj::Xy => (0, 1),
            Proj::Xz => (0, 2),
            Proj::Yz => (1, 2),
        }
    }
    fn names(self) -> (&'static str, &'static str) {
        match self {
            Proj::Xy => ("X (m)", "Y (m), along the track"),
            Proj::Xz => ("X (m)", "Z (m)"),
            Proj::Yz => ("Y (m), along the track", "Z (m)"),
        }
    }
    fn title(self) -> &'static str {
        match self {
            Proj::Xy => "X-Y (top view)",
            Proj::Xz => "X-Z (front view)",
            Proj::Yz => "Y-Z (side view)",
        }
    }
}

/// Deterministic thinning to at most `max` items, without the aliasing of a fixed stride
/// (each index kept or not by a hash).
fn thin<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max {
        return v.to_vec();
    }
    let keep = max as f64 / v.len() as f64;
    let threshold = (keep * u64::MAX as f64) as u64;
    v.iter()
        .enumerate()
        .filter(|(i, _)| splitmix(*i as u64) <= threshold)
        .map(|(_, p)| *p)
        .collect()
}

fn splitmix(i: u64) -> u64 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Widen the shorter of two ranges so that one metre has the same length on both axes of a
/// plot `w` × `h` pixels.
fn equal_aspect(x: Range<f64>, y: Range<f64>, w: f64, h: f64) -> (Range<f64>, Range<f64>) {
    let (sx, sy) = (x.end - x.start, y.end - y.start);
    let (cx, cy) = (0.5 * (x.start + x.end), 0.5 * (y.start + y.end));
    let scale = (sx / w).max(sy / h);
    let (hx, hy) = (0.5 * scale * w, 0.5 * scale * h);
    ((cx - hx)..(cx + hx), (cy - hy)..(cy + hy))
}

fn metres(v: &f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" {
        "0.00".to_string()
    } else {
        s
    }
}

/// `c` blended with white (`amount` of white), opaque: pale without the darkening where a
/// translucent thick line overlaps itself.
fn lighten(c: RGBColor, amount: f64) -> RGBColor {
    let f = |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * amount).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// A 2D projection of a scene, axes to scale.
fn view2d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
    proj: Proj,
    caption: Option<&str>,
) -> Res
where
    DB::ErrorType: 'static,
{
    let (a, b) = proj.axes();
    let bounds = scene.bounds(0.05);
    let (w, h) = area.dim_in_pixel();
    let (label_x, label_y, margin) = (60.0, 85.0, 20.0);
    let cap = if caption.is_some() { 40.0 } else { 0.0 };
    let (xr, yr) = equal_aspect(
        bounds[a].clone(),
        bounds[b].clone(),
        (w as f64 - label_y - 2.0 * margin).max(50.0),
        (h as f64 - label_x - 2.0 * margin - cap).max(50.0),
    );
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(margin as i32)
        .x_label_area_size(label_x as i32)
        .y_label_area_size(label_y as i32);
    if let Some(c) = caption {
        builder.caption(c, (FAMILY, 22));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr)?;
    let (xd, yd) = proj.names();
    chart
        .configure_mesh()
        .x_desc(xd)
        .y_desc(yd)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 19))
        .x_label_formatter(&metres)
        .y_label_formatter(&metres)
        .light_line_style(GRID)
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()?;
    let pick = |p: &Vector3<f64>| (p[a], p[b]);
    for c in &scene.clouds {
        let style = c.color.mix(c.alpha).filled();
        let r = c.radius;
        chart
            .draw_series(c.pts.iter().map(|p| Circle::new(pick(p), r, style)))?
            .label(c.label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, style));
    }
    for p in &scene.paths {
        let style = p.color.mix(p.alpha).stroke_width(p.width);
        let s = chart.draw_series(LineSeries::new(p.pts.iter().map(pick), style))?;
        if let Some(l) = &p.label {
            s.label(l.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
        }
    }
    for m in &scene.markers {
        let color = m.color;
        let at = pick(&m.at);
        chart.draw_series(std::iter::once(
            EmptyElement::at(at)
                + Circle::new((0, 0), 6, color.filled())
                + Text::new(
                    m.label.clone(),
                    m.offset,
                    (FAMILY, 17).into_font().color(&color),
                ),
        ))?;
    }
    if !scene.clouds.is_empty() || scene.paths.iter().any(|p| p.label.is_some()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(GREY)
            .label_font((FAMILY, 16))
            .draw()?;
    }
    Ok(())
}

/// A 3D view of a scene (Z up, Y along the track), axes to scale.
fn view3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
    caption: Option<&str>,
) -> Res
where
    DB::ErrorType: 'static,
{
    let [xr, yr, zr] = scene.bounds(0.03);
    let mut builder = ChartBuilder::on(area);
    builder.margin(20);
    if let Some(c) = caption {
        builder.caption(c, (FAMILY, 22));
    }
    // Plotters' 3D y axis is vertical: world (X, Y, Z) is drawn as (X, Z, Y).
    let mut chart = builder.build_cartesian_3d(xr.clone(), zr.clone(), yr.clone())?;
    let spans = [xr.end - xr.start, zr.end - zr.start, yr.end - yr.start];
    let longest = spans.iter().copied().fold(0.0_f64, f64::max).max(1e-9);
    let (w, h) = area.dim_in_pixel();
    let base = f64::from(w.min(h)) * 0.72;
    let px = |s: f64| ((base * s / longest).round() as i32).max(10);
    chart.set_3d_pixel_range((px(spans[0]), px(spans[1]), px(spans[2])));
    chart.with_projection(|mut pb| {
        pb.yaw = 0.75;
        pb.pitch = 0.38;
        pb.scale = 0.95;
        pb.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FAMILY, 14))
        .x_formatter(&metres)
        .y_formatter(&metres)
        .z_formatter(&metres)
        .light_grid_style(GRID)
        .max_light_lines(1)
        .draw()?;
    // With this yaw and pitch plotters puts the X ticks on the edge at Y max, the Y ticks on
    // the edge at X max and the Z ticks on the vertical edge at (X min, Y max): each name goes
    // beyond its tick labels.
    let axis_label = (FAMILY, 18).into_font().color(&BLACK);
    let off = 0.14 * longest;
    let mid = |r: &Range<f64>| 0.5 * (r.start + r.end);
    chart.draw_series([
        Text::new(
            "X (m)",
            (mid(&xr), zr.start, yr.end + off),
            axis_label.clone(),
        ),
        Text::new(
            "Y (m)",
            (xr.end + off, zr.start, mid(&yr)),
            axis_label.clone(),
        ),
        Text::new("Z (m)", (xr.start, zr.end + 0.25 * off, yr.end), axis_label),
    ])?;
    let world = |p: &Vector3<f64>| (p.x, p.z, p.y);
    for c in &scene.clouds {
        let style = c.color.mix(c.alpha).filled();
        let r = c.radius;
        chart
            .draw_series(c.pts.iter().map(|p| Circle::new(world(p), r, style)))?
            .label(c.label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, style));
    }
    for p in &scene.paths {
        let style = p.color.mix(p.alpha).stroke_width(p.width);
        let s = chart.draw_series(LineSeries::new(p.pts.iter().map(world), style))?;
        if let Some(l) = &p.label {
            s.label(l.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
        }
    }
    for m in &scene.markers {
        let color = m.color;
        chart.draw_series(std::iter::once(
            EmptyElement::at(world(&m.at))
                + Circle::new((0, 0), 6, color.filled())
                + Text::new(
                    m.label.clone(),
                    m.offset,
                    (FAMILY, 17).into_font().color(&color),
                ),
        ))?;
    }
    if !scene.clouds.is_empty() || scene.paths.iter().any(|p| p.label.is_some()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(GREY)
            .label_font((FAMILY, 16))
            .draw()?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Fig. 4-6: the workspace.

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

fn fig_plane<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Report, budget: usize) -> Res
where
    DB::ErrorType: 'static,
{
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
    view2d(area, &scene, Proj::Xz, None)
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

fn fig_along_track<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    r: &Report,
    budget: usize,
) -> Res
where
    DB::ErrorType: 'static,
{
    let scene = Scene {
        clouds: workspace_clouds(r, "along_track", "xz_plane", budget)?,
        paths: vec![track_line(r)],
        markers: Vec::new(),
    };
    let (left, right) = area.split_horizontally(area.dim_in_pixel().0 / 2);
    view3d(&left, &scene, Some("3D view"))?;
    view2d(&right, &scene, Proj::Xy, Some(Proj::Xy.title()))
}

fn fig_full<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Report, budget: usize) -> Res
where
    DB::ErrorType: 'static,
{
    let scene = Scene {
        clouds: workspace_clouds(r, "full", "full_fixed_base", budget)?,
        paths: vec![track_line(r)],
        markers: Vec::new(),
    };
    let panels = area.split_evenly((2, 2));
    view3d(&panels[0], &scene, Some("3D view"))?;
    for (panel, proj) in panels[1..].iter().zip([Proj::Xy, Proj::Xz, Proj::Yz]) {
        view2d(panel, &scene, proj, Some(proj.title()))?;
    }
    Ok(())
}

/// The track as a grey line along Y at the height of the carriage (frame 0 origin).
fn track_line(r: &Report) -> PathLine {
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

// ---------------------------------------------------------------------------------------------
// Fig. 7-10: the tool path.

fn path_scene(r: &Report, with_track: bool) -> Scene {
    let mut scene = Scene::default();
    if with_track {
        scene.paths.push(track_line(r));
    }
    for (i, s) in r.scenarios.iter().enumerate() {
        let color = SCENARIO[i % SCENARIO.len()];
        scene.paths.push(PathLine {
            label: Some(format!("{}: planned", s.title)),
            pts: thin_to(&s.planned.tool, MAX_THICK),
            color: lighten(color, 0.6),
            width: 8,
            alpha: 1.0,
        });
        if let Some(sim) = &s.simulated {
            scene.paths.push(PathLine {
                label: Some(format!("{}: co-simulation", s.title)),
                pts: thin_curve(&sim.trace.tool),
                color,
                width: 2,
                alpha: 1.0,
            });
        }
    }
    for c in &r.checks {
        scene.markers.push(Marker {
            label: c.name.clone(),
            at: c.target,
            color: BLACK,
            offset: (9, -22),
        });
    }
    // Starts that are not one of the paper's points (the in-limit start pose).
    for (i, s) in r.scenarios.iter().enumerate() {
        if let Some(start) = s.planned.tool.first() {
            if r.checks.iter().all(|c| (c.target - start).norm() > 1e-3) {
                scene.markers.push(Marker {
                    label: format!("start ({})", s.key),
                    at: *start,
                    color: SCENARIO[i % SCENARIO.len()],
                    offset: (-150, -24),
                });
            }
        }
    }
    scene
}

/// Thin a curve to at most [`MAX_CURVE`] points (plus the last).
fn thin_curve<T: Copy>(v: &[T]) -> Vec<T> {
    thin_to(v, MAX_CURVE)
}

/// Thin a curve by a fixed stride to at most `max` points (plus the last: both ends kept).
fn thin_to<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max.max(2) {
        return v.to_vec();
    }
    let stride = v.len().div_ceil(max.max(2));
    let mut out: Vec<T> = v.iter().step_by(stride).copied().collect();
    if !(v.len() - 1).is_multiple_of(stride) {
        if let Some(last) = v.last() {
            out.push(*last);
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Fig. 11-12 and the comparison: quantities against time.

#[derive(Clone, Copy, PartialEq, Eq)]
enum Look {
    /// Thick and pale: the plan.
    Planned,
    /// Thin and dark: the simulation.
    Simulated,
    /// Dashed.
    Dashed,
}

struct Curve {
    label: String,
    pts: Vec<(f64, f64)>,
    color: RGBColor,
    look: Look,
}

/// A horizontal reference line (a joint limit).
struct HLine {
    label: Option<String>,
    y: f64,
    color: RGBColor,
}

fn series(trace: &Trace, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    let idx: Vec<usize> = (0..trace.len()).collect();
    thin_curve(&idx)
        .into_iter()
        .map(|k| (trace.t[k], f(k)))
        .collect()
}

/// Like [`series`], fewer points, for a thick curve.
fn series_thick(trace: &Trace, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    let idx: Vec<usize> = (0..trace.len()).collect();
    thin_to(&idx, MAX_THICK * 2)
        .into_iter()
        .map(|k| (trace.t[k], f(k)))
        .collect()
}

fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    curves: &[Curve],
    hlines: &[HLine],
    legend: SeriesLabelPosition,
) -> Res
where
    DB::ErrorType: 'static,
{
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for (t, v) in &c.pts {
            t0 = t0.min(*t);
            t1 = t1.max(*t);
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    for l in hlines {
        lo = lo.min(l.y);
        hi = hi.max(l.y);
    }
    if !(t0.is_finite() && t1 > t0) {
        (t0, t1) = (0.0, 1.0);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-3 * hi.abs().max(lo.abs())).max(1e-6);
    let (lo, hi) = (lo - 0.08 * span, hi + 0.08 * span);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, lo..hi)?;
    let fmt_y = |v: &f64| {
        if span >= 10.0 {
            format!("{v:.0}")
        } else if span >= 1.0 {
            format!("{v:.1}")
        } else if span >= 0.1 {
            format!("{v:.2}")
        } else {
            format!("{v:.3}")
        }
    };
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 19))
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&fmt_y)
        .light_line_style(GRID)
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()?;
    for l in hlines {
        let style = l.color.mix(0.7).stroke_width(1);
        let s = chart.draw_series(DashedLineSeries::new(
            vec![(t0, l.y), (t1, l.y)],
            8,
            6,
            style,
        ))?;
        if let Some(label) = &l.label {
            s.label(label.clone()).legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 22, y)], 5, 3, style)
            });
        }
    }
    for c in curves {
        let style = match c.look {
            Look::Planned => lighten(c.color, 0.6).stroke_width(7),
            Look::Simulated => c.color.mix(1.0).stroke_width(2),
            Look::Dashed => c.color.mix(1.0).stroke_width(2),
        };
        let s = if c.look == Look::Dashed {
            chart.draw_series(DashedLineSeries::new(c.pts.clone(), 10, 6, style))?
        } else {
            chart.draw_series(LineSeries::new(c.pts.clone(), style))?
        };
        let look = c.look;
        s.label(c.label.clone()).legend(move |(x, y)| {
            if look == Look::Dashed {
                DashedPathElement::new(vec![(x, y), (x + 22, y)], 6, 4, style).into_dyn()
            } else {
                PathElement::new(vec![(x, y), (x + 22, y)], style).into_dyn()
            }
        });
    }
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.85))
        .border_style(GREY)
        .label_font((FAMILY, 15))
        .draw()?;
    Ok(())
}

const SYMBOL: [&str; 4] = ["θ1", "θ2", "θ3", "y_b"];
const FORCE: [&str; 4] = ["τ1", "τ2", "τ3", "F4"];

fn fig_joints<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, m: &Model, s: &Scenario) -> Res
where
    DB::ErrorType: 'static,
{
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 62 / 100);
    let sim = s.simulated.as_ref().map(|r| &r.trace);
    let mut angles = Vec::new();
    let mut limits = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for j in 0..3 {
        angles.push(Curve {
            label: format!("{} planned", SYMBOL[j]),
            pts: series_thick(&s.planned, |k| s.planned.q[k][j].to_degrees()),
            color: JOINT[j],
            look: Look::Planned,
        });
        if let Some(t) = sim {
            angles.push(Curve {
                label: format!("{} co-simulation", SYMBOL[j]),
                pts: series(t, |k| t.q[k][j].to_degrees()),
                color: JOINT[j],
                look: Look::Simulated,
            });
        }
        for q in &s.planned.q {
            lo = lo.min(q[j].to_degrees());
            hi = hi.max(q[j].to_degrees());
        }
    }
    // The Table 2 limits near the data (within 15 deg of it), so a violation shows.
    for j in 0..3 {
        let r = m.limits().position[j];
        for (bound, which) in [(r.min, "min"), (r.max, "max")] {
            let d = bound.to_degrees();
            if d.is_finite() && d >= lo - 15.0 && d <= hi + 15.0 {
                limits.push(HLine {
                    label: Some(format!("{} {which} = {d:.0}° (Table 2)", SYMBOL[j])),
                    y: d,
                    color: JOINT[j],
                });
            }
        }
    }
    time_panel(
        &top,
        "joint angles",
        "angle (deg)",
        &angles,
        &limits,
        SeriesLabelPosition::UpperLeft,
    )?;
    let mut track = vec![Curve {
        label: "y_b planned".to_string(),
        pts: series_thick(&s.planned, |k| s.planned.q[k][3]),
        color: JOINT[3],
        look: Look::Planned,
    }];
    if let Some(t) = sim {
        track.push(Curve {
            label: "y_b co-simulation".to_string(),
            pts: series(t, |k| t.q[k][3]),
            color: JOINT[3],
            look: Look::Simulated,
        });
    }
    let r = m.limits().position[3];
    let track_limits: Vec<HLine> = [(r.min, "start"), (r.max, "end")]
        .into_iter()
        .filter(|(b, _)| b.is_finite())
        .map(|(b, which)| HLine {
            label: Some(format!("track {which} = {b:.2} m")),
            y: b,
            color: GREY,
        })
        .collect();
    time_panel(
        &bottom,
        "track position",
        "y_b (m)",
        &track,
        &track_limits,
        SeriesLabelPosition::LowerRight,
    )
}

fn fig_torques<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &Scenario) -> Res
where
    DB::ErrorType: 'static,
{
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 62 / 100);
    let sim = s.simulated.as_ref().map(|r| &r.trace);
    let force_curves = |range: Range<usize>| {
        let mut v = Vec::new();
        for j in range {
            v.push(Curve {
                label: format!("{} inverse dynamics along the plan", FORCE[j]),
                pts: series_thick(&s.planned, |k| s.planned.tau[k][j]),
                color: JOINT[j],
                look: Look::Planned,
            });
            if let Some(t) = sim {
                v.push(Curve {
                    label: format!("{} commanded in the co-simulation", FORCE[j]),
                    pts: series(t, |k| t.tau[k][j]),
                    color: JOINT[j],
                    look: Look::Simulated,
                });
            }
        }
        v
    };
    time_panel(
        &top,
        "arm torques",
        "torque (N·m)",
        &force_curves(0..3),
        &[],
        SeriesLabelPosition::UpperRight,
    )?;
    time_panel(
        &bottom,
        "track force",
        "F4 (N)",
        &force_curves(3..4),
        &[],
        SeriesLabelPosition::UpperRight,
    )
}

fn fig_compare<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, c: &Comparison) -> Res
where
    DB::ErrorType: 'static,
{
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 62 / 100);
    let curves = |range: Range<usize>| {
        let mut v = Vec::new();
        for j in range {
            v.push(Curve {
                label: format!("{} track moving", FORCE[j]),
                pts: series(&c.track, |k| c.track.tau[k][j]),
                color: JOINT[j],
                look: Look::Simulated,
            });
            v.push(Curve {
                label: format!("{} fixed base", FORCE[j]),
                pts: series(&c.fixed, |k| c.fixed.tau[k][j]),
                color: JOINT[j],
                look: Look::Dashed,
            });
        }
        v
    };
    time_panel(
        &top,
        "arm torques (inverse dynamics along each plan)",
        "torque (N·m)",
        &curves(0..3),
        &[],
        SeriesLabelPosition::UpperRight,
    )?;
    time_panel(
        &bottom,
        "track force (fixed base: the force the carriage lock holds)",
        "F4 (N)",
        &curves(3..4),
        &[],
        SeriesLabelPosition::UpperRight,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_is_deterministic_and_bounded() {
        let v: Vec<usize> = (0..100_000).collect();
        let a = thin(&v, 1000);
        assert_eq!(a, thin(&v, 1000));
        assert!(a.len() > 800 && a.len() < 1200, "{}", a.len());
        assert_eq!(thin(&v[..10], 1000).len(), 10);
        let c = thin_curve(&v);
        assert!(c.len() <= MAX_CURVE + 1);
        assert_eq!(c.first(), Some(&0));
        assert_eq!(c.last(), Some(&99_999));
    }

    #[test]
    fn equal_aspect_keeps_metres_square() {
        let (x, y) = equal_aspect(0.0..1.0, 0.0..1.0, 200.0, 100.0);
        approx::assert_relative_eq!((x.end - x.start) / 200.0, (y.end - y.start) / 100.0);
        assert!(x.start <= 0.0 && x.end >= 1.0 && y.start <= 0.0 && y.end >= 1.0);
    }
}
