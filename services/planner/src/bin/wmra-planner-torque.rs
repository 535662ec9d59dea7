//! `wmra-planner-torque`: a second planner on the same crates, as its own process. It answers
//! the goals addressed to `torque` (or `--instance NAME`) and times a goal without a duration
//! to the shortest duration within the velocity limits and the effort bounds
//! (`effort_fraction` × the effort limits) of the inverse dynamics along the path; the
//! PlanResult says so (`info.timing = "torque_limits"`, `info.peak_effort_ratio`). The same as
//! `wmra planner --timing torque --instance torque`.

use clap::Parser;

/// Plan joint trajectories timed by the effort limits.
#[derive(Debug, Parser)]
#[command(name = "wmra-planner-torque", version)]
struct Cli {
    #[command(flatten)]
    args: wmra_planner::Args,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let mut cli = Cli::parse();
    wmra_bus::init_tracing();
    cli.args
        .service
        .instance
        .get_or_insert_with(|| "torque".to_string());
    cli.args.timing.get_or_insert(wmra_planner::Timing::Torque);
    wmra_planner::main(cli.args).await
}
