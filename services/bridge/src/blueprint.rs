//! The default viewer layout, built with the Rust SDK's blueprint API (rerun 0.36) and sent
//! by the logging thread before the scene, as the application's default and active blueprint:
//!
//! ```text
//! ┌──────────────────────┬──────────────────┬──────────────────┐
//! │                      │ angles (Fig. 11) │ torques (Fig. 12)│
//! │   3D: arm, path      ├──────────────────┼──────────────────┤
//! │   (Fig. 7)           │ track y_B        │ track force F4   │
//! │                      ├──────────────────┼──────────────────┤
//! ├──────────────────────┤ velocities       │ tracking error   │
//! │   events (text log)  │                  │                  │
//! └──────────────────────┴──────────────────┴──────────────────┘
//! ```
//!
//! The time panel starts on the `sim_time` timeline.

use rerun::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, Spatial3DView, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};

use crate::names::{paths, SIM_TIME};

fn series(name: &str, entities: impl IntoIterator<Item = String>) -> ContainerLike {
    TimeSeriesView::new(name)
        .with_origin("/plots")
        .with_contents(entities.into_iter().map(|e| format!("+ /{e}")))
        .into()
}

fn each(bases: &[&str], names: &[&str]) -> Vec<String> {
    bases
        .iter()
        .flat_map(|b| names.iter().map(move |n| format!("{b}/{n}")))
        .collect()
}

/// The default blueprint.
pub fn default_blueprint() -> Blueprint {
    let angles = ["theta1", "theta2", "theta3"];
    let torques = ["tau1", "tau2", "tau3"];
    let scene = Spatial3DView::new("Arm on the wheelchair (Fig. 7)")
        .with_origin(format!("/{}", paths::WORLD))
        .with_contents(["+ $origin/**".to_string()]);
    let log = TextLogView::new("Events")
        .with_origin(format!("/{}", paths::EVENTS))
        .with_contents(["+ $origin/**".to_string()]);
    let plots = Grid::new([
        series(
            "Joint angles θ1-θ3, rad (Fig. 11)",
            each(&[paths::Q, paths::Q_REF], &angles),
        ),
        series(
            "Torques τ1-τ3, N·m (Fig. 12)",
            each(&[paths::TAU, paths::TAU_FF, paths::TAU_FB], &torques),
        ),
        series("Track y_B, m", each(&[paths::Q, paths::Q_REF], &["y_b"])),
        series(
            "Track force F4, N",
            each(&[paths::TAU, paths::TAU_FF, paths::TAU_FB], &["F4"]),
        ),
        series(
            "Velocities",
            each(&[paths::QD, paths::QD_REF], &wmra_model::JOINT_NAMES),
        ),
        series(
            "Tracking error q_ref - q; tool, m",
            each(
                &[paths::ERROR],
                &["theta1", "theta2", "theta3", "y_b", "tool"],
            ),
        ),
    ])
    .with_grid_columns(2);
    Blueprint::new(
        Horizontal::new([
            Vertical::new([scene.into(), log.into()])
                .with_row_shares([3.0, 1.0])
                .into(),
            plots.into(),
        ])
        .with_column_shares([1.0, 1.2]),
    )
    .with_auto_views(false)
    .with_time_panel(TimePanel::new().with_timeline(SIM_TIME))
}
