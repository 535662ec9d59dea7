//! What a sweep writes: `results.csv` (one row per run, in run order) and `summary.png`
//! (final error, peak torques and settle time against the run index).

use std::error::Error;
use std::io::Write;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use wmra_report::font::FAMILY;

use super::exec::Row;
use super::spec::{Layer, RunSpec};

/// The measurement columns of `results.csv`, after `index` and the swept parameters.
pub const MEASURES: [&str; 12] = [
    "success",
    "reason",
    "steps",
    "final_error_m",
    "settle_s",
    "peak_tau_theta1_nm",
    "peak_tau_theta2_nm",
    "peak_tau_theta3_nm",
    "peak_f_y_b_n",
    "energy_j",
    "motion_s",
    "wall_ms",
];

/// A CSV field: quoted when it holds a comma, a quote, a newline or a space; quotes doubled.
pub fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r', ' ', ';']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// The column of the rail's peak force, after `peak_f_y_b_n`, when a run has a 5-DOF model.
pub const RAIL_MEASURE: &str = "peak_f_z_b_n";

/// The measurement columns for a sweep whose largest model has `dof` coordinates.
fn measures(dof: usize) -> Vec<&'static str> {
    let mut m = MEASURES.to_vec();
    if dof > 4 {
        let at = m
            .iter()
            .position(|c| *c == "peak_f_y_b_n")
            .map_or(m.len(), |i| i + 1);
        m.insert(at, RAIL_MEASURE);
    }
    m
}

/// The header line; `dof`: the largest DOF count of the sweep's models (4 or 5).
pub fn header(swept: &[&str], dof: usize) -> String {
    let mut cols = vec!["index".to_string()];
    for k in swept {
        cols.extend(Layer::column_names(k));
    }
    cols.extend(measures(dof).iter().map(|m| m.to_string()));
    cols.join(",")
}

/// The raw cells of the swept keys of one run (merged over `[base]`), before CSV quoting:
/// what [`line`] writes before the measurements.
pub fn params(spec: &RunSpec, swept: &[&str]) -> Vec<String> {
    swept.iter().flat_map(|k| spec.layer.cells(k)).collect()
}

/// One row: the run's value of each swept key (merged over `[base]`), then its measurements.
/// The reason is always quoted.
pub fn line(spec: &RunSpec, swept: &[&str], r: &Row, dof: usize) -> String {
    row_line(&params(spec, swept), r, dof)
}

/// One row from the raw cells of its swept keys ([`params`]) and its measurements.
pub fn row_line(params: &[String], r: &Row, dof: usize) -> String {
    let mut cells = vec![r.index.to_string()];
    cells.extend(params.iter().map(|c| field(c)));
    cells.push(r.success.to_string());
    cells.push(format!("\"{}\"", r.reason.replace('"', "\"\"")));
    cells.push(r.steps.map(|s| s.to_string()).unwrap_or_default());
    cells.push(opt(r.final_error));
    cells.push(opt(r.settle));
    for i in 0..dof.max(4) {
        cells.push(opt(r.peak_tau.as_ref().and_then(|p| p.get(i).copied())));
    }
    cells.push(opt(r.energy));
    cells.push(opt(r.motion));
    cells.push(format!("{:.3}", r.wall_ms));
    cells.join(",")
}

/// Write `results.csv`.
pub fn write_csv(
    w: &mut dyn Write,
    runs: &[RunSpec],
    swept: &[&str],
    rows: &[Row],
) -> std::io::Result<()> {
    let dof = dof_of(runs);
    write_table(
        w,
        &header(swept, dof),
        dof,
        runs.iter()
            .zip(rows)
            .map(|(spec, r)| (params(spec, swept), r)),
    )
}

/// Write `results.csv` from its header ([`header`]), the sweep's DOF count ([`dof_of`] of all
/// its runs) and each row's raw parameter cells ([`params`]) with its measurements, in the
/// order given: the writer of both `wmra sweep` and `wmra sweep merge`.
pub fn write_table<'a, P: AsRef<[String]>>(
    w: &mut dyn Write,
    header: &str,
    dof: usize,
    rows: impl IntoIterator<Item = (P, &'a Row)>,
) -> std::io::Result<()> {
    writeln!(w, "{header}")?;
    for (params, r) in rows {
        writeln!(w, "{}", row_line(params.as_ref(), r, dof))?;
    }
    w.flush()
}

/// The largest DOF count of the runs' models (the default model: 4).
pub fn dof_of(runs: &[RunSpec]) -> usize {
    runs.iter()
        .map(|r| r.model.as_ref().map_or(4, |m| m.dof()))
        .max()
        .unwrap_or(4)
}

const JOINT: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];
/// The legend names of the coordinates (the rail's z_b after the model's four).
const JOINT_LABELS: [&str; 5] = [
    wmra_model::JOINT_NAMES[0],
    wmra_model::JOINT_NAMES[1],
    wmra_model::JOINT_NAMES[2],
    wmra_model::JOINT_NAMES[3],
    "z_b",
];
const OK: RGBColor = RGBColor(31, 119, 180);
const FAILED: RGBColor = RGBColor(214, 39, 40);
const GREY: RGBColor = RGBColor(120, 120, 120);

type Res = Result<(), Box<dyn Error>>;

/// Draw `summary.png` (1400 × 1300 px): three panels against the run index.
pub fn write_figure(path: &Path, title: &str, rows: &[Row]) -> Res {
    wmra_report::font::register()?;
    let root = BitMapBackend::new(path, (1400, 1300)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, (FAMILY, 26))?;
    let parts = root.split_evenly((3, 1));
    let n = rows.len().max(1) as f64;
    let x = -0.5..(n - 0.5);

    // Final tool error, log10.
    let err: Vec<(f64, f64, bool)> = rows
        .iter()
        .filter_map(|r| {
            r.final_error
                .map(|e| (r.index as f64, e.max(1e-12).log10(), r.success))
        })
        .collect();
    let failed_without: Vec<f64> = rows
        .iter()
        .filter(|r| r.final_error.is_none())
        .map(|r| r.index as f64)
        .collect();
    let (lo, hi) = bounds(err.iter().map(|p| p.1), (-6.0, 0.0));
    // Headroom above for the legend.
    let (lo, hi) = (lo.floor() - 0.2, hi.ceil() + 1.5);
    {
        let mut c = chart(&parts[0], "final tool error", x.clone(), lo..hi)?;
        c.configure_mesh()
            .x_desc("run")
            .y_desc("error (m)")
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .y_label_formatter(&|v| {
                if (v - v.round()).abs() < 1e-9 {
                    format!("1e{}", v.round())
                } else {
                    format!("{:.1e}", 10f64.powf(*v))
                }
            })
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        c.draw_series(
            err.iter()
                .filter(|p| p.2)
                .map(|p| Circle::new((p.0, p.1), 3, OK.filled())),
        )?
        .label("succeeded")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, OK.filled()));
        c.draw_series(
            err.iter()
                .filter(|p| !p.2)
                .map(|p| Cross::new((p.0, p.1), 5, FAILED.stroke_width(2))),
        )?
        .label("failed")
        .legend(|(x, y)| Cross::new((x + 10, y), 5, FAILED.stroke_width(2)));
        if !failed_without.is_empty() {
            c.draw_series(
                failed_without
                    .iter()
                    .map(|i| TriangleMarker::new((*i, lo + 0.1), 5, FAILED.filled())),
            )?
            .label("did not run")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, FAILED.filled()));
        }
        legend(&mut c)?;
    }

    // Peak |tau| / effort limit.
    let (_, hi) = bounds(
        rows.iter()
            .filter_map(|r| r.peak_fraction.as_ref())
            .flat_map(|p| p.iter().copied()),
        (0.0, 1.0),
    );
    // Scaled to the data; the limit (1) drawn when it is in range.
    let hi = hi.max(0.04) * 1.25;
    {
        let mut c = chart(
            &parts[1],
            "peak |tau| / effort limit (the limit is 1)",
            x.clone(),
            0.0..hi,
        )?;
        c.configure_mesh()
            .x_desc("run")
            .y_desc("fraction")
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        if hi >= 1.0 {
            c.draw_series(DashedLineSeries::new(
                vec![(-0.5, 1.0), (n - 0.5, 1.0)],
                8,
                6,
                GREY.stroke_width(1),
            ))?
            .label("limit")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        }
        let dof = rows
            .iter()
            .filter_map(|r| r.peak_fraction.as_ref().map(Vec::len))
            .max()
            .unwrap_or(4);
        for (i, color) in JOINT.iter().enumerate().take(dof) {
            let color = *color;
            c.draw_series(rows.iter().filter_map(|r| {
                r.peak_fraction
                    .as_ref()
                    .and_then(|p| p.get(i))
                    .map(|p| Circle::new((r.index as f64, *p), 3, color.filled()))
            }))?
            .label(JOINT_LABELS[i])
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        legend(&mut c)?;
    }

    // Settle time.
    let (_, hi) = bounds(rows.iter().filter_map(|r| r.settle), (0.0, 0.1));
    {
        let mut c = chart(
            &parts[2],
            "settle time after the planned motion",
            x,
            0.0..(hi.max(1e-3) * 1.1),
        )?;
        c.configure_mesh()
            .x_desc("run")
            .y_desc("s")
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        c.draw_series(rows.iter().filter_map(|r| {
            r.settle
                .map(|s| Circle::new((r.index as f64, s), 3, OK.filled()))
        }))?;
    }
    root.present()?;
    Ok(())
}

fn bounds(vals: impl Iterator<Item = f64>, default: (f64, f64)) -> (f64, f64) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        default
    }
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, DB>, Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    Ok(ChartBuilder::on(area)
        .caption(caption, (FAMILY, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x, y)?)
}

fn legend<'a, DB: DrawingBackend + 'a>(c: &mut Chart<'a, DB>) -> Res
where
    DB::ErrorType: 'static,
{
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(GREY)
        .label_font((FAMILY, 15))
        .draw()?;
    Ok(())
}
