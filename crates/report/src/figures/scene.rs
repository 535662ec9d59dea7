//! Scenes: point clouds, paths and labelled markers in frame 0, viewed in 3D or projected onto
//! a coordinate plane, axes to scale.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;
use wmra_model::Vector3;

use super::axes::{legend, mesh};
use super::{Res, GRID};
use crate::font::FAMILY;

/// A point cloud.
pub(super) struct Cloud {
    pub(super) label: String,
    pub(super) pts: Vec<Vector3<f64>>,
    pub(super) color: RGBColor,
    pub(super) alpha: f64,
    pub(super) radius: u32,
}

/// A polyline.
pub(super) struct PathLine {
    pub(super) label: Option<String>,
    pub(super) pts: Vec<Vector3<f64>>,
    pub(super) color: RGBColor,
    pub(super) width: u32,
    pub(super) alpha: f64,
}

/// A labelled point.
pub(super) struct Marker {
    pub(super) label: String,
    pub(super) at: Vector3<f64>,
    pub(super) color: RGBColor,
    /// Label offset from the point, pixels.
    pub(super) offset: (i32, i32),
}

#[derive(Default)]
pub(super) struct Scene {
    pub(super) clouds: Vec<Cloud>,
    pub(super) paths: Vec<PathLine>,
    pub(super) markers: Vec<Marker>,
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

    /// Whether the scene has anything for a legend.
    fn has_labels(&self) -> bool {
        !self.clouds.is_empty() || self.paths.iter().any(|p| p.label.is_some())
    }
}

/// A projection onto a coordinate plane of frame 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Proj {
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
    pub(super) fn title(self) -> &'static str {
        match self {
            Proj::Xy => "X-Y (top view)",
            Proj::Xz => "X-Z (front view)",
            Proj::Yz => "Y-Z (side view)",
        }
    }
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

/// A 2D projection of a scene, axes to scale.
pub(super) fn view2d<DB: DrawingBackend>(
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
    mesh(&mut chart, proj.names(), &metres, &metres)?;
    draw_scene(&mut chart, scene, |p| (p[a], p[b]))
}

/// A 3D view of a scene (Z up, Y along the track), axes to scale.
pub(super) fn view3d<DB: DrawingBackend>(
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
    draw_scene(&mut chart, scene, |p| (p.x, p.z, p.y))
}

/// The clouds, paths and markers of `scene` in `chart` (2D or 3D), each point placed by `at`,
/// then the legend when there is anything to label.
fn draw_scene<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    scene: &Scene,
    at: impl Fn(&Vector3<f64>) -> CT::From,
) -> Res
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    for c in &scene.clouds {
        let style = c.color.mix(c.alpha).filled();
        let r = c.radius;
        chart
            .draw_series(c.pts.iter().map(|p| Circle::new(at(p), r, style)))?
            .label(c.label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, style));
    }
    for p in &scene.paths {
        let style = p.color.mix(p.alpha).stroke_width(p.width);
        let s = chart.draw_series(LineSeries::new(p.pts.iter().map(&at), style))?;
        if let Some(l) = &p.label {
            s.label(l.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
        }
    }
    for m in &scene.markers {
        let color = m.color;
        chart.draw_series(std::iter::once(
            EmptyElement::at(at(&m.at))
                + Circle::new((0, 0), 6, color.filled())
                + Text::new(
                    m.label.clone(),
                    m.offset,
                    (FAMILY, 17).into_font().color(&color),
                ),
        ))?;
    }
    if scene.has_labels() {
        legend(chart, SeriesLabelPosition::UpperRight, 16)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_keeps_metres_square() {
        let (x, y) = equal_aspect(0.0..1.0, 0.0..1.0, 200.0, 100.0);
        approx::assert_relative_eq!((x.end - x.start) / 200.0, (y.end - y.start) / 100.0);
        assert!(x.start <= 0.0 && x.end >= 1.0 && y.start <= 0.0 && y.end >= 1.0);
    }
}
