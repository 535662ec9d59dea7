//! The paper's future work for the report: the workspace of the track round the chair and of
//! the rail (volumes, floor, mouth, the reachable cubes for the figures), and the co-simulated
//! run round the chair's front-right corner.

use anyhow::Context as _;
use wmra_model::chain::workspace::{reach_visit, reaches_mouth, BaseSet, Chair};
use wmra_model::chain::{Chain, ChainConfig, RailConfig};
use wmra_model::model::ModelConfig;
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
    c.with_model(model)
        .context("the report's model on the track round the chair")
}

/// The workspace table and clouds (no run yet: [`Future::corner`] is `None`); `own`: the
/// report's model file when it has a track of its own, an extra row (no cloud).
pub(super) fn workspace(model: &Model, own: Option<&Chain>, cell: f64) -> anyhow::Result<Future> {
    let chair = Chair::default();
    let straight = Chain::straight(model.clone());
    let round = chair_chain(model, false)?;
    let railed = chair_chain(model, true)?;
    // The last row widens theta2 to [-90, 90] deg: what picking things up from the floor needs.
    let mut wide = *model.params();
    wide.limits.position[1] = Range::new(-90f64.to_radians(), 90f64.to_radians());
    let wide = Model::new(wide).context("theta2 widened to [-90, 90] deg")?;
    let wide_railed = chair_chain(&wide, true)?;
    let mut rows = vec![
        (
            "fixed",
            "fixed base (s = 0)",
            &straight,
            BaseSet::Fixed(0.0),
            true,
        ),
        (
            "straight",
            "straight track (the paper's, 0.54 m)",
            &straight,
            BaseSet::Chain,
            true,
        ),
        ("round", "round the chair", &round, BaseSet::Chain, true),
        (
            "round_rail",
            "round the chair + rail",
            &railed,
            BaseSet::Chain,
            true,
        ),
        (
            "round_rail_theta2",
            "round the chair + rail, θ2 in [-90°, 90°]",
            &wide_railed,
            BaseSet::Chain,
            false,
        ),
    ];
    if let Some(c) = own {
        rows.push((
            "model_file",
            "the model file's own track (and rail)",
            c,
            BaseSet::Chain,
            false,
        ));
    }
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

/// The goal of the run round the corner: in front of the seat, left of its centre line, 15 cm
/// above the armrests; from the plant's start on the right armrest's rear end the carriage
/// must ride the armrest and the whole front-right arc to reach it.
pub(super) const CORNER_GOAL: [f64; 3] = [-0.45, 0.80, 0.15];
/// Its duration, s.
pub(super) const CORNER_SECONDS: f64 = 3.0;

/// The run round the front-right corner: `wmra run --model examples/models/around-chair.toml
/// --goal CORNER_GOAL --duration CORNER_SECONDS` (all four services in this process over
/// Zenoh), its record read back.
pub(super) async fn corner_run(
    model: &Model,
    args: &super::ReportArgs,
    out: &std::path::Path,
) -> anyhow::Result<wmra_report::CornerRun> {
    use wmra_bus::ServiceParams as _;
    use wmra_sim::embedded::{self, RunOptions};
    let chain = chair_chain(model, false)?;
    let record_name = "run_corner.jsonl".to_string();
    let record = out.join(&record_name);
    let mut o = RunOptions::new(CORNER_GOAL);
    o.duration = Some(CORNER_SECONDS);
    o.model = chain.clone();
    o.plant.dt = args.dt;
    o.plant
        .validate(&o.model)
        .context("plant parameters of the corner run")?;
    o.record = Some(record.clone());
    o.run_id = "report-corner".to_string();
    o.timeout = std::time::Duration::from_secs_f64(args.timeout);
    let start = o.plant.initial_state(&o.model);
    let goal = wmra_sim::embedded::run_goal(&o);
    let plan = wmra_planner::plan(
        &chain,
        &o.planner,
        &goal,
        &wmra_planner::Start {
            t: 0.0,
            q: start.q,
            qd: start.qd,
        },
    )
    .map_err(|r| anyhow::anyhow!("planning the corner run: {r}"))?;
    let report = embedded::run(o)
        .await
        .context("co-simulation of the corner run")?;
    if let Some(r) = &report.rejection {
        anyhow::bail!("the planner rejected the corner run's goal: {r}");
    }
    if !report.outcome.success {
        anyhow::bail!("the corner run failed: {}", report.outcome.reason);
    }
    let text = std::fs::read_to_string(&record)
        .with_context(|| format!("reading {}", record.display()))?;
    let lines = wmra_bridge::recorder::parse_lines(&text)
        .with_context(|| format!("parsing {}", record.display()))?;
    let (mut t, mut tool, mut carriage) = (Vec::new(), Vec::new(), Vec::new());
    for l in &lines {
        let q = l.q.to_vector5();
        t.push(l.t);
        tool.push(chain.tool_position(&q));
        let p = chain.track_point(q[wmra_model::chain::S]).p;
        carriage.push(Vector3::new(p.x, p.y, 0.0));
    }
    let tr = &plan.trajectory;
    let planned_tool = (0..=300)
        .map(|k| {
            let tk = tr.start_time() + tr.duration() * f64::from(k) / 300.0;
            chain.tool_position(&tr.sample(tk).q)
        })
        .collect();
    let s0 = start.q[wmra_model::chain::S];
    let s1 = report.outcome.final_state.q[wmra_model::chain::S];
    Ok(wmra_report::CornerRun {
        command: format!(
            "wmra run --model {MODEL_FILE} --goal={},{},{} --duration {CORNER_SECONDS}",
            CORNER_GOAL[0], CORNER_GOAL[1], CORNER_GOAL[2]
        ),
        goal: Vector3::from(CORNER_GOAL),
        s: [s0, s1],
        t,
        planned_tool,
        simulated_tool: tool,
        carriage,
        final_error_m: report.tool_error,
        record_file: Some(record_name),
    })
}
