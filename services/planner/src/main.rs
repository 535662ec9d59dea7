//! `wmra-planner`: the planner service binary (see the `wmra_planner` library).

use clap::Parser;

/// Plan joint trajectories for admitted wmra goals.
#[derive(Debug, Parser)]
#[command(name = "wmra-planner", version)]
struct Cli {
    #[command(flatten)]
    args: wmra_planner::Args,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    wmra_bus::init_tracing();
    wmra_planner::main(cli.args).await
}
