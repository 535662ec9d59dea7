//! `wmra fmu`: the FMI 2.0 co-simulation units of a model file (crate `wmra-fmu`).

use std::path::PathBuf;

use anyhow::Context;

use crate::args::ModelArgs;

/// The resource text of the built-in model (no model file given): every field at its default.
const BUILT_IN: &str =
    "# wmra's built-in model (docs/model.md): the uArm-like arm on its straight \
0.54 m track, every field at its default.\n";

/// `wmra fmu`.
#[derive(Debug, Clone, clap::Args)]
pub struct FmuArgs {
    /// Directory to write wmra_plant.fmu and wmra_closed_loop.fmu into (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Model selection (the FMUs carry the file as their resource).
    #[command(flatten)]
    pub model: ModelArgs,
    /// The FMUs' binary (default: libwmra_fmu.so built beside this executable by cargo).
    #[arg(long, value_name = "FILE.so")]
    pub lib: Option<PathBuf>,
}

/// Write the two FMUs; print their paths.
pub fn run(args: &FmuArgs) -> anyhow::Result<i32> {
    let text = match &args.model.config {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("--model {}", p.display()))?
        }
        None => BUILT_IN.to_string(),
    };
    let chain = wmra_model::chain::Chain::from_toml_str(&text).with_context(|| {
        match &args.model.config {
            Some(p) => format!("--model {}", p.display()),
            None => "the built-in model".to_string(),
        }
    })?;
    let lib = match &args.lib {
        Some(l) => l.clone(),
        None => {
            let exe = std::env::current_exe().context("this executable's path")?;
            wmra_fmu::package::library_beside(&exe)?
        }
    };
    for path in wmra_fmu::package::write_fmus(&args.out, &lib, &chain, &text)? {
        println!("{}", path.display());
    }
    Ok(0)
}
