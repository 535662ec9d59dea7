//! The axis and legend styles every panel shares: 2D and 3D scenes and time plots alike.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{Res, GREY, GRID};
use crate::font::FAMILY;

/// A 2D chart in metres or seconds.
pub(super) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The grid, tick labels and axis names of a 2D panel.
pub(super) fn mesh<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    (x_desc, y_desc): (&str, &str),
    x_fmt: &dyn Fn(&f64) -> String,
    y_fmt: &dyn Fn(&f64) -> String,
) -> Res
where
    DB::ErrorType: 'static,
{
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 19))
        .x_label_formatter(x_fmt)
        .y_label_formatter(y_fmt)
        .light_line_style(GRID)
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()?;
    Ok(())
}

/// The legend box of a panel (2D or 3D), text `size` px.
pub(super) fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    size: u32,
) -> Res
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(GREY)
        .label_font((FAMILY, size))
        .draw()?;
    Ok(())
}
