//! `wmra-plant`: the plant service as its own process.

use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    name = "wmra-plant",
    about = "wmra plant: RK4 integration of the arm, owner of sim time"
)]
struct Cli {
    #[command(flatten)]
    args: wmra_plant::Args,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    wmra_bus::init_tracing();
    let out = wmra_plant::main(Cli::parse().args).await?;
    tracing::info!(?out, "plant finished");
    if out.success {
        Ok(())
    } else {
        anyhow::bail!("{}", out.reason)
    }
}
