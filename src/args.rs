//! Argument pieces shared by several subcommands (`model`, `urdf`, `bench`, `workspace`,
//! `report`): the model selection. [`crate::cli`] flattens them into its commands; the command
//! modules read them, so the dependency runs one way, cli → commands → args.

use std::path::{Path, PathBuf};

use anyhow::Context;
use wmra_model::chain::Chain;
use wmra_model::Model;

/// `--config FILE.toml` selecting a model.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Model file (TOML, see docs/model.md); default: the uArm-like model.
    #[arg(long, visible_alias = "model", value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

impl ModelArgs {
    /// Load the model.
    pub fn load(&self) -> anyhow::Result<Model> {
        load_model(self.config.as_deref())
    }
}

/// The model of `path`, or the default model.
pub(crate) fn load_model(path: Option<&Path>) -> anyhow::Result<Model> {
    Model::from_optional_file(path).context("model")
}

/// The chain of `path` (a model file with optional `[track]` and `[rail]`), or today's model.
pub(crate) fn load_chain(path: Option<&Path>) -> anyhow::Result<Chain> {
    Chain::from_optional_file(path).context("model")
}
