//! `wmra-bridge`: the bridge service as its own process.

use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    name = "wmra-bridge",
    about = "wmra bridge: records the bus to JSON lines and streams it to Rerun"
)]
struct Cli {
    #[command(flatten)]
    args: wmra_bridge::Args,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    wmra_bus::init_tracing();
    let summary = wmra_bridge::main(Cli::parse().args).await?;
    if summary.steps_missing > 0 {
        tracing::warn!("{} step(s) could not be recorded", summary.steps_missing);
    }
    Ok(())
}
