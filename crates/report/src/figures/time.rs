//! Quantities against sim time: curves (planned thick and pale, simulated thin and dark,
//! dashed), horizontal reference lines (joint limits), and the panel that draws them.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::axes::{legend, mesh};
use super::thin::{thin_curve, thin_to, MAX_THICK};
use super::{lighten, Res};
use crate::data::Trace;
use crate::font::FAMILY;

#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Look {
    /// Thick and pale: the plan.
    Planned,
    /// Thin and dark: the simulation.
    Simulated,
    /// Dashed.
    Dashed,
}

pub(super) struct Curve {
    pub(super) label: String,
    pub(super) pts: Vec<(f64, f64)>,
    pub(super) color: RGBColor,
    pub(super) look: Look,
}

/// A horizontal reference line (a joint limit).
pub(super) struct HLine {
    pub(super) label: Option<String>,
    pub(super) y: f64,
    pub(super) color: RGBColor,
}

/// One panel of curves against time.
pub(super) struct TimePanel {
    pub(super) caption: &'static str,
    pub(super) y_desc: &'static str,
    pub(super) curves: Vec<Curve>,
    pub(super) hlines: Vec<HLine>,
    pub(super) legend: SeriesLabelPosition,
}

/// `f(k)` against the sim time of `trace`, thinned for a thin curve.
pub(super) fn series(trace: &Trace, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    let idx: Vec<usize> = (0..trace.len()).collect();
    thin_curve(&idx)
        .into_iter()
        .map(|k| (trace.t[k], f(k)))
        .collect()
}

/// Like [`series`], fewer points, for a thick curve.
pub(super) fn series_thick(trace: &Trace, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    let idx: Vec<usize> = (0..trace.len()).collect();
    thin_to(&idx, MAX_THICK * 2)
        .into_iter()
        .map(|k| (trace.t[k], f(k)))
        .collect()
}

pub(super) fn time_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &TimePanel) -> Res
where
    DB::ErrorType: 'static,
{
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in &p.curves {
        for (t, v) in &c.pts {
            t0 = t0.min(*t);
            t1 = t1.max(*t);
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    for l in &p.hlines {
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
        .caption(p.caption, (FAMILY, 22))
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
    mesh(
        &mut chart,
        ("t (s)", p.y_desc),
        &|v| format!("{v:.1}"),
        &fmt_y,
    )?;
    for l in &p.hlines {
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
    for c in &p.curves {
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
    legend(&mut chart, p.legend.clone(), 15)
}
