//! The `wmra` binary: parse the command line, start tracing and the Tokio runtime, dispatch.

use clap::Parser;

fn main() -> std::process::ExitCode {
    wmra_bus::init_tracing();
    let cli = wmra::cli::Cli::parse();
    let mut rt = tokio::runtime::Builder::new_multi_thread();
    if let Some(n) = cli.worker_threads {
        rt.worker_threads(usize::from(n));
    }
    let rt = match rt.enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: starting the Tokio runtime: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    match rt.block_on(wmra::cli::dispatch(cli)) {
        Ok(0) => std::process::ExitCode::SUCCESS,
        Ok(code) => std::process::ExitCode::from(u8::try_from(code).unwrap_or(1)),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
