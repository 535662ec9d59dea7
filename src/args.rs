//! Argument pieces shared by several subcommands (`model`, `urdf`, `bench`, `workspace`,
//! `report`): the model selection. [`crate::cli`] flattens them into its commands; the command
//! modules read them, so the dependency runs one way, cli → commands → args.

use std::path::{Path, PathBuf};

use anyhow::Context;
use wmra_model::chain::Chain;
pub use wmra_sim::{f64_in, parse_xyz, seconds};
/// `--model FILE.toml` selecting a model.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Model file (TOML, see docs/model.md: the arm, an optional `[track]` of lines and arcs,
    /// an optional `[rail]`); default: the uArm-like arm on its straight 0.54 m track.
    #[arg(long, visible_alias = "model", value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

impl ModelArgs {
    /// Load the model.
    pub fn load(&self) -> anyhow::Result<Chain> {
        load_chain(self.config.as_deref())
    }
}

/// The model of `path` (a model file with optional `[track]` and `[rail]`), or the default
/// model (the straight track, no rail).
pub(crate) fn load_chain(path: Option<&Path>) -> anyhow::Result<Chain> {
    Chain::from_optional_file(path).context("model")
}
