//! `wmra-dynamics`: the dynamics (controller) service binary (see the `wmra_dynamics` library).

use clap::Parser;

/// Answer every plant state with a computed-torque command.
#[derive(Debug, Parser)]
#[command(name = "wmra-dynamics", version)]
struct Cli {
    #[command(flatten)]
    args: wmra_dynamics::Args,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    wmra_bus::init_tracing();
    wmra_dynamics::main(cli.args).await
}
