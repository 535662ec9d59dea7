//! The paper's future work for the report: the workspace of the track round the chair and of
//! the rail (volumes, floor, mouth, the reachable cubes for the figures), and the co-simulated
//! run round the chair's front-right corner.

use anyhow::Context as _;
use wmra_model::chain::workspace::{reach_visit, reaches_mouth, BaseSet, Chair};
use wmra_model::chain::{Chain, ChainConfig, RailConfig};
use wmra_model::model::{LimitsConfig, ModelConfig};
use wmra_model::track::Track;
use wmra_model::{Model, Range, Vector3};
use wmra_report::{Future, ReachRow};

/// The model file that holds the track round the chair (and, with `-rail`, the rail).
pub(super) const MODEL_FILE: &str = "examples/models/around-chair.toml";
/// The rail of the example, m.
pub(super) const RAIL: [f64; 2] = [-0.5, 0.3];

/// The chain round the chair with `model`'s arm, with or without the rail.
pub(super) fn chair_chain(model: &Model, rail: bool) -> anyhow::Result<Chain> {
    let c = Chain::new(ChainConfig {
        model: ModelConfig::default(),
        track: Some(Track::around_the_chair()),
        rail: rail.then_some(RailConfig {
            z_m: RAIL,
            velocity: None,
            effort: None,
            slider: None,
        }),
    })
    .context("the track round the chair")?;
    c.with_model(model).context("the report's model on the track round the chair")
}

/// The workspace table and clouds (no run yet: [`Future::corner`] is `None`).
pub(super) fn workspace(model: &Model, cell: f64) -> anyhow::Result<Future> {
    let chair = Chair::default();
    let straight = Chain::straight(model.clone());
    let round = chair_chain(model, false)?;
    let railed = chair_chain(model, true)?;
    // The last row widens theta2 to [-90, 90] deg: what picking things up from the floor needs.
    let mut wide = *model.params();
    wide.limits.position[1] = Range::new(-90f64.to_radians(), 90f64.to_radians());
    let wide = Model::new(wide).context("theta2 widened to [-90, 90] deg")?;
    let wide_railed = chair_chain(&wide, true)?;
    let rows = [
        ("fixed", "fixed base (s = 0)", &straight, BaseSet::Fixed(0.0), true),
        ("straight", "straight track (the paper's, 0.54 m)", &straight, BaseSet::Chain, true),
        ("round", "round the chair", &round, BaseSet::Chain, true),
        ("round_rail", "round the chair + rail", &railed, BaseSet::Chain, true),
        (
            "round_rail_theta2",
            "round the chair + rail, θ2 in [-90°, 90°]",
            &wide_railed,
            BaseSet::Chain,
            false,
        ),
    ];
    let mut out_rows = Vec::new();
    let mut clouds = Vec::new();
    for (key, name, chain, base, keep) in rows {
        let mut pts = Vec::new();
        let r = reach_visit(chain, base, cell, &chair, &mut |p| {
            if keep {
                pts.push(p);
            }
        });
        let mouth = match base {
            BaseSet::Fixed(s) => wmra_model::chain::ik::solve_at(chain, &chair.mouth, s, 0.0, true)
                .map(|_| (s, 0.0))
                .map_err(|e| e.to_string()),
            BaseSet::Chain => reaches_mouth(chain, &chair).map_err(|e| e.to_string()),
        };
        out_rows.push(ReachRow {
            key: key.to_string(),
            name: name.to_string(),
            volume_m3: r.volume,
            z_range: [r.z_range.min, r.z_range.max],
            floor_area_m2: r.floor_area,
            mouth,
        });
        if keep {
            clouds.push((key.to_string(), pts));
        }
    }
    let track = round.track();
    let n = 400;
    let pts: Vec<Vector3<f64>> = (0..=n)
        .map(|k| {
            let p = track.at(track.length() * k as f64 / n as f64).p;
            Vector3::new(p.x, p.y, 0.0)
        })
        .collect();
    Ok(Future {
        model_file: MODEL_FILE.to_string(),
        floor_z: chair.floor_z,
        mouth: chair.mouth,
        rail: RAIL,
        d1: model.geometry().d1,
        track_length: track.length(),
        track: pts,
        cell,
        rows: out_rows,
        clouds,
        corner: None,
    })
}
