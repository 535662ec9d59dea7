//! The `wmra` binary: parse the command line, start tracing, dispatch.

use clap::Parser;

#[tokio::main]
async fn main() -> std::process::ExitCode {
    wmra_bus::init_tracing();
    let cli = wmra::cli::Cli::parse();
    match wmra::cli::dispatch(cli).await {
        Ok(0) => std::process::ExitCode::SUCCESS,
        Ok(code) => std::process::ExitCode::from(u8::try_from(code).unwrap_or(1)),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
