//! The `wmra` binary: parse the command line, lay out Zenoh's runtimes, start tracing and the
//! Tokio runtime, dispatch.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = wmra::cli::Cli::parse();
    // Before any thread exists: it may set the environment Zenoh reads.
    let applied = wmra_bus::runtime::apply(cli.zenoh_runtime);
    wmra_bus::init_tracing();
    if let wmra_bus::runtime::Applied::Kept(v) = &applied {
        if cli.zenoh_runtime != wmra_bus::ZenohRuntime::Zenoh {
            tracing::warn!("ZENOH_RUNTIME is set ({v}): it wins over --zenoh-runtime");
        }
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: starting the Tokio runtime: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    match runtime.block_on(wmra::cli::dispatch(cli)) {
        Ok(0) => std::process::ExitCode::SUCCESS,
        Ok(code) => std::process::ExitCode::from(u8::try_from(code).unwrap_or(1)),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
