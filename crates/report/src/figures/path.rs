//! Fig. 7-10: the tool path of every scenario, planned and co-simulated, with the paper's
//! points and the track.

use plotters::prelude::*;

use super::scene::{Marker, PathLine, Scene};
use super::thin::{thin_curve, thin_to, MAX_THICK};
use super::workspace::track_line;
use super::{lighten, SCENARIO};
use crate::data::Report;

/// The scene of the path figures; `with_track` adds the track line.
pub(super) fn scene(r: &Report, with_track: bool) -> Scene {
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
