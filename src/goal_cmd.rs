//! `wmra goal`: send a goal to a running system (services started separately) and wait,
//! bounded, for its admission or its end.

use std::time::Duration;

use anyhow::Context;
use wmra_bus::ZenohArgs;
use wmra_proto::v1;

use crate::args::parse_xyz;
use crate::run_cmd::GoalOptionArgs;

/// `wmra goal`.
#[derive(Debug, Clone, clap::Args)]
pub struct GoalArgs {
    /// Tool goal X,Y,Z in metres.
    #[arg(value_name = "X,Y,Z", value_parser = parse_xyz)]
    pub target: [f64; 3],
    /// Goal options.
    #[command(flatten)]
    pub goal_options: GoalOptionArgs,
    /// Goal id (non-zero, unique within the run; default: from the wall clock).
    #[arg(long)]
    pub id: Option<u64>,
    /// Sim time at which the goal takes effect (default: as soon as the plant sees it).
    #[arg(long, value_name = "SECONDS")]
    pub start_time: Option<f64>,
    /// Planner name.
    #[arg(long, default_value = "default")]
    pub planner: String,
    /// Wait for the plant to finish the run (plant started with --stop-at-rest), up to SECONDS.
    #[arg(long, value_name = "SECONDS", num_args = 0..=1, default_missing_value = "600", value_parser = crate::args::seconds)]
    pub wait: Option<f64>,
    /// Zenoh flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Send the goal; the exit code (0: admitted, or finished with success when waiting).
pub async fn run(args: GoalArgs) -> anyhow::Result<i32> {
    let options = args.goal_options.options()?;
    let id = args.id.unwrap_or_else(|| {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(1)
            .max(1)
    });
    let goal = v1::Goal {
        header: None,
        id,
        target: Some(wmra_proto::check::to_vec3(args.target)),
        duration: args.goal_options.duration,
        planner: args.planner.clone(),
        options: Some(options),
        start_time: args.start_time,
        via: args
            .goal_options
            .via
            .iter()
            .map(|v| wmra_proto::check::to_vec3(*v))
            .collect(),
    };
    let wait = match args.wait {
        Some(s) => Some(Duration::try_from_secs_f64(s).with_context(|| format!("--wait {s}"))?),
        None => None,
    };
    match wmra_sim::goal::send(&args.zenoh, goal, wait).await? {
        wmra_sim::goal::GoalOutcome::Admitted { step } => {
            println!("goal {id} admitted at step {step}");
            Ok(0)
        }
        wmra_sim::goal::GoalOutcome::Finished(status) => {
            println!(
                "run finished at step {} (t = {:.6} s): {}",
                status.step, status.t, status.reason
            );
            Ok(if status.success { 0 } else { 1 })
        }
    }
}
