//! The layout of a figure and the one function that draws every figure: [`Plot`] divides the
//! area, [`Panel`] says what goes into each part (the axis and legend styles every panel
//! shares are [`super::axes`]).

use std::rc::Rc;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::scene::{view2d, view3d, Proj, Scene};
use super::time::{time_panel, TimePanel};
use super::Res;

/// One panel of a figure.
pub(super) enum Panel {
    /// A scene in 3D, with an optional caption.
    View3d(Rc<Scene>, Option<&'static str>),
    /// A scene projected onto a coordinate plane, with an optional caption.
    View2d(Rc<Scene>, Proj, Option<&'static str>),
    /// Quantities against sim time.
    Time(TimePanel),
}

impl Panel {
    pub(super) fn view3d(scene: impl Into<Rc<Scene>>, caption: Option<&'static str>) -> Self {
        Panel::View3d(scene.into(), caption)
    }

    pub(super) fn view2d(
        scene: impl Into<Rc<Scene>>,
        proj: Proj,
        caption: Option<&'static str>,
    ) -> Self {
        Panel::View2d(scene.into(), proj, caption)
    }
}

/// The panels of a figure and how they divide its area.
pub(super) enum Plot {
    /// One panel over the whole area.
    Single(Panel),
    /// Two panels side by side, each half the width.
    Columns([Panel; 2]),
    /// Four panels in a 2 × 2 grid, row by row.
    Grid([Panel; 4]),
    /// Two panels one above the other, the upper one 62 % of the height.
    Stacked([Panel; 2]),
}

/// Draw `plot` into `area`: the one drawing function of every figure.
pub(super) fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, plot: &Plot) -> Res
where
    DB::ErrorType: 'static,
{
    match plot {
        Plot::Single(p) => draw_panel(area, p),
        Plot::Columns([left, right]) => {
            let (a, b) = area.split_horizontally(area.dim_in_pixel().0 / 2);
            draw_panel(&a, left)?;
            draw_panel(&b, right)
        }
        Plot::Grid(panels) => {
            for (a, p) in area.split_evenly((2, 2)).iter().zip(panels) {
                draw_panel(a, p)?;
            }
            Ok(())
        }
        Plot::Stacked([top, bottom]) => {
            let (a, b) = area.split_vertically(area.dim_in_pixel().1 * 62 / 100);
            draw_panel(&a, top)?;
            draw_panel(&b, bottom)
        }
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Res
where
    DB::ErrorType: 'static,
{
    match panel {
        Panel::View3d(scene, caption) => view3d(area, scene, *caption),
        Panel::View2d(scene, proj, caption) => view2d(area, scene, *proj, *caption),
        Panel::Time(t) => time_panel(area, t),
    }
}
