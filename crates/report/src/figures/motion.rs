//! Fig. 11-12 and the comparison: joint angles, the track position, torques and the track
//! force against time, each figure two stacked [`TimePanel`]s.

use std::ops::Range;

use plotters::prelude::*;
use wmra_model::Model;

use super::panel::{Panel, Plot};
use super::time::{series, series_thick, Curve, HLine, Look, TimePanel};
use super::{GREY, JOINT};
use crate::data::{Comparison, Scenario};

const SYMBOL: [&str; 4] = ["θ1", "θ2", "θ3", "y_b"];
const FORCE: [&str; 4] = ["τ1", "τ2", "τ3", "F4"];

/// Fig. 11: the joint angles with the Table 2 limits near them, then the track position.
pub(super) fn joints(m: &Model, s: &Scenario) -> Plot {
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
    Plot::Stacked([
        Panel::Time(TimePanel {
            caption: "joint angles",
            y_desc: "angle (deg)",
            curves: angles,
            hlines: limits,
            legend: SeriesLabelPosition::UpperLeft,
        }),
        Panel::Time(TimePanel {
            caption: "track position",
            y_desc: "y_b (m)",
            curves: track,
            hlines: track_limits,
            legend: SeriesLabelPosition::LowerRight,
        }),
    ])
}

/// Fig. 12: the arm torques, then the track force, planned and commanded.
pub(super) fn torques(s: &Scenario) -> Plot {
    let sim = s.simulated.as_ref().map(|r| &r.trace);
    let curves = |range: Range<usize>| {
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
    forces(["arm torques", "track force"], [curves(0..3), curves(3..4)])
}

/// The comparison: the same torques and force with the track moving and with a fixed base.
pub(super) fn compare(c: &Comparison) -> Plot {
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
    forces(
        [
            "arm torques (inverse dynamics along each plan)",
            "track force (fixed base: the force the carriage lock holds)",
        ],
        [curves(0..3), curves(3..4)],
    )
}

/// Arm torques above the track force, legends upper right.
fn forces([arm, track]: [&'static str; 2], [tau, force]: [Vec<Curve>; 2]) -> Plot {
    let panel = |caption, y_desc, curves| {
        Panel::Time(TimePanel {
            caption,
            y_desc,
            curves,
            hlines: Vec::new(),
            legend: SeriesLabelPosition::UpperRight,
        })
    };
    Plot::Stacked([
        panel(arm, "torque (N·m)", tau),
        panel(track, "F4 (N)", force),
    ])
}
