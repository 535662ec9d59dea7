//! One co-simulation run of a motion: all four services in this process, as `wmra run`, the
//! record read back into a trace.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context};
use wmra_bus::ServiceParams as _;
use wmra_model::Vector4;
use wmra_report::{SimRun, Trace};

use super::scenarios::{fk, Setup};
use super::{ReportArgs, POS2};
use wmra_sim::embedded::{self, RunOptions};

/// Run the co-simulation of a setup and read its record back.
pub(super) async fn simulate(
    setup: &Setup,
    args: &ReportArgs,
    out: &Path,
) -> anyhow::Result<SimRun> {
    let record_name = format!("run_{}.jsonl", setup.key);
    let record = out.join(&record_name);
    let mut o = RunOptions::new(POS2);
    o.duration = Some(args.duration);
    o.goal_options = setup.options;
    o.model = wmra_model::chain::Chain::straight(setup.model.clone());
    o.plant.dt = args.dt;
    o.plant.initial_q = Some(setup.start_q.iter().copied().collect());
    o.plant
        .validate(&o.model)
        .with_context(|| format!("plant parameters of the {} run", setup.key))?;
    o.record = Some(record.clone());
    o.run_id = format!("report-{}", setup.key);
    o.timeout = Duration::from_secs_f64(args.timeout);
    let report = embedded::run(o)
        .await
        .with_context(|| format!("co-simulation of the {} run", setup.key))?;
    if let Some(r) = &report.rejection {
        bail!("the planner rejected the {} run's goal: {r}", setup.key);
    }
    let text = std::fs::read_to_string(&record)
        .with_context(|| format!("reading {}", record.display()))?;
    let lines = wmra_bridge::recorder::parse_lines(&text)
        .with_context(|| format!("parsing {}", record.display()))?;
    let mut trace = Trace::default();
    for l in &lines {
        let q = Vector4::from_column_slice(&l.q);
        trace.t.push(l.t);
        trace.q.push(q);
        trace.tau.push(Vector4::from_column_slice(&l.tau));
        trace.tool.push(fk(&setup.model, &q));
    }
    Ok(SimRun {
        trace,
        success: report.outcome.success,
        reason: report.outcome.reason.clone(),
        final_tool_error: report.tool_error,
        steps: report.outcome.last_step,
        record_file: Some(record_name),
    })
}
